"""``python -m mocap_retarget``: the command line."""

from .cli.commands import run

run()
