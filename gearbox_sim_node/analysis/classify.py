"""Classify the motion of one sweep step from its Poincaré points: period-n, quasi-periodic or chaotic.

A stepped speed sweep gives, per step, ``m`` Poincaré points (one state sample per mesh period, e.g. the
dynamic transmission error ``dte`` and its rate ``dte_rate``). :func:`classify_points` decides what kind of
motion produced them, in three stages.

1. **Tolerance.** Each column is divided by its own *scale*, so units do not matter. By default the scale is
   the column's spread (max - min), floored at :data:`MAGNITUDE_FLOOR` (``1e-3``) times the column's largest
   magnitude ``|x|_max``; the caller may pass a physical scale instead (e.g. the DTE amplitude), a scalar for
   every column or one per column. Two points are "the same" when they differ by at most
   ``tol = rel_tol * scale`` in every column (Chebyshev distance ``<= rel_tol`` in normalised coordinates).
   The floor is what makes a constant sequence (spread 0, or spread at round-off / solver-noise level)
   period-1 instead of a division by zero: with the default ``rel_tol = 1e-3`` the tolerance is never below
   ``1e-6 |x|_max``, so variations under a millionth of the signal's own size never split a cluster, while
   larger ones are still resolved (the floor only sets the tolerance, it never hides a real spread). A
   column that is identically zero gets scale 1.
2. **Period-n.** The motion is period-n for the smallest ``n <= max_period`` such that
   ``|x[k+n] - x[k]| <= tol`` for *every* k and every column, provided the record holds at least two
   repetitions (``m >= 2 n``; one point is period-1). Testing the recurrence of the sequence is more robust
   than counting clusters (a drifting or nearly locked quasi-periodic sequence can form few clusters
   without repeating). ``clusters`` is reported anyway: the number of single-linkage groups of points
   chained at distances ``<= tol`` (connected components of the "within tol" graph), which is ``n`` for a
   clean period-n orbit. A period-n orbit whose scatter (solver tolerance, impacts) exceeds ``tol`` is not
   period-n, and goes to the tests of stage 3 (which call it quasi-periodic when the scatter is small
   against the orbit, chaotic when the scatter dominates): choose ``rel_tol`` above the scatter.
   ``evidence`` warns when an aperiodic sequence is nearly period-n (recurrence error under
   :data:`NEAR_PERIOD`, 5 %, of the spread).
3. **Quasi-periodic or chaotic**, for a sequence that is not period-n, from two estimators computed on
   every column that is not constant (medians over the columns):

   * the Gottwald-Melbourne 0-1 test (:func:`zero_one_test`): ``K >= 0.7`` (:data:`K_CHAOTIC`) is chaotic
     evidence, ``K <= 0.3`` (:data:`K_REGULAR`) regular evidence, in between undecided;
   * the largest Lyapunov exponent of the Poincaré map (:func:`largest_lyapunov`), in nats per iterate:
     ``lambda > 0.05`` (:data:`LAMBDA_CHAOTIC`, separations growing e-fold within 20 mesh periods) is chaotic
     evidence, below regular (a quasi-periodic torus has ``lambda = 0``).

   The 0-1 test decides when it is clear and the Lyapunov exponent is the second opinion (``evidence`` says
   whether it agreed); when K is undecided the exponent decides; when the exponent is missing too,
   ``K > 0.5`` decides (flagged as weak). The 0-1 test goes first because the neighbour-divergence estimate
   is fooled by short records of a two-frequency torus in the section (its neighbours are too sparse), a
   case the 0-1 test handles; the exponent in turn rescues weak or banded chaos whose K is intermediate.

   These thresholds were set on a benchmark of 40 random cases per class and length (quasi-periodic
   closed curves with three harmonics, two-frequency tori, logistic r = 3.6-4, Hénon, Ikeda, the Ueda
   Duffing oscillator's Poincaré section, each clean and with 1e-3 relative noise): all classified right from
   100 points up; at 60 points ~85 % of the quasi-periodic and all chaotic cases.

**Minimum lengths.** The sweeps record ~60-300 points per step. The period test needs ``m >= 2 n``. The 0-1
test and the Lyapunov estimate need ``m >= 50`` (:data:`MIN_POINTS_ZERO_ONE`, :data:`MIN_POINTS_LYAPUNOV`)
and are reliable from ~100 points (:data:`RELIABLE_POINTS`); below 50 they return nan / None and
``evidence`` says so, below 100 ``evidence`` flags the record as short. With neither estimator an aperiodic
sequence is reported quasi-periodic and ``evidence`` says the decision is unsupported.

Everything is deterministic: the 0-1 test draws its frequencies ``c`` from a generator with a fixed seed.

References
----------
* G. A. Gottwald, I. Melbourne, "A new test for chaos in deterministic systems", Proc. R. Soc. Lond. A 460
  (2004) 603-611 (the test; the regression method).
* G. A. Gottwald, I. Melbourne, "On the implementation of the 0-1 test for chaos", SIAM J. Appl. Dyn. Syst. 8
  (2009) 129-145 (the modified displacement ``D_c`` and the correlation method).
* M. T. Rosenstein, J. J. Collins, C. J. De Luca, "A practical method for calculating largest Lyapunov
  exponents from small data sets", Physica D 65 (1993) 117-134.
* A. Wolf, J. B. Swift, H. L. Swinney, J. A. Vastano, "Determining Lyapunov exponents from a time series",
  Physica D 16 (1985) 285-317 (the divergence of neighbouring trajectories).
* M. B. Kennel, R. Brown, H. D. I. Abarbanel, "Determining embedding dimension for phase-space reconstruction
  using a geometrical construction", Phys. Rev. A 45 (1992) 3403-3411 (false nearest neighbours, used to pick
  the embedding dimension when none is given).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit
from scipy import fft as sfft
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

MOTIONS = ("period", "quasi-periodic", "chaotic")

#: Default scale floor, as a fraction of a column's largest magnitude (see the module docstring).
MAGNITUDE_FLOOR = 1e-3
#: Shortest sequence the 0-1 test is computed for.
MIN_POINTS_ZERO_ONE = 50
#: Shortest sequence the Lyapunov exponent is estimated from.
MIN_POINTS_LYAPUNOV = 50
#: Length from which both estimators were found reliable; shorter records are flagged in ``evidence``.
RELIABLE_POINTS = 100
#: 0-1 test: K at or above this is chaotic evidence, at or below ``K_REGULAR`` regular evidence.
K_CHAOTIC = 0.7
K_REGULAR = 0.3
#: Largest Lyapunov exponent (nats per iterate) above which the estimate is chaotic evidence.
LAMBDA_CHAOTIC = 0.05


@dataclass(frozen=True)
class Classification:
    """What one sweep step's Poincaré points say about the motion (see the module docstring)."""

    motion: str             #: one of :data:`MOTIONS`
    period: int | None      #: n for period-n, else None
    clusters: int           #: distinct Poincaré clusters at ``tolerance``
    tolerance: float        #: clustering tolerance in the units of the points (of the first column if several)
    zero_one_k: float       #: K of the 0-1 test (~0 regular, ~1 chaotic), nan if not computed
    lyapunov: float | None  #: largest Lyapunov exponent, nats per Poincaré iterate, None if not estimated
    evidence: str           #: one sentence: why this class

    def as_dict(self) -> dict:
        """Plain Python types (``zero_one_k`` may be nan)."""
        d = asdict(self)
        d["period"] = None if self.period is None else int(self.period)
        d["clusters"] = int(self.clusters)
        d["tolerance"] = float(self.tolerance)
        d["zero_one_k"] = float(self.zero_one_k)
        d["lyapunov"] = None if self.lyapunov is None else float(self.lyapunov)
        return d


# ----------------------------------------------------------------------------------------------- 0-1 test

def _finite_varying(series: np.ndarray) -> np.ndarray | None:
    """The finite values of ``series`` scaled to unit spread, or None when they are (numerically) constant."""
    x = np.asarray(series, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    spread = float(np.ptp(x))
    if not spread > 1e-12 * float(np.max(np.abs(x))) or not spread > 0.0:
        return None
    return (x - x.min()) / spread


#: Records up to this many points (a sweep step's are 100-600) keep the 0-1 test's frequencies between calls.
ZERO_ONE_CACHED_POINTS = 1000


def _zero_one_frequencies(n_c: int, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The 0-1 test's frequencies c and exp(i j c), j = 1..n, (n_c, n), read-only: the same for every record of
    a length, so kept for the short records that a sweep classifies by the thousand (at most a few MB)."""
    if n <= ZERO_ONE_CACHED_POINTS:
        return _cached_zero_one_frequencies(n_c, seed, n)
    return _draw_zero_one_frequencies(n_c, seed, n)


def _draw_zero_one_frequencies(n_c: int, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    cs = np.random.default_rng(seed).uniform(math.pi / 5.0, 4.0 * math.pi / 5.0, size=n_c)
    rotations = np.exp(1j * np.outer(cs, np.arange(1, n + 1)))
    cs.setflags(write=False)
    rotations.setflags(write=False)
    return cs, rotations


_cached_zero_one_frequencies = functools.lru_cache(maxsize=8)(_draw_zero_one_frequencies)


def zero_one_test(series: np.ndarray, *, n_c: int = 100, seed: int = 0, method: str = "correlation") -> float:
    """Gottwald-Melbourne 0-1 test for chaos of a scalar sequence: K ~ 0 regular, K ~ 1 chaotic.

    For each of ``n_c`` frequencies ``c`` drawn uniformly from (pi/5, 4 pi/5) by a generator seeded with
    ``seed``, the sequence phi(j), j = 1..N, drives the translation variables
    p_c(n) = sum_{j<=n} phi(j) cos(j c), q_c(n) = sum_{j<=n} phi(j) sin(j c). Their mean-square displacement
    M_c(n) (averaged over the N - n available starts) stays bounded for regular dynamics and grows linearly
    for chaotic dynamics. Then

    * ``method="correlation"`` (default; Gottwald & Melbourne 2009): the oscillatory term
      V_osc = E[phi]^2 (1 - cos nc)/(1 - cos c) is removed, D_c(n) = M_c(n) - V_osc, and
      K_c = corr(n, D_c(n)) over n = 1..n_cut;
    * ``method="regression"`` (Gottwald & Melbourne 2004): K_c = least-squares slope of log M_c(n) against
      log n over n = 1..n_cut.

    K is the median of K_c over c, which discards the isolated resonant c of a regular sequence. The
    correlation method is the sharper one (the regression K of a chaotic record of a few hundred points is
    only ~0.5-0.8) and is what :func:`classify_points` uses.

    ``n_cut = max(N // 3, 4)``, not the authors' N/10: on the ~60-300 iterates of a sweep step, N/10 leaves
    10-30 lags, whose frequency resolution (~pi/n_cut) makes every c within 0.1-0.3 rad of a spectral line of
    a regular signal look resonant, so that quasi-periodic records with a few harmonics scored K ~ 0.8. With
    N/3 they score K < 0.2 from 100 points on, while chaotic records keep K > 0.9.

    The input is the sequence of map iterates itself (a Poincaré sequence is not oversampled, which the test
    needs). Needs N >= :data:`MIN_POINTS_ZERO_ONE` finite values; nan below that and for a constant sequence.
    """
    if method not in ("correlation", "regression"):
        raise ValueError(f"method must be 'correlation' or 'regression', not {method!r}")
    phi = _finite_varying(series)
    if phi is None or phi.size < MIN_POINTS_ZERO_ONE:
        return math.nan
    n = phi.size
    n_cut = max(n // 3, 4)
    cs, rotations = _zero_one_frequencies(n_c, seed, n)
    z = np.cumsum(phi * rotations, axis=1)                                         # p + i q, (n_c, N)
    # sum_{j=0}^{N-1-lag} |z[j+lag] - z[j]|^2 = A(lag) + B(lag) - 2 Re C(lag), C by FFT autocorrelation
    a2 = np.abs(z) ** 2
    cum = np.concatenate([np.zeros((n_c, 1)), np.cumsum(a2, axis=1)], axis=1)     # cum[:, k] = sum_{j<k}
    lags = np.arange(1, n_cut + 1)
    tail = cum[:, -1:] - cum[:, lags]                                             # sum_{j>=lag}
    head = cum[:, n - lags]                                                       # sum_{j<N-lag}
    nfft = sfft.next_fast_len(2 * n)
    spec = sfft.fft(z, nfft, axis=1)
    corr = sfft.ifft(spec * np.conj(spec), axis=1)[:, lags]                       # sum_j z[j+lag] conj z[j]
    msd = (tail + head - 2.0 * corr.real) / (n - lags)
    msd = np.maximum(msd, 0.0)
    if method == "correlation":
        mean = phi.mean()
        d = msd - mean * mean * (1.0 - np.cos(np.outer(cs, lags))) / (1.0 - np.cos(cs))[:, None]
        xi = lags - lags.mean()
        dd = d - d.mean(axis=1, keepdims=True)
        den = np.sqrt(np.sum(xi * xi) * np.sum(dd * dd, axis=1))
        num = dd @ xi
        kc = np.divide(num, den, out=np.zeros_like(num), where=den > 0.0)
    else:
        lx = np.log(lags)
        lx = lx - lx.mean()
        ly = np.log(msd + 1e-300)
        ly = ly - ly.mean(axis=1, keepdims=True)
        kc = ly @ lx / np.sum(lx * lx)
    return float(np.median(kc))


# ------------------------------------------------------------------------------------ Lyapunov exponent

#: Rosenstein fit: the first divergence step used (step 0 -> 1 is the transient in which a neighbour's
#: separation turns into the most unstable direction).
LYAP_FIT_START = 1
#: The divergence counts as saturated when its mean log separation gets within this many nats of the mean
#: log distance between all pairs of points ...
LYAP_SATURATED = 1.0
#: ... and the slope is then fitted only while it stays more than this many nats below that level.
LYAP_LINEAR = 2.0


def _embed(x: np.ndarray, dim: int, delay: int) -> np.ndarray:
    """Forward delay vectors (x[i], x[i+delay], ..., x[i+(dim-1) delay]), one row per i."""
    rows = x.size - (dim - 1) * delay
    return np.stack([x[k * delay:k * delay + rows] for k in range(dim)], axis=1)


def _nearest(y: np.ndarray, candidates: int, theiler: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest neighbour (Euclidean) of each of the first ``candidates`` rows of ``y`` among those rows,
    excluding itself, temporal neighbours ``|i - j| <= theiler`` and exact duplicates (distance 0).
    Returns (index, distance), index -1 where no admissible neighbour exists."""
    pts = y[:candidates]
    idx_out = np.full(candidates, -1, dtype=np.int64)
    dist_out = np.full(candidates, np.inf)
    if candidates < 2:
        return idx_out, dist_out
    tree = cKDTree(pts)
    k = min(candidates, 2 * theiler + 8)
    todo = np.arange(candidates)
    while todo.size:
        dist, idx = tree.query(pts[todo], k=k)
        dist = dist.reshape(todo.size, -1)
        idx = idx.reshape(todo.size, -1)
        ok = (np.abs(idx - todo[:, None]) > theiler) & (dist > 0.0) & (idx < candidates)
        has = ok.any(axis=1)
        first = np.argmax(ok, axis=1)
        rows = np.nonzero(has)[0]
        idx_out[todo[rows]] = idx[rows, first[rows]]
        dist_out[todo[rows]] = dist[rows, first[rows]]
        if k >= candidates:
            break
        todo = todo[~has]
        k = min(candidates, 4 * k)
    return idx_out, dist_out


def embedding_dimension(series: np.ndarray, *, delay: int = 1, max_dim: int = 6, rtol: float = 10.0,
                        fraction: float = 0.02) -> int:
    """Smallest delay-embedding dimension with fewer than ``fraction`` false nearest neighbours.

    Kennel, Brown & Abarbanel (1992), first criterion: the nearest neighbour of a ``dim``-vector is false
    when the next delay coordinate separates the pair by more than ``rtol`` times their distance. (Their
    second, attractor-size criterion is left out: on a few hundred points it flags the sparse neighbours of
    any embedding and keeps raising the dimension.) Returns ``max_dim`` when no smaller dimension qualifies.
    """
    x = np.asarray(series, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0 or not np.ptp(x) > 0.0:
        return 1
    for dim in range(1, max_dim):
        y = _embed(x, dim + 1, delay)              # column ``dim`` is the next coordinate of each dim-vector
        if y.shape[0] < 10:
            return dim
        idx, dist = _nearest(y[:, :dim], y.shape[0], theiler=0)
        ok = idx >= 0
        if not ok.any():
            return dim
        extra = np.abs(y[ok, dim] - y[idx[ok], dim])
        if np.mean(extra > rtol * dist[ok]) < fraction:
            return dim
    return max_dim


def largest_lyapunov(series: np.ndarray, *, embedding: int | None = None, delay: int = 1,
                     max_steps: int | None = None, theiler: int | None = None, min_fit: int = 3) -> float:
    """Largest Lyapunov exponent, in nats per iterate, of the map that produced a scalar sequence.

    Rosenstein, Collins & De Luca (1993), on the neighbour-divergence idea of Wolf et al. (1985):

    1. the sequence (scaled to unit spread) is delay-embedded in ``embedding`` dimensions, ``delay``
       iterates apart; None picks the dimension by false nearest neighbours (:func:`embedding_dimension`,
       at most 6);
    2. each point's nearest neighbour is found outside a Theiler window of ``theiler`` iterates (default
       ``embedding * delay``), exact duplicates excluded;
    3. y(i), the mean over all pairs of the log of their separation ``i`` iterates later, is computed for
       i = 0..max_steps (default ``min(20, m // 5)``); it rises with slope lambda until it saturates near
       y_sat, the mean log distance between any two points of the attractor;
    4. if y comes within :data:`LYAP_SATURATED` (1 nat) of y_sat, lambda is the least-squares slope over
       i = :data:`LYAP_FIT_START` (1) up to the last step before y first exceeds y_sat -
       :data:`LYAP_LINEAR` (2 nats, i.e. separations under ~1/7 of the typical distance are taken as
       linearised); otherwise the separation stayed bounded (regular motion) and the slope is fitted over
       the whole window, which gives ~0 for a torus. At least ``min_fit`` steps are fitted.

    Needs m >= :data:`MIN_POINTS_LYAPUNOV` finite values; nan below that and for a constant sequence. A
    periodic sequence gives 0, a quasi-periodic closed curve |lambda| < 0.01. Measured on 60 / 100 / 200 /
    300 / 2000 points: logistic map r = 4 0.70 / 0.79 / 0.72 / 0.71 / 0.695 (ln 2 = 0.693); Hénon map (x)
    0.36 / 0.38 / 0.40 / 0.42 / 0.413 (0.419); the Ueda-Duffing Poincaré map (0.617 per forcing period from
    the variational equations) 0.39-0.49, the underestimate typical of the method on a fractal section, with
    the right sign.
    """
    if delay < 1:
        raise ValueError("delay must be >= 1")
    x = _finite_varying(series)
    if x is None or x.size < MIN_POINTS_LYAPUNOV:
        return math.nan
    dim = embedding_dimension(x, delay=delay) if embedding is None else int(embedding)
    if dim < 1:
        raise ValueError("embedding must be >= 1")
    y = _embed(x, dim, delay)
    rows = y.shape[0]
    steps = min(20, rows // 5) if max_steps is None else int(max_steps)
    steps = max(steps, LYAP_FIT_START + min_fit - 1)
    cand = rows - steps                              # every pair can be followed for ``steps`` iterates
    if cand < 10:
        return math.nan
    w = dim * delay if theiler is None else int(theiler)
    nn, _ = _nearest(y, cand, w)
    ref = np.nonzero(nn >= 0)[0]
    if ref.size < 5:
        return math.nan
    nbr = nn[ref]
    logd = np.empty(steps + 1)
    for i in range(steps + 1):
        sep = np.linalg.norm(y[ref + i] - y[nbr + i], axis=1)
        sep = sep[sep > 0.0]
        if sep.size == 0:
            return 0.0                               # the neighbours merged: no divergence
        logd[i] = np.mean(np.log(sep))
    sample = y[:: max(1, rows // 400)]               # y_sat from at most ~400 points
    diff = np.linalg.norm(sample[:, None, :] - sample[None, :, :], axis=2)
    pair = diff[np.triu_indices(sample.shape[0], k=1)]
    pair = pair[pair > 0.0]
    y_sat = float(np.mean(np.log(pair))) if pair.size else 0.0
    start = LYAP_FIT_START
    end = steps
    if np.max(logd) >= y_sat - LYAP_SATURATED:
        above = np.nonzero(logd[start:] >= y_sat - LYAP_LINEAR)[0]
        if above.size:
            end = start + int(above[0]) - 1
    end = min(max(end, start + min_fit - 1), steps)
    i = np.arange(start, end + 1, dtype=float)
    return float(np.polyfit(i, logd[start:end + 1], 1)[0])


# ------------------------------------------------------------------------------------------ classifier

def _scales(pts: np.ndarray, scale) -> np.ndarray:
    """Per-column normalising scale (see the module docstring)."""
    d = pts.shape[1]
    if scale is None:
        if pts.shape[0] == 0:
            return np.ones(d)
        s = np.maximum(np.ptp(pts, axis=0), MAGNITUDE_FLOOR * np.max(np.abs(pts), axis=0))
        s[~(s > 0.0)] = 1.0                          # identically zero column
        return s
    try:
        s = np.broadcast_to(np.asarray(scale, dtype=float), (d,)).astype(float)
    except ValueError:
        raise ValueError(f"scale must be a scalar or have one value per column ({d}), got {scale!r}") from None
    if not np.all(np.isfinite(s)) or np.any(s <= 0.0):
        raise ValueError(f"scale must be positive and finite, got {scale!r}")
    return s


#: Up to this many points the clusters are counted by a direct pass over all pairs (compiled: a sweep step's
#: hundred points take microseconds, where building a k-d tree and a sparse graph takes a millisecond); beyond
#: it, through a k-d tree.
DIRECT_CLUSTER_POINTS = 2000


@njit(cache=True)
def _count_clusters_direct(pts, tol):
    """count_clusters over all pairs, joined in a union-find (path halving)."""
    m, d = pts.shape
    parent = np.arange(m)
    count = m
    for i in range(m):
        for j in range(i + 1, m):
            near = True
            for k in range(d):
                if not abs(pts[i, k] - pts[j, k]) <= tol:  # a NaN is far from everything
                    near = False
                    break
            if not near:
                continue
            a = i
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            b = j
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a != b:
                parent[max(a, b)] = min(a, b)
                count -= 1
    return count


def count_clusters(points: np.ndarray, tol: float) -> int:
    """Number of single-linkage clusters of ``points`` ((m,) or (m, d)): groups joined by chains of points
    at Chebyshev distance ``<= tol`` (in the units of the points)."""
    pts = np.asarray(points, dtype=float)
    pts = pts.reshape(pts.shape[0], -1)
    m = pts.shape[0]
    if m == 0:
        return 0
    if m <= DIRECT_CLUSTER_POINTS:
        return int(_count_clusters_direct(np.ascontiguousarray(pts), float(tol)))
    pairs = cKDTree(pts).query_pairs(r=tol, p=np.inf, output_type="ndarray")
    if pairs.size == 0:
        return m
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    return int(connected_components(graph, directed=False)[0])


def _period(z: np.ndarray, tol: float, max_n: int) -> int | None:
    """Smallest n <= max_n with max_k |z[k+n] - z[k]| <= tol, needing m >= 2 n (m = 1: period 1)."""
    m = z.shape[0]
    if m == 1:
        return 1
    for n in range(1, min(max_n, m // 2) + 1):
        if np.max(np.abs(z[n:] - z[:-n])) <= tol:
            return n
    return None


#: Recurrence error, as a fraction of the spread, under which an aperiodic sequence is flagged "nearly period-n".
NEAR_PERIOD = 0.05


def _near_period(z: np.ndarray, max_n: int) -> tuple[int, float] | None:
    """(n, error) of the smallest n <= max_n whose recurrence error max_k |z[k+n] - z[k]| is below
    :data:`NEAR_PERIOD` times the spread of z (the largest column spread), or None."""
    m = z.shape[0]
    spread = float(np.max(np.ptp(z, axis=0))) if m else 0.0
    if not spread > 0.0:
        return None
    for n in range(1, min(max_n, m // 2) + 1):
        err = float(np.max(np.abs(z[n:] - z[:-n]))) / spread
        if err < NEAR_PERIOD:
            return n, err
    return None


def _cached(cache: dict | None, test, series: np.ndarray) -> float:
    """``test(series)``, remembered in ``cache`` (the chaos indicators do not depend on the tolerance, so one
    step classified at several tolerances computes them once)."""
    if cache is None:
        return test(series)
    key = (test.__name__, series.tobytes())
    if key not in cache:
        cache[key] = test(series)
    return cache[key]


def classify_points(points: np.ndarray, *, max_period: int = 16, rel_tol: float = 1e-3,
                    scale: float | np.ndarray | None = None, cache: dict | None = None,
                    second_opinion: bool = True) -> Classification:
    """Classify one step's Poincaré points ((m,) or (m, d): one row per mesh period, one column per channel).

    ``scale``: normalising scale, a scalar for every column or one value per column, in the units of the
    points; None takes each column's spread floored at :data:`MAGNITUDE_FLOOR` times its largest magnitude.
    ``cache``: a dict shared by calls on the same points (at other tolerances) to compute the chaos tests once.
    ``second_opinion=False`` skips the Lyapunov estimate where the 0-1 test alone decides (``lyapunov`` is then
    None): the same motion for about half the cost of a chaotic step, for callers that keep only the motion.
    The tolerance is ``rel_tol * scale``; rules, thresholds and minimum lengths are in the module docstring.
    Rows with a non-finite value are dropped first. The points should be the steady state (transients
    discarded): period-n requires the recurrence at every k.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 1:
        pts = pts[:, None]
    if pts.ndim != 2:
        raise ValueError(f"points must be (m,) or (m, d), got shape {np.shape(points)}")
    if not rel_tol > 0.0:
        raise ValueError(f"rel_tol must be positive, got {rel_tol!r}")
    if max_period < 1:
        raise ValueError(f"max_period must be >= 1, got {max_period!r}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    m = pts.shape[0]
    s = _scales(pts, scale)
    tol = float(rel_tol * s[0])
    if m == 0:
        return Classification("quasi-periodic", None, 0, tol, math.nan, None,
                              "no finite Poincaré points, nothing to classify (reported quasi-periodic).")
    z = pts / s
    eps = rel_tol * (1.0 + 1e-9)                     # the boundary case |dx| == tol counts as "the same"
    clusters = count_clusters(z, eps)
    tol_txt = f"tol = {rel_tol:g} x scale = {tol:.3g}"

    n = _period(z, eps, max_period)
    if n is not None:
        why = "a single point" if m == 1 else f"x[k+{n}] matches x[k] within {tol_txt} for all {m - n} k"
        return Classification("period", n, clusters, tol, math.nan, None,
                              f"period-{n}: {why}; {clusters} distinct cluster(s).")
    longer = _period(z, eps, m // 2) if max_period < m // 2 else None
    head = f"not periodic up to n = {max_period} at {tol_txt}"
    if longer:
        head += f" (it repeats with period {longer} > max_period)"
    near = _near_period(z, max_period)
    if near is not None:
        head += (f" (but nearly period-{near[0]}: x[k+{near[0]}] - x[k] stays within {near[1]:.1%} of the spread, "
                 f"so scatter above the tolerance may be what makes it look aperiodic)")
    if m < RELIABLE_POINTS:
        head += (f" (short record: {m} points; the 0-1 test and the Lyapunov estimate are reliable from "
                 f"{RELIABLE_POINTS})")

    cols = [k for k in range(pts.shape[1]) if np.ptp(z[:, k]) > eps]
    ks = [v for v in (_cached(cache, zero_one_test, pts[:, k]) for k in cols) if np.isfinite(v)]
    kval = float(np.median(ks)) if ks else math.nan
    k_vote = None
    if ks:
        k_vote = "chaotic" if kval >= K_CHAOTIC else "quasi-periodic" if kval <= K_REGULAR else None
    skip_lyapunov = k_vote is not None and not second_opinion
    ls = [] if skip_lyapunov else \
        [v for v in (_cached(cache, largest_lyapunov, pts[:, k]) for k in cols) if np.isfinite(v)]
    lyap = float(np.median(ls)) if ls else None

    k_txt = (f"0-1 test K = {kval:.2f}" if ks
             else f"0-1 test not computed ({m} < {MIN_POINTS_ZERO_ONE} points)")
    l_txt = (f"largest Lyapunov exponent {lyap:+.3f}/iterate" if ls
             else "Lyapunov exponent not computed (not asked for a second opinion)" if skip_lyapunov
             else f"Lyapunov exponent not estimated ({m} < {MIN_POINTS_LYAPUNOV} points)")
    l_vote = None if lyap is None else ("chaotic" if lyap > LAMBDA_CHAOTIC else "quasi-periodic")

    if k_vote is not None:
        motion = k_vote
        if l_vote is None:
            second = f"{l_txt}, no second opinion"
        elif l_vote == k_vote:
            second = f"{l_txt} agrees"
        else:
            second = f"{l_txt} disagrees, the 0-1 test decides"
        evidence = f"{motion}: {head}; {k_txt}; {second}."
    elif l_vote is not None:
        motion = l_vote
        k_part = f"{k_txt} is undecided" if ks else k_txt
        cmp = ">" if motion == "chaotic" else "<="
        evidence = f"{motion}: {head}; {k_part}, so the {l_txt} {cmp} {LAMBDA_CHAOTIC:g} decides."
    elif ks:
        motion = "chaotic" if kval > 0.5 else "quasi-periodic"
        evidence = (f"{motion} (weak evidence): {head}; {k_txt} is undecided and {l_txt}, so "
                    f"K {'>' if kval > 0.5 else '<='} 0.5 decides.")
    else:
        motion = "quasi-periodic"
        evidence = f"quasi-periodic by default: {head}, and too few points for either test ({k_txt}; {l_txt})."
    return Classification(motion, None, clusters, tol, kval, lyap, evidence)
