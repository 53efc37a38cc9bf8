"""The target side: what the target is, and how the source maps onto it.

One home for everything the method asks of a target (:mod:`mocap_retarget.method` imports it;
it imports nothing of the method):

* :mod:`.body` finds a skeleton's body from its tree and a pose (pelvis, spine, chest, head,
  limbs and their roles, sides; names only break ties); :mod:`.parts` reads the
  groups of ``--scale``, the leg chains and the up axis off it, and :mod:`.analysis` is a clip's
  analysis (realised offsets, real bones, moving links, its body and parts): the one body the
  groups, ``info`` and the joint map read;
* :mod:`.joint_map` pairs a source's joints with another rig's (:func:`~.joint_map.find_map`,
  a user's map applied);
* :mod:`.alignment` tells up axes and aligns rest poses: rotation copy onto a rig
  (:func:`~.alignment.rig_copy`); :mod:`.reference` is rotation copy onto the source's own
  skeleton and the reference postures;
* :mod:`.sides` gives the stages one interface (:class:`~.sides.TargetSide`) for every kind of
  target: :class:`~.sides.SameSkeleton` (the source's skeleton rescaled) and
  :class:`~.sides.OtherRig` (another character's rig, :class:`~.sides.RigTarget`);
  :mod:`.target` makes the target from a user's options (:func:`~.target.make_target`).
"""
