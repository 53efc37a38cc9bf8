"""The retargeting method (Mucherino et al. 2017, and what this project adds), stage by stage.

:mod:`.pipeline` runs the stages in order; each stage is a module of its own (analysis,
reference, problem, feet, placement, fit, channels) built on :mod:`.distances` (the paper's
normalized distance matrices and priorities) and :mod:`.solver` (the per-frame compiled solver).
:mod:`.target` builds the target (the source's skeleton rescaled, or another character's rig),
:mod:`.targets` gives the pipeline the stages that differ between the two (:class:`~.targets.SameSkeleton`,
:class:`~.targets.OtherRig`), :mod:`.mapping` matches a rig's joints to the source's and
:mod:`.rig` is rotation copy onto a rig; :mod:`.options` holds the options.
"""
