"""The target side: one interface the stages ask (rig.sides.TargetSide); a kind of target the
pipeline does not know is one class, and no stage asks which kind it has."""

from __future__ import annotations

import ast

import numpy as np
from conftest import ROOT, shared

from mocap_retarget import RetargetOptions, make_target, read_bvh, retarget
from mocap_retarget.core.skeleton import Skeleton
from mocap_retarget.rig.analysis import analyse, bone_lengths
from mocap_retarget.rig.reference import copy_motion, reference_postures
from mocap_retarget.rig.sides import ProblemTrees, TargetSide


class Uniform(TargetSide):
    """The source's skeleton with every bone ``factor`` times as long, written against the
    interface alone: its attributes and its postures; the problem, the shared bones, the legs,
    the feet and the placement are the interface's defaults."""

    def __init__(self, factor: float):
        self.factor = factor

    def side(self, motion, info, pose):
        sk = motion.skeleton
        offsets = np.where(info.bones[:, None], info.offsets * self.factor, sk.offsets)
        sites = {j: e * self.factor for j, e in sk.end_sites.items()}
        self.skeleton = Skeleton(list(sk.names), sk.parents.copy(), offsets, list(sk.channels), sites)
        self.source_skeleton, self.info, self.source_info = sk, info, info
        self.ratio, self.G = self.factor, np.eye(3)
        self.copy = copy_motion(motion, info, self.skeleton, self.ratio)
        self.pairs = (np.arange(sk.n_joints), np.arange(sk.n_joints))
        parents = np.where(info.bones, sk.parents, -1)
        self.trees = ProblemTrees(parents, bone_lengths(info, info.offsets), parents,
                                  bone_lengths(info, self.skeleton.offsets), self.skeleton.offsets)
        self._pose = pose
        return self

    def postures(self, motion, n_jobs=1):
        return reference_postures(motion, self.info, self.skeleton, self.ratio, n_jobs=n_jobs)


def test_a_kind_the_pipeline_does_not_know_is_one_class():
    """Retargeted through every stage, it gives what ``--scale all=1.1`` gives (the same bones;
    its leg ratio is 1.1 as written, the built-in one's 1.1 as measured)."""
    walk = read_bvh(shared("cmu_02_01_walk.bvh"))
    known = make_target(walk, {"all": 1.1})
    for options in (RetargetOptions(), RetargetOptions(method="copy")):
        new, ref = retarget(walk, Uniform(1.1), options=options), retarget(walk, known, options=options)
        assert type(new.side) is Uniform and new.motion.skeleton.names == walk.skeleton.names
        height = np.ptp(ref.motion.positions()[0], axis=0).max()
        assert np.abs(new.motion.positions() - ref.motion.positions()).max() <= 1e-9 * height


def test_no_stage_asks_which_kind_it_has():
    """The method's stages and the measures ask the side, never its class or a kind tag (in the
    code: its names, a ``.kind``, an ``isinstance`` of a target)."""
    kinds = {"SameSkeleton", "OtherRig", "RigTarget", "TargetSide"}
    bad = []
    for folder in ("method", "measures"):
        for path in sorted((ROOT / "mocap_retarget" / folder).glob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                named = isinstance(node, ast.Name) and node.id in {"SameSkeleton", "OtherRig"}
                tagged = isinstance(node, ast.Attribute) and node.attr == "kind"
                tested = (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance"
                          and any(isinstance(n, ast.Name) and n.id in kinds for n in ast.walk(node.args[1])))
                if named or tagged or tested:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bad, bad


def test_the_side_answers_in_the_shapes_it_says():
    walk, rig = read_bvh(shared("cmu_02_01_walk.bvh")), read_bvh(shared("pymo_av_8walk_xyz.bvh"))
    info = analyse(walk)
    for target in (make_target(walk, {"legs": 1.2}, analysis=info), make_target(walk, target=rig, analysis=info)):
        side = retarget(walk, target, analysis=info).side
        F, Js, Jt = walk.n_frames, walk.skeleton.n_joints, side.skeleton.n_joints
        assert side.copy.values.shape == (F, side.skeleton.n_channels) and side.G.shape == (3, 3)
        post = side.postures(walk)
        assert post.source.shape == (F, Js, 3) and post.copy.shape == (F, Jt, 3)
        si, ti = side.pairs
        assert si.shape == ti.shape and si.max() < Js and ti.max() < Jt
        t = side.trees
        assert t.source_parents.shape == t.source_bones.shape == (Js,)
        assert t.target_parents.shape == t.target_bones.shape == (Jt,) and t.target_offsets.shape == (Jt, 3)
        problem = side.problem()
        points = problem.target_points(post.copy)
        assert side.joints(points, problem).shape == (F, Jt, 3)
        a, b = side.shared_bones(problem)
        assert a.shape == b.shape and (a > 0).any()
        assert len(side.leg_pairs()) == 2 and len(side.toe_sources()) == 2
