"""The retargeting method (Mucherino et al. 2017, and what this project adds), stage by stage.

:mod:`.pipeline` runs the stages in order; each stage is a module of its own (analysis,
reference, problem, feet, placement, fit, channels) built on :mod:`.distances` (the paper's
normalized distance matrices and priorities) and :mod:`.solver` (the per-frame compiled solver).
:mod:`.target` builds the target (the source's skeleton rescaled, or another character's rig),
:mod:`.targets` gives the pipeline the stages that differ between the two (:class:`~.targets.SameSkeleton`,
:class:`~.targets.OtherRig`), :mod:`.mapping` matches a rig's joints to the source's and
:mod:`.rig` is rotation copy onto a rig; :mod:`.options` holds the options.
"""

from .._moved import moved as _moved

# the target side's modules moved to mocap_retarget.rig (kept here for one release)
_moved(globals(), __name__ + ".mapping", "mocap_retarget.rig.joint_map", "mocap_retarget.rig.body",
       "mocap_retarget.rig.names")
_moved(globals(), __name__ + ".targets", "mocap_retarget.rig.sides")
_moved(globals(), __name__ + ".target", "mocap_retarget.rig.target")
_moved(globals(), __name__ + ".rig", "mocap_retarget.rig.alignment")
_moved(globals(), __name__ + ".analysis", "mocap_retarget.rig.analysis")
_moved(globals(), __name__ + ".reference", "mocap_retarget.rig.reference")
del _moved
