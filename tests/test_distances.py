from __future__ import annotations

import numpy as np
import pytest

from mocap_retarget.method import distances as dd

# 3-joint chain 0 - 1 - 2
CHAIN = np.array([-1, 0, 1])
# star: root 0 with leaves 1, 2, 3
STAR = np.array([-1, 0, 0, 0])


def test_chain_counts_tau():
    counts = dd.tree_paths(CHAIN)
    np.testing.assert_array_equal(counts, [[1, 2, 3], [2, 1, 2], [3, 2, 1]])
    tau = dd.path_weights(CHAIN, [0.0, 2.0, 3.0])
    np.testing.assert_allclose(tau, [[0, 2, 5], [2, 0, 3], [5, 3, 0]])


def test_star_counts_tau():
    counts = dd.tree_paths(STAR)
    expect = np.array([[1, 2, 2, 2], [2, 1, 3, 3], [2, 3, 1, 3], [2, 3, 3, 1]])
    np.testing.assert_array_equal(counts, expect)
    tau = dd.path_weights(STAR, [5.0, 1.0, 2.0, 4.0])  # root entry ignored
    expect = np.array([[0, 1, 2, 4], [1, 0, 3, 5], [2, 3, 0, 6], [4, 5, 6, 0]], float)
    np.testing.assert_allclose(tau, expect)


def test_branching_tree_by_hand():
    #      0
    #     / \
    #    1   3
    #    |   |
    #    2   4 - 5
    parents = np.array([-1, 0, 1, 0, 3, 4])
    bl = np.array([0, 1.0, 2.0, 3.0, 4.0, 5.0])
    counts = dd.tree_paths(parents)
    assert counts[2, 5] == 6  # 2-1-0-3-4-5
    assert counts[2, 4] == 5
    assert counts[1, 3] == 3
    tau = dd.path_weights(parents, bl)
    assert tau[2, 5] == pytest.approx(2 + 1 + 3 + 4 + 5)
    assert tau[4, 5] == pytest.approx(5)
    assert tau[1, 4] == pytest.approx(1 + 3 + 4)
    np.testing.assert_allclose(tau, tau.T)


def test_forest_unreachable():
    parents = np.array([-1, 0, -1, 2])  # two trees {0,1} and {2,3}
    counts = dd.tree_paths(parents)
    assert counts[0, 2] == 0 and counts[1, 3] == 0 and counts[3, 0] == 0
    assert counts[0, 1] == 2 and counts[2, 3] == 2
    reach = dd.reachable(parents)
    assert not reach[1, 2] and reach[2, 3]
    tau = dd.path_weights(parents, [0, 1.0, 0, 2.0])
    assert tau[0, 3] == 0 and tau[2, 3] == 2
    pi = dd.priorities(counts)
    assert pi[0, 2] == 0 and pi[1, 3] == 0
    assert pi[0, 1] == 1 and pi[2, 3] == 1
    prob = dd.build_problem(parents, [0, 1.0, 0, 2.0], [0, 2.0, 0, 1.0])
    assert prob.pi[0, 2] == 0 and prob.ratio[0, 2] == 0
    assert prob.ratio[0, 1] == pytest.approx(2.0) and prob.ratio[2, 3] == pytest.approx(0.5)


def test_bad_parents():
    with pytest.raises(ValueError):
        dd.tree_paths([-1, 2, 0])


def test_priorities_paper_example():
    # chain of 5 joints: |Pmax| = 5
    counts = dd.tree_paths(np.array([-1, 0, 1, 2, 3]))
    pi = dd.priorities(counts)
    assert np.all(np.diag(pi) == 0)
    for j in range(1, 5):
        assert pi[j - 1, j] == 1.0  # bones
    assert pi[0, 4] == pytest.approx(2 / 5)  # farthest pair
    assert pi[0, 2] == pytest.approx((5 - 3 + 2) / 5)
    # Pmax over both skeletons: a longer second skeleton lowers the priorities
    counts_b = dd.tree_paths(np.arange(-1, 6))  # 7-joint chain
    pi2 = dd.priorities(counts, counts_b)
    assert pi2[0, 1] == 1.0
    assert pi2[0, 4] == pytest.approx((7 - 5 + 2) / 7)


def test_normalized_distances_chain():
    X = np.array([[0.0, 0, 0], [2, 0, 0], [2, 3, 0]])  # bent chain, bones 2 and 3
    tau = dd.path_weights(CHAIN, [0, 2.0, 3.0])
    D = dd.normalized_distances(X, tau)
    assert D.shape == (1, 3, 3)
    np.testing.assert_allclose(D[0], [[0, 1, np.sqrt(13) / 5], [1, 0, 1], [np.sqrt(13) / 5, 1, 0]])
    delta = dd.target_distances(D, 2 * tau)
    np.testing.assert_allclose(delta[0, 0, 2], 2 * np.sqrt(13))
    # batched
    D2 = dd.normalized_distances(np.stack([X, 2 * X]), tau)
    np.testing.assert_allclose(D2[1], 2 * D2[0])


def test_zero_length_bone_merging_and_no_nan():
    # 0 -> 1 (zero length) -> 2, 0 -> 3 ; joint 1 coincides with 0
    parents = np.array([-1, 0, 1, 0, 3])
    bla = np.array([0, 0.0, 1.0, 2.0, 1.5])
    blb = np.array([0, 0.0, 1.3, 2.0, 0.0])  # joint 4 zero-length in the target only
    pm = dd.merge_points(parents, bla, blb)
    np.testing.assert_array_equal(pm.joint_point, [0, 0, 1, 2, 2])
    np.testing.assert_array_equal(pm.point_joint, [0, 2, 3])
    np.testing.assert_array_equal(pm.point_parents, [-1, 0, 0])
    assert pm.n_points == 3 and pm.n_joints == 5
    X = np.arange(15, dtype=float).reshape(1, 5, 3)
    P = pm.to_points(X)
    np.testing.assert_array_equal(P[0], X[0, [0, 2, 3]])
    back = pm.to_joints(P)
    np.testing.assert_array_equal(back[0, 1], X[0, 0])
    np.testing.assert_array_equal(back[0, 4], X[0, 3])

    # unmerged: tau has zeros off the diagonal, yet nothing is NaN/inf
    tau = dd.path_weights(parents, bla)
    assert tau[0, 1] == 0
    Xj = np.zeros((2, 5, 3))
    Xj[:, 2] = [0, 1, 0]
    Xj[:, 3] = [2, 0, 0]
    Xj[:, 4] = [3.5, 0, 0]
    D = dd.normalized_distances(Xj, tau)
    assert np.all(np.isfinite(D)) and D[0, 0, 1] == 0
    # coincident points everywhere also fine
    assert np.all(np.isfinite(dd.normalized_distances(np.zeros((1, 5, 3)), tau)))

    prob = dd.build_problem(parents, bla, blb)
    assert prob.pi.shape == (3, 3)
    for a in (prob.tau1, prob.tau2, prob.ratio, prob.pi):
        assert np.all(np.isfinite(a))
    # tau on points is the tau between representative joints (path through merged joints)
    assert prob.tau1[1, 2] == pytest.approx(1.0 + 2.0)
    assert prob.tau2[1, 2] == pytest.approx(1.3 + 2.0)
    assert prob.ratio[0, 1] == pytest.approx(1.3)
    np.testing.assert_array_equal(prob.pi > 0, ~np.eye(3, dtype=bool))
    delta = prob.target_distances(P)
    assert delta.shape == (1, 3, 3) and np.all(np.isfinite(delta))


def test_merge_tolerance_float32_noise():
    parents = np.array([-1, 0, 1, 2])
    bl = np.array([0, 7.5, 3.75e-7, 2.0])  # float32 round-off on a zero OFFSET
    pm = dd.merge_points(parents, bl)
    np.testing.assert_array_equal(pm.joint_point, [0, 1, 1, 2])
    pm = dd.merge_points(parents, bl, tol=1e-9)
    assert pm.n_points == 4


def test_build_problem_bones_scaled():
    rng = np.random.default_rng(1)
    parents = np.array([-1, 0, 1, 2, 0, 4, 0])
    bl = rng.uniform(0.5, 2, 7)
    prob = dd.build_problem(parents, bl, 1.5 * bl)
    off = ~np.eye(7, dtype=bool)
    np.testing.assert_allclose(prob.ratio[off], 1.5)
    assert prob.pi.max() == 1.0
    assert prob.pi[off].min() == pytest.approx(2 / prob.counts.max())


def test_vectorised_tau_matches_bruteforce():
    rng = np.random.default_rng(3)
    J = 25
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, J)])
    bl = rng.uniform(0, 1, J)
    tau = dd.path_weights(parents, bl)
    counts = dd.tree_paths(parents)

    def chain(u):
        out = [u]
        while parents[out[-1]] >= 0:
            out.append(parents[out[-1]])
        return out

    for u in range(J):
        cu = chain(u)
        for v in range(J):
            cv = chain(v)
            lca = next(a for a in cu if a in cv)
            path = cu[: cu.index(lca) + 1] + cv[: cv.index(lca)]
            assert counts[u, v] == len(path)
            expect = sum(bl[a] for a in cu[: cu.index(lca)]) + sum(bl[a] for a in cv[: cv.index(lca)])
            assert tau[u, v] == pytest.approx(expect, abs=1e-12)


def test_a_rescaled_copy_is_told_from_a_rig_of_other_proportions():
    """A target whose shared-tree edges are the source's times a few factors is a rescaled copy
    (its pairs keep tau2 / tau1, the same-tree ratio); one whose edges all scale differently is
    not (its pairs take the median of the poses' distance ratios)."""
    from mocap_retarget.method.distances import _rescaled_copy

    has = np.array([False, True, True, True, True])
    src = np.array([0.0, 1.0, 2.0, 1.5, 0.7])
    assert _rescaled_copy(has, src, src * np.array([1, 1.25, 1.25, 0.85, 1.0]), 1e-9)
    many = np.r_[False, np.ones(9, dtype=bool)]
    lengths = np.linspace(1, 2, 10)
    assert not _rescaled_copy(many, lengths, lengths * np.linspace(0.5, 1.5, 10), 1e-9)
    assert _rescaled_copy(many, lengths, lengths * 1.3, 1e-9)
    # a bone of zero length in one skeleton only is not a rescaling
    assert not _rescaled_copy(has, src, np.array([0.0, 1.0, 0.0, 1.5, 0.7]), 1e-9)
