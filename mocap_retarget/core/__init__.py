"""The data: skeletons, clips and their kinematics.

:mod:`.skeleton` (the HIERARCHY: joints, parents, offsets, channels, End Sites), :mod:`.motion`
(a skeleton with channel values over time), :mod:`.kinematics` (batched rotations, forward
kinematics, rotation fitting; compiled kernels in :mod:`._fastkin`), :mod:`.body` (legs, arms,
spine and head found from the tree and a pose) and :mod:`.filters` (filters along the frames).
"""

from .._moved import moved as _moved

# the body finder moved to mocap_retarget.rig (kept here for one release)
_moved(globals(), __name__ + ".body", "mocap_retarget.rig.parts", "mocap_retarget.rig.body")
del _moved
