"""Joint names: the words they say (sides, fingers, tips, twists), for the body finder and the
joint map. Names only break ties: a joint's *role* never comes from its name (Xsens-style
``RightShoulder`` is the upper arm, CMU's is the clavicle)."""

from __future__ import annotations

import re

__all__ = ["FINGERS", "name_side", "name_tokens"]

_TOKEN = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_SIDE_WORDS = {"l": "L", "left": "L", "lft": "L", "r": "R", "right": "R", "rt": "R", "rgt": "R"}
_TIP_WORDS = {"end", "nub", "top", "tip", "site", "endsite"}
_TWIST_WORDS = {"twist", "roll"}
FINGERS = ("thumb", "index", "middle", "ring", "pinky")
_FINGER_WORDS = {"thumb": "thumb", "pollex": "thumb", "index": "index", "pointer": "index",
                 "middle": "middle", "mid": "middle", "ring": "ring", "pinky": "pinky",
                 "pinkie": "pinky", "little": "pinky"}


def name_tokens(name: str) -> list[str]:
    """Lower-case words of a joint name without its namespace: ``mixamorig:LeftUpLeg`` ->
    ``['left', 'up', 'leg']``, ``upperarm.L`` -> ``['upperarm', 'l']``, ``LHipJoint`` ->
    ``['l', 'hip', 'joint']``.

    Examples
    --------
    >>> name_tokens("mixamorig:LeftUpLeg"), name_tokens("upperarm.L"), name_tokens("LHipJoint")
    (['left', 'up', 'leg'], ['upperarm', 'l'], ['l', 'hip', 'joint'])
    """
    base = re.split(r"[:|]", name)[-1]
    return [t.lower() for t in _TOKEN.findall(base)]


def name_side(name: str) -> str | None:
    """``'L'``, ``'R'`` or None: the side a joint name says (Left/Right, L/R, _l, .L, l/r prefixes).

    Examples
    --------
    >>> name_side("LHipJoint"), name_side("upperarm.R"), name_side("Spine")
    ('L', 'R', None)
    """
    sides = {_SIDE_WORDS[t] for t in name_tokens(name) if t in _SIDE_WORDS}
    return sides.pop() if len(sides) == 1 else None


def _is_tip(name: str) -> bool:
    """A name that says the joint only marks an end (``HeadTop_End``, ``Toe0Nub``)."""
    return any(t in _TIP_WORDS for t in name_tokens(name))


def _is_twist(name: str) -> bool:
    return any(t in _TWIST_WORDS for t in name_tokens(name))


def _finger_name(names: list[str]) -> str | None:
    """The finger a path's joint names say (thumb, index, middle, ring, pinky; 3ds Max
    ``Finger0``..``Finger4``), or None."""
    found = set()
    for n in names:
        tokens = name_tokens(n)
        found.update(_FINGER_WORDS[t] for t in tokens if t in _FINGER_WORDS)
        for a, b in zip(tokens, tokens[1:]):
            if a == "finger" and b.isdigit() and int(b) < 5:
                found.add(FINGERS[int(b)])
    return found.pop() if len(found) == 1 else None


def _bare(name: str) -> tuple[str, ...]:
    """Name words without side words: what two names must share to 'agree'."""
    return tuple(t for t in name_tokens(name) if t not in _SIDE_WORDS)
