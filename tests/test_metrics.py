"""Coverage metrics against hand-computed trajectories, and the shortest open path."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from heatmon_env.metrics import compute_metrics, sample_weights, shortest_open_path

DT = 0.05
POIS = np.array([[0.0, 0.0], [2.0, 0.0]])


def _record(xy: np.ndarray, speed: float = 0.0):
    """t, robot_xy, robot_vxy for one robot at the given (K, 2) positions."""
    k = xy.shape[0]
    t = np.arange(k) * DT
    vxy = np.zeros((k, 1, 2))
    vxy[:, 0, 0] = speed
    return t, xy[:, None, :], vxy


def test_sample_weights_sum_to_duration():
    t = np.array([0.0, 0.1, 0.3, 0.6])
    w = sample_weights(t)
    np.testing.assert_allclose(w, [0.05, 0.15, 0.25, 0.15])
    assert w.sum() == pytest.approx(0.6)


def test_parked_on_one_poi():
    xy = np.tile(POIS[0], (201, 1))  # 10 s on POI 1
    t, rxy, rv = _record(xy)
    m = compute_metrics(t, rxy, rv, POIS, 0.4)
    assert m.T == pytest.approx(10.0)
    np.testing.assert_allclose(m.T_n_i, [1.0, 0.0])
    np.testing.assert_allclose(m.T_f_max_i, [0.0, 1.0])
    np.testing.assert_allclose(m.T_f_i, [0.0, 10.0])
    assert m.T_f == pytest.approx(5.0)
    assert m.T_n == pytest.approx(0.5)
    assert m.T_o == pytest.approx(math.sqrt(0.5))
    assert m.V == 0.0
    # cumulative series: POI 1 covered all along, POI 2 never
    np.testing.assert_allclose(m.series.T_n_i[:, 0], t)
    np.testing.assert_allclose(m.series.T_n_i[:, 1], 0.0)
    np.testing.assert_allclose(m.series.T_f_max_i[:, 1], t)
    # no speed: T_n* is clipped to 0
    np.testing.assert_allclose(m.T_n_star, 0.0)


def test_alternating_between_two_pois():
    # 50 samples (2.5 s) on POI 1, 50 on POI 2, ..., 201 samples over 10 s
    k = np.arange(201)
    xy = np.where(((k // 50) % 2 == 0)[:, None], POIS[0], POIS[1])
    t, rxy, rv = _record(xy, speed=1.0)
    m = compute_metrics(t, rxy, rv, POIS, 0.4)
    # switches half-way between samples: each POI covered 5 s of the 10 s
    np.testing.assert_allclose(m.T_n_i, [0.5, 0.5])
    # longest gap 2.5 s for both (POI 2's first gap is 2.475 s: from t = 0 to 2.475)
    np.testing.assert_allclose(m.T_f_i, [2.5, 2.5])
    np.testing.assert_allclose(m.T_f_max_i, [0.25, 0.25])
    assert m.T_f == pytest.approx(2.5)
    assert m.T_o == pytest.approx(0.0, abs=1e-12)
    assert m.V == pytest.approx(1.0)
    s = m.series
    # at t = 2.45 (sample 49) POI 2 has waited since t = 0
    assert s.T_f_max_i[49, 1] == pytest.approx(2.45)
    assert s.T_f_max_i[49, 0] == pytest.approx(0.0)
    assert s.T_n_i[49, 0] == pytest.approx(2.45)
    # cumulative covered time is monotone and ends at T_n(i)
    assert np.all(np.diff(s.T_n_i, axis=0) >= -1e-12)
    np.testing.assert_allclose(s.T_n_i[-1], m.T_n_i * m.T)
    # T_n*: L_min = 2 m, T_min = 2 m / 1 m/s
    assert m.L_min == pytest.approx(2.0)
    coef = 0.5 - 2.0 / 10.0
    np.testing.assert_allclose(m.T_n_star, t * coef)


def test_never_near():
    xy = np.tile([5.0, 5.0], (101, 1))
    t, rxy, rv = _record(xy, speed=0.2)
    m = compute_metrics(t, rxy, rv, POIS, 0.4)
    np.testing.assert_allclose(m.T_n_i, 0.0)
    np.testing.assert_allclose(m.T_f_max_i, 1.0)
    assert m.T_f == pytest.approx(5.0)
    assert m.T_n == 0.0
    assert m.T_o == pytest.approx(1 / math.sqrt(2))
    assert m.V == pytest.approx(0.2)


def test_nearest_robot_covers():
    t = np.arange(11) * DT
    rxy = np.tile(POIS[None, :, :], (11, 1, 1))  # robot j parked on POI j
    m = compute_metrics(t, rxy, np.zeros_like(rxy), POIS, 0.4)
    np.testing.assert_allclose(m.T_n_i, [1.0, 1.0])
    assert m.T_f == 0.0


def test_single_sample_and_no_nan():
    rxy = np.array([[[0.1, 0.0]]])
    m = compute_metrics([0.0], rxy, np.zeros_like(rxy), POIS, 0.4)
    np.testing.assert_allclose(m.T_n_i, [1.0, 0.0])
    np.testing.assert_allclose(m.T_f_max_i, [0.0, 0.0])
    vals = [m.T_f, m.T_n, m.T_o, m.V, *m.T_n_star]
    assert all(np.isfinite(vals))
    # one POI: L_min = 0
    m = compute_metrics([0.0, 1.0], np.zeros((2, 1, 2)), np.zeros((2, 1, 2)), [[3.0, 3.0]], 0.4)
    assert m.L_min == 0.0 and m.T_o == pytest.approx(1.0)
    # one POI, parked on it: no travel, T_n* = t / M = t
    m = compute_metrics([0.0, 1.0], np.full((2, 1, 2), 3.0), np.zeros((2, 1, 2)), [[3.0, 3.0]],
                        0.4)
    np.testing.assert_allclose(m.T_n_star, [0.0, 1.0])
    assert m.T_n_i[0] == pytest.approx(1.0)


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="robot_xy"):
        compute_metrics([0.0, 1.0], np.zeros((3, 1, 2)), np.zeros((3, 1, 2)), POIS, 0.4)
    with pytest.raises(ValueError, match="poi_xy"):
        compute_metrics([0.0], np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((0, 2)), 0.4)
    with pytest.raises(ValueError, match="radius"):
        compute_metrics([0.0], np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), POIS, -1.0)
    with pytest.raises(ValueError, match="t: must be strictly increasing"):
        compute_metrics([0.0, 0.0], np.zeros((2, 1, 2)), np.zeros((2, 1, 2)), POIS, 0.4)


def test_shortest_open_path_known_cases():
    # points on a line, shuffled: the path is the segment, L = 3
    length, order = shortest_open_path([[0, 0], [3, 0], [1, 0], [2, 0]])
    assert length == pytest.approx(3.0)
    assert order in ([0, 2, 3, 1], [1, 3, 2, 0])
    # unit square: three sides
    length, order = shortest_open_path([[0, 0], [1, 0], [1, 1], [0, 1]])
    assert length == pytest.approx(3.0)
    assert sorted(order) == [0, 1, 2, 3]


@pytest.mark.parametrize("m", [2, 3, 5, 7])
def test_shortest_open_path_matches_brute_force(m):
    rng = np.random.default_rng(m)
    q = rng.uniform(0, 5, (m, 2))
    d = np.linalg.norm(q[:, None] - q[None], axis=-1)

    def length(p):
        return sum(d[a, b] for a, b in itertools.pairwise(p))

    best = min(length(p) for p in itertools.permutations(range(m)))
    got, order = shortest_open_path(q)
    assert got == pytest.approx(best)
    assert sorted(order) == list(range(m))
    assert length(order) == pytest.approx(got)


def test_shortest_open_path_heuristic_beyond_limit():
    q = np.random.default_rng(0).uniform(0, 5, (8, 2))
    exact, _ = shortest_open_path(q)
    with pytest.warns(UserWarning, match="heuristic"):
        approx, order = shortest_open_path(q, exact_limit=6)
    assert sorted(order) == list(range(8))
    length = sum(np.linalg.norm(q[a] - q[b]) for a, b in itertools.pairwise(order))
    assert approx == pytest.approx(length)  # the reported length is the order's length
    assert exact - 1e-9 <= approx <= 1.5 * exact


def test_smoothness_constant_velocity_is_zero():
    """A = 0 for a constant velocity (no acceleration), whatever its speed."""
    k = 101
    t = np.arange(k) * DT
    xy = np.zeros((k, 1, 2))
    vxy = np.tile([0.3, -0.4], (k, 1))[:, None, :]
    m = compute_metrics(t, xy, vxy, POIS, 0.4)
    assert m.V == pytest.approx(0.5)
    assert m.A == pytest.approx(0.0)


def test_smoothness_is_total_variation_per_time():
    """A = (1/T) sum ||v_{k+1} - v_k||: a bang-bang velocity against a ramp of equal V."""
    k = 201  # T = 10 s
    t = np.arange(k) * DT
    xy = np.zeros((k, 1, 2))
    # velocity reversing between +0.5 and -0.5 m/s along x every second: 9 jumps of 1 m/s
    sign = np.where((t // 1.0).astype(int) % 2 == 0, 1.0, -1.0)
    v_bang = np.zeros((k, 1, 2))
    v_bang[:, 0, 0] = 0.5 * sign
    m = compute_metrics(t, xy, v_bang, POIS, 0.4)
    jumps = np.count_nonzero(np.diff(sign))
    assert m.A == pytest.approx(jumps * 1.0 / 10.0)
    # a linear ramp 0 -> 1 m/s over 10 s: constant acceleration 0.1 m/s^2
    v_ramp = np.zeros((k, 1, 2))
    v_ramp[:, 0, 1] = t / 10.0
    assert compute_metrics(t, xy, v_ramp, POIS, 0.4).A == pytest.approx(0.1)
    # two robots: the mean of their values
    v_two = np.concatenate([v_bang, v_ramp], axis=1)
    m2 = compute_metrics(t, np.zeros((k, 2, 2)), v_two, POIS, 0.4)
    assert m2.A == pytest.approx(0.5 * (jumps / 10.0 + 0.1))


def test_smoothness_single_sample():
    m = compute_metrics(np.array([0.0]), np.zeros((1, 1, 2)), np.ones((1, 1, 2)), POIS, 0.4)
    assert m.A == 0.0


def _held_karp_one_subset_at_a_time(d):
    """The Held-Karp recursion pushed from one subset at a time (the reference)."""
    m = d.shape[0]
    full = 1 << m
    cost = np.full((full, m), np.inf)
    parent = np.full((full, m), -1, dtype=np.int64)
    for i in range(m):
        cost[1 << i, i] = 0.0
    bits = np.array([1 << i for i in range(m)])
    for s in sorted(range(1, full), key=int.bit_count):
        ends = np.flatnonzero(np.isfinite(cost[s]))
        free = np.flatnonzero((s & bits) == 0)
        if ends.size == 0 or free.size == 0:
            continue
        cand = cost[s][ends][:, None] + d[np.ix_(ends, free)]
        best = np.argmin(cand, axis=0)
        bestc = cand[best, np.arange(free.size)]
        nxt = s | bits[free]
        better = bestc < cost[nxt, free]
        cost[nxt[better], free[better]] = bestc[better]
        parent[nxt[better], free[better]] = ends[best[better]]
    last = int(np.argmin(cost[full - 1]))
    order, s = [last], full - 1
    while parent[s, order[-1]] >= 0:
        p = int(parent[s, order[-1]])
        s &= ~(1 << order[-1])
        order.append(p)
    return float(cost[full - 1, last]), order[::-1]


@pytest.mark.parametrize("m", [2, 3, 5, 9, 10])
def test_shortest_open_path_equals_the_subset_recursion(m):
    """The size-at-a-time Held-Karp gives the one-subset-at-a-time recursion's length bit
    for bit and its path, also where ties decide it (POIs on a unit grid)."""
    rng = np.random.default_rng(100 + m)
    for q in (rng.uniform(1, 5, (m, 2)), rng.integers(0, 3, (m, 2)).astype(float)):
        d = np.linalg.norm(q[:, None] - q[None], axis=-1)
        assert shortest_open_path(q) == _held_karp_one_subset_at_a_time(d)
