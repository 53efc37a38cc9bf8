"""``python -m mocap_retarget``: the command line."""

from .cli import run

run()
