"""Import paths of modules that moved, kept working for one release.

A moved module's old path is a small stand-in module registered in ``sys.modules`` by its old
package (no file stands at the old path, so the move is a plain rename in the history). Taking a
name from it imports the new home, warns with a :class:`DeprecationWarning` that says where the
name lives now, and returns the very object the new home holds.

Examples
--------
>>> import warnings
>>> import mocap_retarget.method
>>> from mocap_retarget.rig.target import make_target
>>> with warnings.catch_warnings(record=True) as caught:
...     warnings.simplefilter("always")
...     from mocap_retarget.method.target import make_target as old
>>> old is make_target, caught[0].category.__name__
(True, 'DeprecationWarning')
>>> print(caught[0].message)
mocap_retarget.method.target moved: import make_target from mocap_retarget.rig.target (the old path goes in the next release)
"""

from __future__ import annotations

import importlib
import sys
import types
import warnings

__all__ = ["moved"]


class _MovedModule(types.ModuleType):
    """The old path of a moved module: each name is looked up in ``homes``, in order."""

    def __init__(self, old: str, homes: tuple[str, ...]):
        super().__init__(old, f"Moved to {', '.join(homes)}: this path goes in the next release.")
        self._homes = homes

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        found = [(home, getattr(m, name)) for home in self._homes if hasattr(m := importlib.import_module(home), name)]
        if not found:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        # the home that defines it (a function or class), else the first that has it
        home, value = next(((h, v) for h, v in found if getattr(v, "__module__", None) == h), found[0])
        warnings.warn(f"{self.__name__} moved: import {name} from {home} (the old path goes in the next release)",
                      DeprecationWarning, stacklevel=2)
        return value

    def __dir__(self) -> list[str]:
        return sorted({n for home in self._homes for n in dir(importlib.import_module(home))})


def moved(package: dict, old: str, *homes: str) -> None:
    """Register the old path ``old`` (a module of the package whose ``globals()`` is ``package``)
    as a stand-in for the modules ``homes``; nothing is imported until a name is taken."""
    module = sys.modules.setdefault(old, _MovedModule(old, homes))
    package[old.rsplit(".", 1)[1]] = module
