"""The data: skeletons, clips and their kinematics.

:mod:`.skeleton` (the HIERARCHY: joints, parents, offsets, channels, End Sites), :mod:`.motion`
(a skeleton with channel values over time), :mod:`.kinematics` (batched rotations, forward
kinematics, rotation fitting; compiled kernels in :mod:`._fastkin`) and :mod:`.filters` (filters
along the frames). A skeleton's body (legs, arms, spine, head) is found in :mod:`mocap_retarget.rig`.
"""

from .._moved import moved as _moved

# the body finder moved to mocap_retarget.rig (kept here for one release)
_moved(globals(), __name__ + ".body", "mocap_retarget.rig.parts", "mocap_retarget.rig.body")
del _moved
