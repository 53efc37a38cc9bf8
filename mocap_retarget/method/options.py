"""The options of :func:`~mocap_retarget.method.pipeline.retarget`, checked once."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace

from ..errors import TargetError

__all__ = ["RetargetOptions", "MODES", "METHODS"]

MODES = ("rotations", "positions")
METHODS = ("distance", "copy")


@dataclass
class RetargetOptions:
    """Options of :func:`retarget`.

    Attributes
    ----------
    mode : {'rotations', 'positions'}
        Rotation channels fitted on the target skeleton (bones exact), or the solved positions.
    method : {'distance', 'copy'}
        The distance-geometry method, or plain rotation copy.
    solver : {'spectral', 'lbfgs'}
        'spectral' is the paper's non-monotone spectral gradient method.
    tol : float
        Relative gradient tolerance of each frame's solve.
    max_iter : int
        Iteration cap per frame; a frame that hits it is re-solved by the fallback method and,
        if still not converged, flagged in the report.
    start : {'warm', 'source'}
        'warm': previous frame's solution moved by the source's frame-to-frame motion (frame 0
        from the source posture); 'source': every frame from the source posture (the paper).
        With ``anchor > 0`` the postures moved are the anchors (rotation copy) instead.
    n_jobs : int or None
        Threads for the solve, forward kinematics, another rig's rotation copy, rotation fit,
        smoothing and stage 10 (None: all cores on clips of 2000 frames or more, else 1). Only
        the solve's results depend on it (each thread's chunk of frames is warm-started on its
        own); the other stages' do not.
    up : str or None
        Up axis ('y', 'z', ...); detected from the motion when None.
    anchor : float
        Weight mu of 1/2 mu ||x_i - c_i||^2 holding each point near the rotation copy's posture
        c where no distance asks otherwise (the stress has nearly flat directions: limb twists).
        0 switches it off (the paper's problem).
    contact_weight : float
        Extra priority of pairs at least three bones apart while the source holds them in
        contact (normalized distance D < 0.1, fading out by 0.15). 0: off.
    bone_weight : float
        Priority of bones, and of the pairs the target holds rigid (two bones from one joint),
        times the paper's: the solved posture is then one the exact-bone fit can reach.
    smooth : float
        Seconds: Gaussian low-pass of the method's correction of rotation copy (solved minus
        copy positions), which removes jumps between nearby minima. 0: off.
    temporal : float
        Seconds: in each frame's solve, every point is also pulled towards its warm start (the
        previous frame's correction of rotation copy carried over) with weight ``anchor *
        temporal / frame time``, so where only the anchors hold a posture (a straight spine's
        middle joint, a limb's twist) its correction changes over about ``temporal`` seconds at
        any frame rate, and where distances hold it (bones, contacts) at once. 0 (or ``anchor``
        0, or ``start='source'``): off.
    both_ways : bool
        Onto another rig: also solve the clip from its last frame back to its first and keep,
        on each stretch between frames where the two solutions meet, the one of clearly lower
        stress (a warm start that stays in a shallow local minimum until it falls into a deeper
        one). It doubles the solve's time onto a rig; False solves forward only. The source's own
        skeleton is always solved forward only.
    foot_lock : bool
        Hold planted feet (planted in the source) still and feet above the floor: a rigid shift
        of the body, then two-bone IK on each leg; also anchors planted feet in the solve.
    foot_blend, foot_weight, foot_strength, root_smooth : float
        Fade time around planted runs (s), anchor weight of planted feet in the solve, fraction
        of the sliding removed, time scale (s) of the low-pass on the body shift.
    refine : int
        Onto another rig, in ``rotations`` mode: Gauss-Newton steps re-solving the distances on
        the rig's own upper-body rotations after the feet (:mod:`~mocap_retarget.method.refine`;
        the legs keep what the foot stage gave them). 0: off.
    frames, fps, mirror : optional
        The clip's own steps, in this order: the source's frames A to B - 1 (``'A:B'`` or (A, B),
        a Python slice), at ``fps`` frames per second, left and right swapped. None / False: off.
        (:mod:`mocap_retarget.ops.steps` says where each runs: the mirror before the solve, the
        range and the rate taken of its output.)
    in_place, root_motion : bool
        The last step, on the output: its travel taken out, or carried by a root joint on the
        floor (not both).

    Raises
    ------
    TargetError
        An option out of its range (one line, for the command line to print); a clip step's bad
        value is a :class:`~mocap_retarget.errors.UsageError` naming its option.

    Examples
    --------
    >>> from mocap_retarget import RetargetOptions
    >>> RetargetOptions(mode="positions", smooth=0).mode
    'positions'
    >>> RetargetOptions(tol=-1)
    Traceback (most recent call last):
    ...
    mocap_retarget.errors.TargetError: tolerance -1 must be a positive number
    """

    mode: str = "rotations"
    method: str = "distance"
    solver: str = "spectral"
    tol: float = 1e-5
    max_iter: int = 2000
    start: str = "warm"
    n_jobs: int | None = None
    up: str | None = None
    anchor: float = 0.2
    contact_weight: float = 5.0
    bone_weight: float = 8.0
    smooth: float = 0.1
    temporal: float = 0.2
    both_ways: bool = True
    foot_lock: bool = True
    foot_blend: float = 0.1
    foot_weight: float = 2.0
    foot_strength: float = 1.0
    root_smooth: float = 0.05
    refine: int = 3
    frames: tuple | str | None = None
    fps: float | None = None
    mirror: bool = False
    in_place: bool = False
    root_motion: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise TargetError(f"mode {self.mode!r}: use one of {', '.join(MODES)}")
        if self.method not in METHODS:
            raise TargetError(f"method {self.method!r}: use one of {', '.join(METHODS)}")
        if not (self.tol > 0 and math.isfinite(self.tol)):
            raise TargetError(f"tolerance {self.tol!r} must be a positive number")
        if self.max_iter < 1:
            raise TargetError(f"max_iter {self.max_iter!r} must be at least 1")
        if self.start not in ("warm", "source"):
            raise TargetError(f"start {self.start!r}: use 'warm' or 'source'")
        for name in ("anchor", "contact_weight", "smooth", "temporal", "foot_blend", "foot_weight", "root_smooth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise TargetError(f"{name.replace('_', '-')} {v!r} must be a number >= 0")
        if not (math.isfinite(self.bone_weight) and self.bone_weight > 0):
            raise TargetError(f"bone-weight {self.bone_weight!r} must be a positive number")
        if not (isinstance(self.refine, numbers.Integral) and not isinstance(self.refine, bool) and self.refine >= 0):
            raise TargetError(f"refine {self.refine!r} must be a whole number >= 0")
        if not (0 <= self.foot_strength <= 1):
            raise TargetError(f"foot-strength {self.foot_strength!r} must be between 0 and 1")
        from ..ops.steps import check_steps

        self.frames = check_steps(self.frames, self.fps, self.in_place, self.root_motion)

    def with_mode(self, mode: str | None) -> "RetargetOptions":
        """These options with ``mode`` (unchanged when None or the same)."""
        return self if mode is None or mode == self.mode else replace(self, mode=mode)
