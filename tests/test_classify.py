"""Motion classification of Poincaré sequences (gearbox_sim_node.analysis.classify) on systems with known
answers: periodic responses, the logistic map's period-doubling cascade and period-3 window, a two-frequency
quasi-periodic signal, the fully chaotic logistic map and the Hénon map."""

import math

import numpy as np
import pytest

from gearbox_sim_node.analysis.classify import (
    MIN_POINTS_LYAPUNOV,
    MIN_POINTS_ZERO_ONE,
    MOTIONS,
    Classification,
    classify_points,
    count_clusters,
    largest_lyapunov,
    zero_one_test,
)

LN2 = math.log(2.0)
HENON_LAMBDA = 0.419  # largest Lyapunov exponent of the Hénon map a = 1.4, b = 0.3 (nats per iterate)


def logistic(r: float, n: int, x0: float = 0.3, transient: int = 2000) -> np.ndarray:
    x = x0
    for _ in range(transient):
        x = r * x * (1.0 - x)
    out = np.empty(n)
    for i in range(n):
        x = r * x * (1.0 - x)
        out[i] = x
    return out


def henon_x(n: int, a: float = 1.4, b: float = 0.3, transient: int = 1000) -> np.ndarray:
    x, y = 0.1, 0.1
    for _ in range(transient):
        x, y = 1.0 - a * x * x + y, b * x
    out = np.empty(n)
    for i in range(n):
        x, y = 1.0 - a * x * x + y, b * x
        out[i] = x
    return out


def two_frequency(n: int) -> tuple[np.ndarray, np.ndarray]:
    """x(t) = cos 2 pi t + 0.5 cos 2 pi sqrt2 t and x'(t), sampled at t = k (once per period of the first)."""
    t = np.arange(n, dtype=float)
    w = 2.0 * math.pi * math.sqrt(2.0)
    x = np.cos(2.0 * math.pi * t) + 0.5 * np.cos(w * t)
    v = -2.0 * math.pi * np.sin(2.0 * math.pi * t) - 0.5 * w * np.sin(w * t)
    return x, v


def periodic_response(n: int, t0: float = 0.137) -> np.ndarray:
    """A forced periodic response (static offset, fundamental, 2nd harmonic; period 1) and its rate, sampled
    once per forcing period."""
    t = np.arange(n) + t0
    x = 2.0e-5 + 1.0e-5 * np.cos(2 * math.pi * t + 0.3) + 3.0e-6 * np.sin(4 * math.pi * t)
    v = -2 * math.pi * 1.0e-5 * np.sin(2 * math.pi * t + 0.3) + 4 * math.pi * 3.0e-6 * np.cos(4 * math.pi * t)
    return np.column_stack([x, v])


# -------------------------------------------------------------------------------------------- period-n

def test_periodic_response_once_per_period_is_period_1():
    pts = periodic_response(200)
    for points in (pts, pts[:, 0]):
        c = classify_points(points)
        assert (c.motion, c.period, c.clusters) == ("period", 1, 1)
        assert np.isnan(c.zero_one_k) and c.lyapunov is None
        assert "period-1" in c.evidence


def test_periodic_response_with_tiny_noise_is_period_1():
    pts = periodic_response(200)
    rng = np.random.default_rng(1)
    noisy = pts + 1e-9 * np.abs(pts).max(axis=0) * rng.standard_normal(pts.shape)
    assert not np.array_equal(noisy[1:], noisy[:-1])       # really not constant
    c = classify_points(noisy)
    assert (c.motion, c.period, c.clusters) == ("period", 1, 1)
    # the noise is far below the tolerance, which is at least 1e-6 of the magnitude
    assert c.tolerance >= 1e-6 * np.abs(pts[:, 0]).max() * (1 - 1e-12)


def test_constant_sequence_is_period_1_with_and_without_scale():
    c = classify_points(np.zeros(100), scale=1e-6)
    assert (c.motion, c.period, c.clusters) == ("period", 1, 1)
    assert c.tolerance == pytest.approx(1e-9)
    c = classify_points(np.full((100, 2), 3.0e-5))           # spread 0: the magnitude floor sets the scale
    assert (c.motion, c.period) == ("period", 1)
    assert c.tolerance == pytest.approx(1e-3 * 1e-3 * 3.0e-5)
    assert classify_points(np.zeros(100)).period == 1        # identically zero, no scale


def test_floor_sets_only_the_tolerance_small_real_splitting_is_resolved():
    # a period-2 orbit whose two points differ by 1e-5 of the mean: below the floor, still above the tolerance
    x = 1.0 + 1e-5 * (np.arange(100) % 2)
    c = classify_points(x)
    assert (c.motion, c.period, c.clusters) == ("period", 2, 2)


def test_logistic_period_doubling():
    c2 = classify_points(logistic(3.2, 200))
    assert (c2.motion, c2.period, c2.clusters) == ("period", 2, 2)
    c4 = classify_points(logistic(3.5, 200))
    assert (c4.motion, c4.period, c4.clusters) == ("period", 4, 4)


def test_logistic_period_3_window():
    c = classify_points(logistic(3.83, 200))
    assert (c.motion, c.period, c.clusters) == ("period", 3, 3)


def test_period_above_max_period_is_not_reported_as_period():
    c = classify_points(logistic(3.5, 200), max_period=2)
    assert c.motion != "period" and c.period is None
    assert "repeats with period 4" in c.evidence


def test_period_needs_two_repetitions():
    # 5 values that never repeat: n = 2 is the largest period testable on 5 points, and fails
    c = classify_points(np.array([0.1, 0.5, 0.3, 0.9, 0.2]))
    assert c.motion != "period"
    assert classify_points(np.array([0.1, 0.5, 0.1, 0.5])).period == 2


def test_scatter_above_tolerance_is_flagged_and_a_wider_tolerance_recovers_the_period():
    x = logistic(3.2, 200) + 1e-3 * np.random.default_rng(2).standard_normal(200)   # spread ~0.33
    c = classify_points(x)                                   # tol ~3e-4 < scatter
    assert c.motion != "period" and "nearly period-2" in c.evidence
    c = classify_points(x, rel_tol=0.05)
    assert (c.motion, c.period, c.clusters) == ("period", 2, 2)


# ------------------------------------------------------------------------------------------ clustering

def test_the_direct_cluster_count_equals_the_k_d_tree_graph(monkeypatch):
    """Small point sets are counted by a direct pass over all pairs, large ones through a k-d tree and a sparse
    graph: both give the same single-linkage clusters, at the tolerance's boundary (distances exactly tol) and
    with chains that join far ends too."""
    import gearbox_sim_node.analysis.classify as classify

    rng = np.random.default_rng(3)
    cases = [(rng.normal(size=(60, 3)), 0.3), (rng.integers(0, 5, size=(80, 2)) * 0.25, 0.25),
             (np.repeat(np.arange(6.0), 15)[:, None] + 1e-4 * rng.normal(size=(90, 2)), 1e-3),
             (np.arange(40.0)[:, None] * 0.006, 0.01), (np.array([[0.0], [np.nan], [0.0]]), 0.1)]
    direct = [count_clusters(p, tol) for p, tol in cases]
    monkeypatch.setattr(classify, "DIRECT_CLUSTER_POINTS", 0)
    through_tree = [count_clusters(p[np.all(np.isfinite(p), axis=1)], tol) for p, tol in cases]
    assert direct[:4] == through_tree[:4]
    assert direct[3] == 1  # the chain of 40 points 0.006 apart is one cluster, 0.23 end to end
    assert direct[4] == 2 and through_tree[4] == 1  # a NaN row stands alone (the classifier drops it first)


def test_clustering_tolerance():
    scale, rel = 1.0, 1e-3
    tol = rel * scale
    assert count_clusters(np.array([0.0, 0.4 * tol]), tol) == 1
    assert count_clusters(np.array([0.0, 2.0 * tol]), tol) == 2
    # through the classifier: an alternating sequence is one cluster (period 1) or two (period 2)
    below = 0.5 + 0.4 * tol * (np.arange(50) % 2)
    above = 0.5 + 2.0 * tol * (np.arange(50) % 2)
    cb = classify_points(below, rel_tol=rel, scale=scale)
    ca = classify_points(above, rel_tol=rel, scale=scale)
    assert cb.tolerance == pytest.approx(tol) and ca.tolerance == pytest.approx(tol)
    assert (cb.clusters, cb.period) == (1, 1)
    assert (ca.clusters, ca.period) == (2, 2)


def test_clustering_is_per_column_scaled_and_2d():
    # column 2 in different units (x 1e6): a split of 2 tol in it alone makes two clusters
    base = np.column_stack([np.full(40, 1.0), np.full(40, 1.0e6)])
    split = base.copy()
    split[1::2, 1] += 2e-3 * 1.0e6
    c = classify_points(split, scale=[1.0, 1.0e6])
    assert (c.clusters, c.period) == (2, 2)
    assert c.tolerance == pytest.approx(1e-3)               # reported in the first column's units
    with pytest.raises(ValueError):
        classify_points(split, scale=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        classify_points(split, scale=0.0)


# ------------------------------------------------------------------------------- quasi-periodic / chaotic

def test_two_frequency_signal_is_quasi_periodic():
    x, v = two_frequency(300)
    c = classify_points(x)
    assert c.motion == "quasi-periodic" and c.period is None
    assert abs(c.zero_one_k) < 0.2
    assert c.lyapunov is not None and abs(c.lyapunov) < 0.02
    assert "agrees" in c.evidence
    c2 = classify_points(np.column_stack([x, v]))
    assert c2.motion == "quasi-periodic" and abs(c2.zero_one_k) < 0.2
    assert c2.clusters > 100                                # a closed curve, not a few clusters


def test_logistic_r4_is_chaotic():
    c = classify_points(logistic(4.0, 300))
    assert c.motion == "chaotic" and c.period is None
    assert c.zero_one_k > 0.8
    assert c.lyapunov == pytest.approx(LN2, rel=0.1)
    assert "agrees" in c.evidence


def test_largest_lyapunov_known_values():
    assert largest_lyapunov(logistic(4.0, 2000)) == pytest.approx(LN2, rel=0.1)
    assert largest_lyapunov(henon_x(2000)) == pytest.approx(HENON_LAMBDA, rel=0.1)
    assert largest_lyapunov(henon_x(2000), embedding=2) == pytest.approx(HENON_LAMBDA, rel=0.1)
    assert largest_lyapunov(henon_x(300)) == pytest.approx(HENON_LAMBDA, rel=0.1)
    assert abs(largest_lyapunov(two_frequency(300)[0])) < 0.02
    assert largest_lyapunov(logistic(3.5, 200)) == pytest.approx(0.0, abs=1e-6)   # period-4: no divergence


def test_henon_is_chaotic_at_sweep_length():
    c = classify_points(henon_x(150))
    assert c.motion == "chaotic" and c.zero_one_k > 0.8 and c.lyapunov > 0.2


def test_zero_one_test_values():
    periodic = logistic(3.5, 300)
    quasi = two_frequency(300)[0]
    assert zero_one_test(periodic) < 0.2
    assert zero_one_test(quasi) < 0.2
    assert zero_one_test(logistic(4.0, 300)) > 0.8
    assert zero_one_test(logistic(4.0, 300), method="regression") > 0.5
    assert zero_one_test(quasi, method="regression") < 0.2
    with pytest.raises(ValueError):
        zero_one_test(quasi, method="nope")


def test_deterministic():
    x = logistic(4.0, 200)
    assert zero_one_test(x) == zero_one_test(x)
    assert zero_one_test(x, seed=3) == zero_one_test(x, seed=3)
    assert classify_points(x) == classify_points(x)
    # another seed draws other frequencies c: a different, still chaotic, K
    assert zero_one_test(x, seed=1) != zero_one_test(x) and zero_one_test(x, seed=1) > 0.8


# ------------------------------------------------------------------------------------- short records

def test_short_sequences_degrade_gracefully():
    x = logistic(4.0, 30)
    assert np.isnan(zero_one_test(x)) and np.isnan(largest_lyapunov(x))
    c = classify_points(x)
    assert c.motion in MOTIONS and c.period is None
    assert np.isnan(c.zero_one_k) and c.lyapunov is None
    assert "too few points" in c.evidence and "not computed" in c.evidence
    assert 30 < MIN_POINTS_ZERO_ONE and 30 < MIN_POINTS_LYAPUNOV
    short = classify_points(logistic(4.0, 60))               # estimable but flagged
    assert short.motion == "chaotic" and "short record" in short.evidence
    assert classify_points(np.empty((0, 2))).clusters == 0


def test_non_finite_rows_are_dropped_and_constant_series_give_nan():
    pts = periodic_response(100)
    pts[7, 1] = np.nan
    pts[20, 0] = np.inf
    c = classify_points(pts)
    assert (c.motion, c.period, c.clusters) == ("period", 1, 1)
    assert np.isnan(zero_one_test(np.ones(200))) and np.isnan(largest_lyapunov(np.ones(200)))


def test_as_dict():
    c = classify_points(logistic(4.0, 200))
    d = c.as_dict()
    assert set(d) == {"motion", "period", "clusters", "tolerance", "zero_one_k", "lyapunov", "evidence"}
    assert d["motion"] == "chaotic" and isinstance(d["lyapunov"], float) and isinstance(d["clusters"], int)
    assert isinstance(c, Classification)
    assert classify_points(logistic(3.2, 100)).as_dict()["lyapunov"] is None


def test_without_a_second_opinion_the_motion_is_the_same_and_the_lyapunov_estimate_is_skipped():
    x, v = two_frequency(300)
    cases = [logistic(4.0, 300), henon_x(150), x, np.column_stack([x, v]), logistic(3.5, 200), logistic(4.0, 60)]
    for pts in cases:
        full = classify_points(pts)
        lean = classify_points(pts, second_opinion=False)
        assert (lean.motion, lean.period, lean.clusters) == (full.motion, full.period, full.clusters)
        assert lean.zero_one_k == full.zero_one_k or (np.isnan(lean.zero_one_k) and np.isnan(full.zero_one_k))
    chaotic = classify_points(logistic(4.0, 300), second_opinion=False)
    assert chaotic.lyapunov is None and "not asked for a second opinion" in chaotic.evidence


def test_without_a_second_opinion_an_undecided_0_1_test_still_gets_the_lyapunov_vote(monkeypatch):
    from gearbox_sim_node.analysis import classify as cl

    monkeypatch.setattr(cl, "zero_one_test", lambda series, **kw: 0.5)   # between K_REGULAR and K_CHAOTIC
    full = classify_points(logistic(4.0, 300))
    lean = classify_points(logistic(4.0, 300), second_opinion=False)
    assert lean == full and lean.lyapunov is not None and lean.motion == "chaotic"


def test_the_0_1_test_frequencies_are_reused_unchanged_across_records():
    from gearbox_sim_node.analysis import classify as cl

    x = logistic(4.0, 200)
    first = zero_one_test(x)
    for n in (100, 150, 250):                                  # other lengths in between
        zero_one_test(logistic(4.0, n))
    cs, rotations = cl._zero_one_frequencies(100, 0, 200)
    assert not rotations.flags.writeable and rotations.shape == (100, 200)
    cl._cached_zero_one_frequencies.cache_clear()
    assert zero_one_test(x) == first
    assert np.array_equal(cl._zero_one_frequencies(100, 0, 200)[1], rotations)
    long = cl.ZERO_ONE_CACHED_POINTS + 1                       # drawn afresh: the same frequencies, not kept
    assert np.array_equal(cl._zero_one_frequencies(100, 0, long)[0], cs)
    assert cl._cached_zero_one_frequencies.cache_info().currsize == 1
