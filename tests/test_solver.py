from __future__ import annotations

import numpy as np
import pytest

from mocap_retarget.method import distances as dd
from mocap_retarget.method import solver

PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 8, 10, 8, 12])


def _pdist(X):
    return np.linalg.norm(X[..., :, None, :] - X[..., None, :, :], axis=-1)


def _posture(rng, parents, bl):
    X = np.zeros((len(parents), 3))
    for j in range(1, len(parents)):
        v = rng.normal(size=3)
        X[j] = X[parents[j]] + bl[j] * v / np.linalg.norm(v)
    return X


def _motion(F, parents, bl, seed=0):
    """Smooth synthetic motion: bone directions oscillate in time."""
    rng = np.random.default_rng(seed)
    J = len(parents)
    a = rng.normal(size=(J, 3))
    b = rng.normal(size=(J, 3))
    ph = rng.uniform(0, 2 * np.pi, (J, 1))
    t = np.arange(F)[:, None, None] * 0.05
    dirs = a[None] + 0.8 * b[None] * np.sin(t + ph[None])
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    X = np.zeros((F, J, 3))
    for j in range(1, J):
        X[:, j] = X[:, parents[j]] + bl[j] * dirs[:, j]
    return X + 0.01 * np.arange(F)[:, None, None]


@pytest.fixture(scope="module")
def problem():
    rng = np.random.default_rng(5)
    bl = np.r_[0.0, rng.uniform(0.5, 1.5, len(PARENTS) - 1)]
    scale = np.ones(len(PARENTS))
    scale[[1, 2, 3]] = 1.3  # a "leg"
    return bl, dd.build_problem(PARENTS, bl, bl * scale)


def test_stress_matches_definition():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6, 3))
    delta = np.abs(rng.normal(size=(6, 6)))
    delta = delta + delta.T
    W = rng.uniform(size=(6, 6))
    W = W + W.T
    np.fill_diagonal(W, 0)
    s = 0.0
    for u in range(6):
        for v in range(u + 1, 6):
            s += 0.5 * W[u, v] * (np.linalg.norm(X[u] - X[v]) - delta[u, v]) ** 2
    assert solver.stress(X, delta, W) == pytest.approx(s)


def test_gradient_finite_differences():
    rng = np.random.default_rng(1)
    n = 8
    X = rng.normal(size=(n, 3))
    delta = _pdist(rng.normal(size=(n, 3))) * 1.2
    W = rng.uniform(0.2, 1, size=(n, n))
    W = W + W.T
    np.fill_diagonal(W, 0)
    g = solver.stress_gradient(X, delta, W)
    h = 1e-5
    num = np.zeros_like(X)
    for i in range(n):
        for c in range(3):
            E = np.zeros_like(X)
            E[i, c] = h
            num[i, c] = (solver.stress(X + E, delta, W) - solver.stress(X - E, delta, W)) / (2 * h)
    assert np.linalg.norm(g - num) / np.linalg.norm(num) < 1e-6
    np.testing.assert_allclose(g.sum(0), 0, atol=1e-12)  # no net force
    tq = np.cross(X - X.mean(0), g).sum(0)  # no torque
    np.testing.assert_allclose(tq, 0, atol=1e-10)


def test_gradient_coincident_points_finite():
    X = np.zeros((3, 3))
    X[2] = 1
    delta = np.ones((3, 3))
    W = 1 - np.eye(3)
    g = solver.stress_gradient(X, delta, W)
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("method", ["spectral", "lbfgs"])
def test_recovers_exact_configuration(method):
    rng = np.random.default_rng(2)
    bl = np.r_[0.0, rng.uniform(0.5, 1.5, len(PARENTS) - 1)]
    Xt = _posture(rng, PARENTS, bl)
    W = dd.priorities(dd.tree_paths(PARENTS))
    delta = _pdist(Xt)
    x0 = Xt + 0.05 * rng.normal(size=Xt.shape)
    res = solver.solve_frame(x0, delta, W, tol=1e-10, method=method)
    assert res.converged[0]
    assert res.stress[0] < 1e-14
    assert solver.stress(res.X[0], delta, W) == pytest.approx(res.stress[0], abs=1e-14)
    np.testing.assert_allclose(_pdist(res.X[0]), delta, atol=1e-6)
    assert solver.relative_gradient(res.X[0], delta, W) <= 1e-10 * 1.01


def test_identity_sequence_returns_source(problem):
    bl, prob = problem
    src = prob.points.to_points(_motion(30, PARENTS, bl))
    ratio = np.where(prob.pi > 0, 1.0, 0.0)
    res = solver.solve_sequence(src, ratio, prob.pi, start=src, mode="start")
    np.testing.assert_allclose(res.X, src, atol=1e-12)
    assert np.all(res.iterations == 0) and np.all(res.converged)
    assert np.all(res.stress < 1e-20)
    res = solver.solve_sequence(src, ratio, prob.pi)  # warm mode: moved by the source motion
    np.testing.assert_allclose(res.X, src, atol=1e-9)
    assert res.iterations.max() <= 2


@pytest.mark.parametrize("method", ["spectral", "lbfgs"])
@pytest.mark.parametrize("mode", ["warm", "start", "warm_start", "blend"])
def test_sequence_converges_and_matches_numpy(problem, method, mode):
    bl, prob = problem
    joints = _motion(40, PARENTS, bl, seed=3)
    src = prob.points.to_points(joints)
    start = src * 1.1
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-8, method=method, start=start,
                                mode=mode)
    assert res.X.shape == src.shape and res.iterations.dtype == np.int64
    assert res.all_converged
    delta = prob.target_distances(src)
    for f in (0, 17, 39):
        assert res.stress[f] == pytest.approx(solver.stress(res.X[f], delta[f], prob.pi), rel=1e-9)
        assert solver.relative_gradient(res.X[f], delta[f], prob.pi) <= 1e-8 * 1.01
    # bones of the target are nearly realised
    assert np.all(np.isfinite(res.X))


def test_modes_give_same_local_minimum(problem):
    bl, prob = problem
    src = prob.points.to_points(_motion(20, PARENTS, bl, seed=4))
    a = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-9, mode="warm")
    b = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-9, mode="start", method="lbfgs")
    np.testing.assert_allclose(a.stress, b.stress, rtol=1e-5)


def test_parallel_chunks_match_serial(problem):
    bl, prob = problem
    src = prob.points.to_points(_motion(400, PARENTS, bl, seed=6))
    tol = 1e-9
    ser = solver.solve_sequence(src, prob.ratio, prob.pi, tol=tol, n_jobs=1)
    par = solver.solve_sequence(src, prob.ratio, prob.pi, tol=tol, n_jobs=2)
    assert par.n_jobs == 2 and par.all_converged and ser.all_converged
    np.testing.assert_allclose(par.stress, ser.stress, rtol=1e-6, atol=1e-14)
    # same postures up to rigid motion / flat directions: compare distance matrices
    dser, dpar = _pdist(ser.X), _pdist(par.X)
    assert np.max(np.abs(dser - dpar)) < 1e-3 * dser.max()
    # rotation alignment onto the source removes the chunks' orientation difference
    sa = solver.solve_sequence(src, prob.ratio, prob.pi, tol=tol, n_jobs=1, align=True)
    pa = solver.solve_sequence(src, prob.ratio, prob.pi, tol=tol, n_jobs=2, align=True)
    np.testing.assert_allclose(sa.stress, ser.stress, rtol=1e-12)
    np.testing.assert_allclose(_pdist(sa.X), dser, atol=1e-9)
    np.testing.assert_allclose(sa.X.mean(1), ser.X.mean(1), atol=1e-9)
    assert np.max(np.abs(sa.X - pa.X)) < 1e-3 * dser.max()
    # given per-frame starts: chunks are exactly the serial computation
    ser = solver.solve_sequence(src, prob.ratio, prob.pi, tol=tol, start=src, mode="start", n_jobs=1)
    par = solver.solve_sequence(src, prob.ratio, prob.pi, tol=tol, start=src, mode="start", n_jobs=2)
    np.testing.assert_array_equal(par.X, ser.X)
    np.testing.assert_array_equal(par.iterations, ser.iterations)


def test_default_parallel_threshold(problem):
    bl, prob = problem
    src = prob.points.to_points(_motion(10, PARENTS, bl))
    assert solver.solve_sequence(src, prob.ratio, prob.pi).n_jobs == 1
    res = solver.solve_sequence(src, prob.ratio, prob.pi, parallel_min_frames=5)
    assert res.n_jobs >= 1 and res.all_converged


@pytest.mark.parametrize("method", ["spectral", "lbfgs"])
def test_nonconverged_frames_flagged(problem, method):
    bl, prob = problem
    src = prob.points.to_points(_motion(5, PARENTS, bl, seed=7))
    start = src + 0.3 * np.random.default_rng(0).normal(size=src.shape)
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-12, max_iter=3, method=method,
                                start=start, mode="start")
    assert not res.converged.any()
    assert res.fell_back.all()
    assert np.all(res.iterations <= 6)
    assert np.all(res.grad_rel > 1e-12)
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-12, max_iter=3, method=method,
                                start=start, mode="start", fallback=False)
    assert not res.converged.any() and not res.fell_back.any()
    # with a fallback budget the frames are rescued
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-8, max_iter=3, method=method,
                                start=start, mode="start", fallback_max_iter=2000)
    assert res.converged.all() and res.fell_back.all()


def test_align_rotation_recovers_rotation():
    rng = np.random.default_rng(8)
    ref = rng.normal(size=(4, 7, 3))
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    X = ref @ R.T + 5.0
    out = solver.align_rotation(X, ref)
    np.testing.assert_allclose(out - out.mean(1, keepdims=True), ref - ref.mean(1, keepdims=True),
                               atol=1e-12)
    np.testing.assert_allclose(out.mean(1), X.mean(1), atol=1e-12)


def test_forest_and_empty():
    parents = np.array([-1, 0, 1, -1, 3])
    bl = np.array([0, 1.0, 1.0, 0, 1.0])
    prob = dd.build_problem(parents, bl, 2 * bl)
    rng = np.random.default_rng(0)
    src = rng.normal(size=(3, 5, 3))
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-9)
    assert res.all_converged and np.all(np.isfinite(res.X))
    d = _pdist(res.X)
    np.testing.assert_allclose(d[:, 3, 4], 2 * _pdist(src)[:, 3, 4], rtol=1e-6)
    empty = solver.solve_sequence(np.zeros((0, 5, 3)), prob.ratio, prob.pi)
    assert empty.X.shape == (0, 5, 3)


def test_bad_input():
    W = 1 - np.eye(3)
    with pytest.raises(ValueError):
        solver.solve_sequence(np.zeros((2, 3, 3)), W, W, method="newton")
    with pytest.raises(ValueError):
        solver.solve_sequence(np.full((2, 3, 3), np.nan), W, W)
    with pytest.raises(ValueError):
        solver.solve_sequence(np.zeros((2, 3, 3)), W, W, start=np.zeros((1, 3, 3)))


@pytest.mark.parametrize("method", ["spectral", "lbfgs"])
def test_fixed_distances_replace_the_sources_on_their_pairs_only(problem, method):
    """``fixed`` pairs keep the given distance on every frame; the others follow the source: the
    solve is that of explicit per-frame target distances with the fixed ones in place."""
    bl, prob = problem
    src = prob.points.to_points(_motion(30, PARENTS, bl, seed=6))
    n = src.shape[1]
    fixed = np.full((n, n), np.nan)
    u, v = np.nonzero(np.triu(prob.pi > 0, 1))
    delta = prob.target_distances(src)
    for a, b in list(zip(u, v))[:4]:  # a few weighted pairs held at their first frame's length + 5%
        fixed[a, b] = fixed[b, a] = 1.05 * delta[0, a, b]
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-8, method=method, fixed=fixed)
    assert res.all_converged
    held = np.isfinite(fixed)
    delta[:, held] = fixed[held]
    for f in (0, 11, 29):
        assert res.stress[f] == pytest.approx(solver.stress(res.X[f], delta[f], prob.pi), rel=1e-9)
        assert solver.relative_gradient(res.X[f], delta[f], prob.pi) <= 1e-8 * 1.01
    with pytest.raises(ValueError, match="fixed distances"):
        solver.solve_sequence(src, prob.ratio, prob.pi, fixed=np.where(held, -1.0, np.nan))


@pytest.mark.parametrize("method", ["spectral", "lbfgs"])
def test_touch_ratios_blend_by_the_sources_distance(problem, method):
    """A pair given a touch ratio takes it while its source distance (times ``touch_scale``) is
    within ``touch_range[0]``, its own ratio from ``touch_range[1]`` on, a smooth step between:
    the solve is that of explicit per-frame targets computed so (numpy, outside the kernel)."""
    from mocap_retarget.method.problem import Touches

    bl, prob = problem
    src = prob.points.to_points(_motion(30, PARENTS, bl, seed=7))
    n = src.shape[1]
    ds = _pdist(src)
    u, v = np.nonzero(np.triu(prob.pi > 0, 1))
    spread = ds[:, u, v].max(axis=0) - ds[:, u, v].min(axis=0)
    chosen = np.argsort(-spread)[:6]  # the pairs whose distance moves most: in and out of touch
    pairs = np.zeros((n, n), dtype=bool)
    pairs[u[chosen], v[chosen]] = pairs[v[chosen], u[chosen]] = True
    scale = np.full((n, n), 0.15 / np.median(ds[:, u[chosen], v[chosen]]))  # about half the frames in touch
    touches = Touches(1.7, scale, pairs)
    res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=1e-8, method=method,
                                touch_ratio=np.where(pairs, touches.ratio, 0.0), touch_scale=scale,
                                touch_range=touches.range)
    assert res.all_converged
    delta = np.stack([touches.target_ratio(prob.ratio, ds[f], pairs, scale) * ds[f] for f in range(len(src))])
    t = ds[:, u[chosen], v[chosen]] * scale[u[chosen], v[chosen]]
    assert (t <= touches.range[0]).any() and (t >= touches.range[1]).any()  # both ends are met
    assert not np.allclose(delta, prob.target_distances(src))
    for f in (0, 11, 29):
        assert res.stress[f] == pytest.approx(solver.stress(res.X[f], delta[f], prob.pi), rel=1e-9)
        assert solver.relative_gradient(res.X[f], delta[f], prob.pi) <= 1e-8 * 1.01
    with pytest.raises(ValueError, match="touch_scale"):
        solver.solve_sequence(src, prob.ratio, prob.pi, touch_ratio=np.where(pairs, 1.7, 0.0))
    with pytest.raises(ValueError, match="finite"):
        solver.solve_sequence(src, prob.ratio, prob.pi, touch_ratio=np.where(pairs, -1.0, 0.0), touch_scale=scale)


def test_temporal_pull_slows_the_correction_where_only_the_anchor_holds(problem):
    """``temporal_weight`` pulls each frame towards its warm start (the previous frame's
    correction of the anchors carried over): the correction (X - anchors) changes less from frame
    to frame, the distances are still met about as well, 0 is the solve without it, and the
    chunks' warm-up frames join the serial track."""
    bl, prob = problem
    rng = np.random.default_rng(11)
    src = prob.points.to_points(_motion(120, PARENTS, bl, seed=7))
    anchors = src + 0.05 * rng.normal(size=src.shape)  # anchors that disagree a little, frame by frame
    kw = dict(tol=1e-9, start=anchors, mode="warm_start", anchor_weight=0.2)
    plain = solver.solve_sequence(src, prob.ratio, prob.pi, **kw)
    zero = solver.solve_sequence(src, prob.ratio, prob.pi, temporal_weight=0.0, **kw)
    np.testing.assert_array_equal(zero.X, plain.X)
    pulled = solver.solve_sequence(src, prob.ratio, prob.pi, temporal_weight=2.0, **kw)
    assert pulled.all_converged and plain.all_converged

    def change(res):
        c = res.X - anchors
        return np.linalg.norm(np.diff(c, axis=0), axis=-1).mean()

    assert change(pulled) < 0.7 * change(plain), (change(pulled), change(plain))
    # the distances (bones above all) are still met: the pull only takes what they leave free
    d_src, d_plain, d_pulled = _pdist(src) * prob.ratio, _pdist(plain.X), _pdist(pulled.X)
    bones = prob.counts == 2
    assert np.abs(d_pulled - d_src)[:, bones].max() < 2.0 * np.abs(d_plain - d_src)[:, bones].max() + 1e-3
    par = solver.solve_sequence(src, prob.ratio, prob.pi, temporal_weight=2.0, n_jobs=2, overlap=60, **kw)
    assert np.max(np.abs(par.X - pulled.X)) < 1e-3 * _pdist(pulled.X).max()
    with pytest.raises(ValueError):
        solver.solve_sequence(src, prob.ratio, prob.pi, temporal_weight=-1.0, **kw)


def _turned(h, axis, angle):
    """``h`` (3,) turned by ``angle`` (radians) about ``axis`` (Rodrigues)."""
    k = axis / np.linalg.norm(axis)
    return h * np.cos(angle) + np.cross(k, h) * np.sin(angle) + k * (k @ h) * (1 - np.cos(angle))


def test_turn_guard_is_nothing_within_its_limit_and_its_gradient_is_the_finite_differences():
    """:func:`solver.turn_guard`: exactly 0 (value and gradient) while the line of the two points
    is within the limit of the reference's, 1/2 w |h|^2 (theta - limit)^2 beyond, its gradient
    that of central differences, on the two points only, with no net force, and along the line
    the pull of a spring of the arc's length (w (theta - limit)^2 |h|)."""
    rng = np.random.default_rng(12)
    limit = np.radians(45.0)
    for trial in range(20):
        ref = rng.normal(size=(5, 3))
        r = ref[1] - ref[3]
        axis = np.cross(r, rng.normal(size=3))
        X = ref + 0.1 * rng.normal(size=ref.shape)
        for angle in (0.0, 0.3 * limit, 0.99 * limit):  # within: nothing at all
            X[1] = X[3] + 1.3 * _turned(r, axis, angle)
            value, grad = solver.turn_guard(X, ref, (1, 3), limit, 8.0)
            assert value == 0.0 and not grad.any()
        for angle in (1.2 * limit, np.radians(100.0), np.radians(170.0)):  # beyond
            X[1] = X[3] + 0.7 * _turned(r, axis, angle)
            value, grad = solver.turn_guard(X, ref, (1, 3), limit, 8.0)
            h = X[1] - X[3]
            theta = np.arccos(h @ r / np.linalg.norm(h) / np.linalg.norm(r))
            assert value == pytest.approx(0.5 * 8.0 * (h @ h) * (theta - limit) ** 2, rel=1e-12)
            num = np.zeros_like(X)
            for i in range(len(X)):
                for c in range(3):
                    E = np.zeros_like(X)
                    E[i, c] = 1e-6
                    num[i, c] = (solver.turn_guard(X + E, ref, (1, 3), limit, 8.0)[0]
                                 - solver.turn_guard(X - E, ref, (1, 3), limit, 8.0)[0]) / 2e-6
            assert np.linalg.norm(grad - num) <= 1e-6 * np.linalg.norm(num), (trial, angle)
            assert not grad[[0, 2, 4]].any()
            np.testing.assert_allclose(grad.sum(0), 0.0, atol=1e-12 * np.abs(grad).max())
            assert grad[1] @ h == pytest.approx(8.0 * (theta - limit) ** 2 * (h @ h), rel=1e-9)  # the spring's pull
    assert solver.turn_guard(X, ref, (1, 3), limit, 0.0) == (0.0, pytest.approx(np.zeros_like(X)))


def _python(kernel):
    """A solver kernel as plain python (the function numba and the AOT build compile)."""
    return getattr(kernel, "py_func", None) or kernel.__wrapped__


def test_objective_kernels_add_the_turn_guard_of_numpy():
    """The kernels' objective (their python functions, what numba and the AOT build compile):
    stress + anchors (``_fg``) + the turn guard (``_fg_turn``, added where the guard is on) is
    numpy's stress + anchors + :func:`solver.turn_guard`, value and gradient; within its limit the
    guard adds exactly nothing."""
    rng = np.random.default_rng(13)
    n = 7
    fg, turn = _python(solver._fg), _python(solver._fg_turn)
    for trial in range(6):
        X = rng.normal(size=(n, 3))
        ref = X + 0.2 * rng.normal(size=(n, 3))
        if trial % 2:  # turned far from the reference: the guard holds
            ref[[2, 5]] = ref[[5, 2]]
        delta = _pdist(rng.normal(size=(n, 3)))
        W = rng.uniform(0.2, 1, size=(n, n))
        W = W + W.T
        np.fill_diagonal(W, 0)
        mu = rng.uniform(0, 0.5, n)
        limit, weight = np.radians(45.0), 5.0
        r = ref[2] - ref[5]
        tg = np.r_[weight, limit, np.cos(limit), r / np.linalg.norm(r)]
        g = np.zeros((n, 3))
        f = fg(X, W, delta, g, ref, mu, np.zeros((3, n)))
        g0 = g.copy()
        t = turn(X, g, np.array([2, 5]), tg)
        tv, tgrad = solver.turn_guard(X, ref, (2, 5), limit, weight)
        assert (tv > 0) == bool(trial % 2)
        anchor = 0.5 * (mu * ((X - ref) ** 2).sum(1)).sum()
        assert f == pytest.approx(solver.stress(X, delta, W) + anchor, rel=1e-12)
        assert t == pytest.approx(tv, rel=1e-12, abs=0.0)
        want = solver.stress_gradient(X, delta, W) + mu[:, None] * (X - ref) + tgrad
        np.testing.assert_allclose(g, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
        if not tv:
            assert t == 0.0 and np.array_equal(g, g0)


@pytest.mark.parametrize("method", ["spectral", "lbfgs"])
def test_turn_guard_holds_the_solved_line_within_its_limit(problem, method):
    """With anchors whose line between two points is turned half a turn from the source's (the
    two swapped), the distances turn the solved line back, and the guard stops it at its limit:
    the compiled solve (``turn_points``) is at a stationary point of stress + anchors +
    :func:`solver.turn_guard` (numpy), its reported value theirs; a limit no solved frame passes
    gives the same floats as no guard (the guard acts only on a frame whose solution turned past
    its limit: that frame is solved again with it)."""
    bl, prob = problem
    src = prob.points.to_points(_motion(30, PARENTS, bl, seed=8))
    delta = prob.target_distances(src)
    start = src.copy()
    a, b = 1, 4  # the root's first two children: a "pelvis's hips"
    start[:, [a, b]] = src[:, [b, a]]
    kw = dict(tol=1e-7, method=method, start=start, mode="start", anchor_weight=0.05)
    plain = solver.solve_sequence(src, prob.ratio, prob.pi, **kw)

    def angles(X):
        h, r = X[:, a] - X[:, b], start[:, a] - start[:, b]
        return np.degrees(np.arccos((h * r).sum(-1) / np.linalg.norm(h, axis=-1) / np.linalg.norm(r, axis=-1)))

    assert angles(plain.X).min() > 90  # turned back towards the source's
    limit = np.radians(45.0)
    held = solver.solve_sequence(src, prob.ratio, prob.pi, turn_points=(a, b), turn_limit=limit, turn_weight=10.0,
                                 **kw)
    assert held.all_converged
    assert angles(held.X).max() <= 47.0  # the limit and what the distances push past it
    for f in (0, 13, 29):
        X = held.X[f]
        tv, tgrad = solver.turn_guard(X, start[f], (a, b), limit, 10.0)
        anchor = 0.5 * 0.05 * ((X - start[f]) ** 2).sum()
        assert tv > 0
        assert held.stress[f] == pytest.approx(solver.stress(X, delta[f], prob.pi) + anchor + tv, rel=1e-9)
        grad = solver.stress_gradient(X, delta[f], prob.pi) + 0.05 * (X - start[f]) + tgrad
        assert np.linalg.norm(grad) <= 1e-7 * prob.pi.max() * np.linalg.norm(X - X.mean(0)) * 1.01
    # a limit just past every solved frame's turn: nothing changes, though the solve's iterates
    # passed it (they came from the swapped start, half a turn away)
    idle = solver.solve_sequence(src, prob.ratio, prob.pi, turn_points=(a, b),
                                 turn_limit=np.radians(angles(plain.X).max() + 0.5), turn_weight=10.0, **kw)
    np.testing.assert_array_equal(idle.X, plain.X)
    np.testing.assert_array_equal(idle.iterations, plain.iterations)
    with pytest.raises(ValueError, match="turn_points"):
        solver.solve_sequence(src, prob.ratio, prob.pi, turn_points=(a, a), turn_weight=1.0, **kw)
    with pytest.raises(ValueError, match="turn_limit"):
        solver.solve_sequence(src, prob.ratio, prob.pi, turn_points=(a, b), turn_limit=4.0, turn_weight=1.0, **kw)
    with pytest.raises(ValueError, match="start"):
        solver.solve_sequence(src, prob.ratio, prob.pi, turn_points=(a, b), turn_weight=1.0)
