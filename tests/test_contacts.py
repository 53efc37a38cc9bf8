"""Issue #13: foot contacts (detection with hysteresis, the measure papers use) and the lock on them.

Synthetic steps with known contacts, sampled at 30 and 120 fps: a toe that stands still on the
ground, then swings forward (at 2 leg lengths per second, 0.15 leg lengths high) to its next
footprint. The thresholds are in leg lengths and seconds, so both rates give the same contacts.
"""

from __future__ import annotations

import numpy as np
import pytest

from mocap_retarget.measures.metrics import (
    CATCH_UP_MARGIN,
    CONTACT_SPEED,
    contact_skating,
    horizontal_speeds,
    toe_catch_up,
    toe_contacts,
)
from mocap_retarget.method import feet as ft
from mocap_retarget.method.contacts import (
    ENTER_HEIGHT,
    FOLLOW_SPEED,
    PATH_HOLD,
    HOLD_SPEED,
    clean_runs,
    detect_contacts,
    foot_contacts,
    hold_strength,
    hysteresis,
    runs,
)

UP = np.array([0.0, 1.0, 0.0])
LEG = 0.9  # leg length (units): thresholds scale with it
STRIDE, HEIGHT, SWING, PERIOD = 0.8 * LEG, 0.15 * LEG, 0.4, 1.0  # swing 0.4 s of each 1 s step


def steps(fps: float, seconds: float = 3.2, phase: float = 0.0):
    """Positions (F, 2, 3) of a hip (joint 0) and a toe (joint 1) walking along x, and the known
    contact frames (F,): the frames whose time lies in a stance (the landing and take-off frames
    are the first and last of them)."""
    t = np.arange(int(round(seconds * fps)) + 1) / fps + phase
    k = np.floor(t / PERIOD)
    s = (t - k * PERIOD) / SWING  # 0..1 in the swing, > 1 in the stance
    swing = s < 1.0
    x = np.where(swing, k * STRIDE + STRIDE * s, (k + 1) * STRIDE)
    y = np.where(swing, HEIGHT * np.sin(np.pi * np.minimum(s, 1.0)), 0.0)
    pos = np.zeros((t.size, 2, 3))
    pos[:, 1, 0], pos[:, 1, 1] = x, y
    pos[:, 0] = pos[:, 1] + [0.0, LEG, 0.0]
    pos[:, 0, 0] = t * STRIDE / PERIOD  # the hip moves on steadily
    return pos, ~swing


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_known_contacts_are_recovered(fps):
    pos, known = steps(fps, phase=0.013)
    assert 2 <= len(runs(known)) <= 4
    measured = toe_contacts(pos, [1], UP, LEG, 1 / fps)[:, 0]
    np.testing.assert_array_equal(measured, known)
    # the lock's detection holds every known contact; with its looser leave thresholds it may
    # keep the frame after a take-off (the toe still low and slow), and nothing else
    locked = detect_contacts(pos, [1], UP, LEG, 1 / fps)[:, 0]
    assert locked[known].all()
    extra = np.flatnonzero(locked & ~known)
    assert known[extra - 1].all() and len(extra) <= len(runs(known))


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_landing_and_take_off_frames_count(fps):
    """The frame the toe lands on (fast step in, still out) and the one it leaves from (still in,
    fast out) are contacts: the slower of the two steps decides."""
    pos, known = steps(fps, phase=0.013)
    v = horizontal_speeds(pos, [1], UP, 1 / fps)[:, 0] / LEG
    a, b = runs(known)[1]
    assert v[a - 1] > CONTACT_SPEED and v[b - 1] > CONTACT_SPEED  # into a and out of b - 1: fast
    measured = toe_contacts(pos, [1], UP, LEG, 1 / fps)[:, 0]
    assert measured[a] and measured[b - 1] and not measured[a - 1] and not measured[b]


def test_the_same_contacts_in_seconds_at_both_rates():
    """Detection at 30 and 120 fps of the same motion finds the same contacts: each starts and
    ends at the same time, to the sampling of both rates (a frame at 30 fps and one at 120)."""
    spans = []
    for fps in (30.0, 120.0):
        pos, _ = steps(fps, phase=0.013)
        spans.append(np.array(runs(detect_contacts(pos, [1], UP, LEG, 1 / fps)[:, 0])) / fps)
    assert spans[0].shape == spans[1].shape
    assert np.abs(spans[0] - spans[1]).max() <= 1 / 30 + 1 / 120 + 1e-9


def test_hysteresis_keeps_a_hovering_toe_in_contact():
    """A still toe whose height wobbles about the enter threshold stays in contact (it only leaves
    above LEAVE_HEIGHT); the plain measure, without hysteresis, flickers."""
    fps = 60.0
    F = 120
    pos = np.zeros((F, 2, 3))
    pos[:, 0, 1] = LEG
    h = ENTER_HEIGHT * LEG * (1.0 + 0.2 * np.sin(np.arange(F) * 0.9))
    pos[:, 1, 1] = h
    pos[0, 1, 1] = 0.0  # its lowest height
    locked = detect_contacts(pos, [1], UP, LEG, 1 / fps)[:, 0]
    measured = toe_contacts(pos, [1], UP, LEG, 1 / fps)[:, 0]
    assert locked.all()
    assert len(runs(measured)) > 5


def test_short_contacts_are_dropped_and_short_gaps_closed():
    mask = np.zeros(40, dtype=bool)
    mask[5:6] = True            # one frame: dropped
    mask[10:20] = True
    mask[21:30] = True          # a one-frame gap: closed
    mask[38:40] = True          # cut by the clip's end: kept
    out = clean_runs(mask, min_gap=2, min_length=3)
    assert runs(out) == [(10, 30), (38, 40)]
    enter = np.zeros(10, dtype=bool)
    enter[4] = True
    stay = np.zeros(10, dtype=bool)
    stay[2:8] = True
    assert runs(hysteresis(enter, stay)) == [(4, 8)]  # from the enter frame to the end of stay


def test_hold_strength():
    v = np.array([0.0, HOLD_SPEED, 0.5 * (HOLD_SPEED + FOLLOW_SPEED), FOLLOW_SPEED, 3.0]) * LEG
    np.testing.assert_allclose(hold_strength(v, LEG), [1.0, 1.0, 0.5, 0.0, 0.0])


def _lock(pos_src, pos_out, ratio, fps, release=0.1):
    """The lock's horizontal corrections of the toe (joint 1) of ``pos_out`` for the source
    ``pos_src``, and the output toe positions (F, 3) after them."""
    fc = foot_contacts(pos_src, [[1]], [1], UP, LEG, 1 / fps, 0.0, ratio)
    corr = ft.hold_corrections(pos_out, fc.contacts, [1], UP, release * fps, fc.guide, fc.hold)
    return fc, pos_out[:, 1] + corr[:, 0]


@pytest.mark.parametrize("fps", [30.0, 120.0])
@pytest.mark.parametrize("ratio", [0.8, 1.3])
def test_the_lock_holds_the_toe_and_is_never_faster_than_the_source(fps, ratio):
    """An output whose toe slides during every stance (0.2 leg lengths per second, and a little
    ahead of the source's swing): with the lock its toe stands still while the source's does,
    and over every step that touches a contact it is no faster than the source's toe times the
    leg ratio (the catch-up check of the quality table, by construction here)."""
    src, known = steps(fps, phase=0.013)
    out = ratio * src.copy()
    t = np.arange(src.shape[0]) / fps
    slide = 0.2 * ratio * LEG * t  # drifts on in the stance and in the swing
    out[:, 1, 0] += slide + 0.02 * ratio * LEG * np.sin(7 * t)
    fc, toe = _lock(src, out, ratio, fps)
    contacts = fc.contacts[:, 0]
    assert contacts.sum() > 0.5 * known.sum()
    leg_out = ratio * LEG
    v_out = np.linalg.norm(np.diff(toe, axis=0)[:, [0, 2]], axis=-1) / leg_out * fps
    v_src = horizontal_speeds(src, [1], UP, 1 / fps)[:, 0] / LEG
    touch = contacts[:-1] | contacts[1:]
    assert (v_out[touch] <= v_src[touch] + 1e-9).all()
    # the measure's view: the output's toe skates less than a tenth of the unlocked one's
    measured = toe_contacts(src, [1], UP, LEG, 1 / fps)
    locked_pos = out.copy()
    locked_pos[:, 1] = toe
    _, skate = contact_skating(locked_pos, measured, [1], UP, leg_out, 1 / fps)
    _, skate_free = contact_skating(out, measured, [1], UP, leg_out, 1 / fps)
    assert skate < 0.1 * skate_free
    _, worst, _ = toe_catch_up(locked_pos, src, measured, [1], UP, leg_out, LEG, 1 / fps)
    assert worst <= 1e-9 < CATCH_UP_MARGIN
    # inside a stance, away from landing and take-off, the toe does not move at all
    a, b = runs(known)[1]
    assert np.abs(toe[a + 1:b - 1] - toe[a + 1]).max() < 1e-12


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_the_lock_lets_go_after_the_contact(fps):
    """After each contact the correction blends out within the release time (the output's own
    swing comes back), and a contact that starts carries on from where the toe actually is."""
    src, known = steps(fps, seconds=2.2, phase=0.013)
    out = src.copy()
    out[:, 1, 0] += 0.3 * LEG * np.arange(src.shape[0]) / fps
    release = 0.1
    fc, toe = _lock(src, out, 1.0, fps, release)
    corr = toe - out[:, 1]
    contacts = fc.contacts[:, 0]
    n = int(np.ceil(release * fps))
    for a, b in runs(contacts):
        if b + n + 1 < contacts.size and not contacts[b:b + n + 1].any():
            assert np.abs(corr[b + n + 1]).max() < 1e-12
            assert np.abs(corr[b - 1]).max() > 0.01 * LEG
    # continuity: no step of the locked toe is longer than the unlocked one's plus the release
    steps_out = np.linalg.norm(np.diff(toe, axis=0), axis=-1)
    steps_free = np.linalg.norm(np.diff(out[:, 1], axis=0), axis=-1)
    assert (steps_out <= steps_free + np.abs(corr).max() * 1.6 / n + 1e-12).all()


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_the_body_shift_does_not_drift(fps):
    """An output whose whole body slides on at 0.2 leg lengths per second against the source (a
    target whose steps are shorter): the body's shift that holds the toe does not accumulate
    (without the high-pass it ends 2.3 leg lengths behind after 20 s and 7 after 60 s), it stays
    within the slide over PATH_HOLD seconds however long the clip, and the legs' corrections on
    top still hold the toe still inside every stance."""
    import dataclasses

    worst = {}
    for seconds in (20.0, 60.0):
        src, known = steps(fps, seconds=seconds, phase=0.013)
        out = src.copy()
        out[:, :, 0] += 0.2 * LEG * np.arange(src.shape[0])[:, None] / fps
        fc = foot_contacts(src, [[1]], [1], UP, LEG, 1 / fps, 0.0, 1.0)
        assert fc.path_hold == PATH_HOLD and fc.frame_time == 1 / fps
        kw = dict(strength=1.0, blend_frames=0.1 * fps, smooth_frames=0.05 * fps)
        drift = ft.body_shift(out, dataclasses.replace(fc, path_hold=0.0), **kw)
        assert abs(drift[-1, 0]) > 0.1 * seconds * LEG  # the accumulated shift: the body falls behind
        shift = ft.body_shift(out, fc, **kw)
        worst[seconds] = np.abs(shift).max()
        assert worst[seconds] <= 0.2 * LEG * PATH_HOLD, worst
        moved = out + shift[:, None, :]
        corr = ft.hold_corrections(moved, fc.contacts, [1], UP, 0.1 * fps, fc.guide, fc.hold)
        toe = moved[:, 1] + corr[:, 0]
        for a, b in runs(known)[1:-1]:
            assert np.abs(toe[a + 1:b - 1] - toe[a + 1]).max() < 1e-9
    assert worst[60.0] <= worst[20.0] + 1e-3 * LEG  # bounded, not growing with the clip


def test_a_range_is_solved_with_the_frames_its_body_shift_reads():
    """``--frames``: the solve reads past a range's end what the body shift's high-pass reads (3
    sigmas of PATH_HOLD) and the 1 s of the smoothing and the contacts."""
    from mocap_retarget.ops.steps import CONTEXT

    assert CONTEXT >= 1.0 + 3.0 * PATH_HOLD


def test_toe_catch_up_measures_a_pop():
    """A toe that jumps ahead on the step after landing is caught by the catch-up measure."""
    fps = 30.0
    src, known = steps(fps, phase=0.013)
    out = src.copy()
    a, b = runs(known)[1]
    out[a + 1:, 1, 0] += 0.05 * LEG  # 0.05 leg in one frame: 1.5 leg/s faster than the source
    measured = toe_contacts(src, [1], UP, LEG, 1 / fps)
    per_frame, worst, frame = toe_catch_up(out, src, measured, [1], UP, LEG, LEG, 1 / fps)
    assert frame == a and worst == pytest.approx(1.5, rel=1e-9)
    assert per_frame[a] == worst and (per_frame[:a] == 0).all()
    _, skate = contact_skating(out, measured, [1], UP, LEG, 1 / fps)
    _, skate_src = contact_skating(src, measured, [1], UP, LEG, 1 / fps)
    assert skate_src == 0.0 and skate > 0.0


def _leg(bend: float, F: int):
    """A hip at the origin, a knee and an ankle of a leg with bones 0.5 and 0.45 (F, 3 each),
    the knee ``bend`` (its distance from the hip-ankle line) in front of that line."""
    l1, l2 = 0.5, 0.45
    a = np.sqrt(l1 ** 2 - bend ** 2)
    d = a + np.sqrt(l2 ** 2 - bend ** 2)
    hip = np.zeros((F, 3))
    knee = np.broadcast_to([bend, -a, 0.0], (F, 3)).copy()
    ankle = np.broadcast_to([0.0, -d, 0.0], (F, 3)).copy()
    return hip, knee, ankle, l1, l2


def test_the_soft_knee_keeps_a_straight_leg_from_swinging_its_knee():
    """A leg straight to 1.4e-4 of its reach whose ankle the lock moves by 3e-5 of the leg from
    frame to frame (a held toe's noise): exact IK moves the knee 16x as far as the target (the
    bend grows as the square root of the shortening), the lock's soft knee 2.8x. Where the leg is bent it gives what exact IK gives; a target at the ankle gives
    the knee back; the bones keep their lengths."""
    F = 200
    rng = np.random.default_rng(5)
    L = 0.95
    h = np.sqrt(2 * 0.5 * 0.45 * 1.4e-4 * L / L)  # bend of a leg 1.4e-4 L short of straight
    hip, knee, ankle, l1, l2 = _leg(h, F)
    noise = 3e-5 * L * rng.standard_normal((F, 3))
    knee_x, _ = ft.two_bone_ik(hip, knee, ankle, ankle + noise)
    knee_s, ankle_s = ft.two_bone_ik(hip, knee, ankle, ankle + noise, soft=ft.KNEE_SOFT)
    moved = np.linalg.norm(noise, axis=-1).mean()
    swing_x, swing_s = (np.linalg.norm(k - knee, axis=-1).mean() for k in (knee_x, knee_s))
    assert swing_x > 10 * moved  # exact: the knee swings
    assert swing_s < 4 * moved and swing_s < 0.25 * swing_x  # soft: a few times the target's move
    assert np.allclose(np.linalg.norm(knee_s - hip, axis=-1), l1, atol=1e-12)
    assert np.allclose(np.linalg.norm(ankle_s - knee_s, axis=-1), l2, atol=1e-12)
    same, _ = ft.two_bone_ik(hip, knee, ankle, ankle, soft=ft.KNEE_SOFT)
    assert np.abs(same - knee).max() < 1e-12
    # a bent leg (knee 0.2 in front of the line), steps of 2% of the leg: the ankle's reach
    # changes as exact IK's to (e / h)^2 / 2 of the change (0.028 of it at most here)
    hip, knee, ankle, _, _ = _leg(0.2, F)
    step = 0.02 * L * rng.standard_normal((F, 3))
    _, soft = ft.two_bone_ik(hip, knee, ankle, ankle + step, soft=ft.KNEE_SOFT)
    e = ft.KNEE_SOFT * 0.45
    reach, wanted = np.linalg.norm(soft, axis=-1), np.linalg.norm(ankle + step, axis=-1)
    change = np.abs(wanted - np.linalg.norm(ankle, axis=-1))
    assert (np.abs(reach - wanted) <= (e / 0.2) ** 2 * change + 1e-12).all()


def test_the_lock_holds_the_floor_exactly_with_a_soft_knee():
    """A straight leg whose foot is below the floor and whose toe the lock moves about: the soft
    knee alone would leave the foot short of the floor; the lock lifts it exactly onto it."""
    from mocap_retarget.core.kinematics import forward_kinematics

    F = 50
    rng = np.random.default_rng(3)
    parents = np.array([-1, 0, 1, 2, 3])  # pelvis, hip, knee, ankle, toe
    offsets = np.array([[0, 1.0, 0], [0.1, 0, 0], [0, -0.5, 0], [0, -0.45, 0], [0, -0.05, 0.1]])
    trans = np.broadcast_to(offsets, (F, 5, 3)).copy()
    local = np.broadcast_to(np.eye(3), (F, 5, 3, 3)).copy()
    bend = 0.004 * rng.standard_normal(F)  # a leg nearly straight: the hip and knee turn a little
    c, s = np.cos(bend), np.sin(bend)
    local[:, 1, 1, 1], local[:, 1, 1, 2], local[:, 1, 2, 1], local[:, 1, 2, 2] = c, -s, s, c
    local[:, 2, 1, 1], local[:, 2, 1, 2], local[:, 2, 2, 1], local[:, 2, 2, 2] = c, s, -s, c
    _, X = forward_kinematics(parents, local, trans)
    floor = X[:, 3:, 1].min() + 0.003  # every frame's foot a few mm below it
    corrections = np.zeros((F, 1, 3))
    corrections[:, 0, [0, 2]] = 2e-4 * rng.standard_normal((F, 2))
    lengths = np.linalg.norm(offsets, axis=1)
    out = ft.lock_feet(parents, local.copy(), trans, [[1, 2, 3, 4]], lengths, corrections, floor, UP, [[3, 4]])
    _, Y = forward_kinematics(parents, out, trans)
    assert Y[:, 3:, 1].min() >= floor - 1e-9
    assert np.allclose(np.linalg.norm(Y[:, 3] - Y[:, 2], axis=-1), 0.45, atol=1e-9)


def test_the_compiled_leg_turns_are_numpys(monkeypatch):
    """The foot lock's kernel (method._fastfeet.leg_turns: soft-knee IK, the floor's exact lift,
    the thigh's and shin's smallest turns) against the numpy steps of feet._leg_turns, on random
    legs: bent and straight, targets out of reach and at the ankle, with and without the toes'
    hint, feet left below the floor (lifted), frames held still (identity)."""
    from mocap_retarget.method import feet
    from mocap_retarget.method._fastfeet import leg_turns

    rng = np.random.default_rng(21)
    f = 2000
    hip = rng.normal(size=(f, 3))
    thigh = rng.normal(size=(f, 3)) * 0.1 + [0.0, -0.45, 0.0]
    shin = rng.normal(size=(f, 3)) * 0.1 + [0.0, -0.42, 0.0]
    shin[:200] = thigh[:200] * 0.9  # straight legs
    knee = hip + thigh
    ankle = knee + shin
    c = rng.normal(size=(f, 3)) * 0.05
    c[200:300] *= 40.0  # out of reach
    c[300:350] = 0.0  # at the ankle
    room = rng.normal(size=f) * 0.03
    up = np.array([0.0, 1.0, 0.0])
    moving = rng.random(f) > 0.1
    hint = rng.normal(size=(f, 3))
    for h in (hint, None):
        got = leg_turns(hip, knee, ankle, c, h, feet.KNEE_SOFT, room, up, moving)
        with monkeypatch.context() as mp:
            mp.setattr(feet._jit, "ready", lambda: False)
            want = feet._leg_turns(hip, knee, ankle, c, h, room, up, moving)
        for g, w in zip(got, want):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)
    short = room - (feet.two_bone_ik(hip, knee, ankle, ankle + c, hint, soft=feet.KNEE_SOFT)[1] - ankle) @ up
    assert (short > 0).sum() > 100 and (~moving).sum() > 100  # lifted feet, and still frames, are in it
    assert feet._jit.ready()  # with the kernel's module loaded, the lock takes the kernel
