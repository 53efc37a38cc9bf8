"""The distance method (Mucherino et al. 2017, and what this project adds), stage by stage.

:mod:`.pipeline` runs the stages in order; each stage is a module of its own (problem, feet,
placement, fit, channels, refine) built on :mod:`.distances` (the paper's normalized distance
matrices and priorities) and :mod:`.solver` (the per-frame compiled solver); :mod:`.options`
holds the options. What the stages need of the target (its analysis, rotation copy, the joints it
shares with the source) they ask of the target side, :mod:`mocap_retarget.rig`.
"""

from .._moved import moved as _moved

# the target side's modules moved to mocap_retarget.rig (kept here for one release)
_moved(globals(), __name__ + ".mapping", "mocap_retarget.rig.joint_map", "mocap_retarget.rig.body")
_moved(globals(), __name__ + ".targets", "mocap_retarget.rig.sides")
_moved(globals(), __name__ + ".target", "mocap_retarget.rig.target")
_moved(globals(), __name__ + ".rig", "mocap_retarget.rig.alignment")
_moved(globals(), __name__ + ".analysis", "mocap_retarget.rig.analysis")
_moved(globals(), __name__ + ".reference", "mocap_retarget.rig.reference")
del _moved
