"""Gear condition indicators from a housing accelerometer and the once-per-revolution tachometers (no ROS).

The chain, per shaft (pinion and wheel), one revolution at a time, the same for the live monitor
(``gearbox-sim monitor``) and its offline twin (``gearbox-analyze condition``):

1. Revolutions: the rising edges of the shaft's tachometer (0/5 V TTL) through ``TACHO_THRESHOLD_V``, each edge
   time interpolated linearly between the two samples around the crossing (for a sampled TTL step: halfway
   between them, within half a DAQ sample of the truth), or, with ``edge_timing="encoder"``, where the shaft
   angle channel wraps between those samples.
2. Order resampling: the revolution from edge k to edge k+1 is resampled at ``points_per_rev`` equal angle
   steps. The angle is the quadratic in time through the edges k-1, k, k+1 (angles -2 pi, 0, 2 pi): exact for a
   constant angular acceleration (a linear speed ramp); the first revolution seen, without an edge before it,
   is not resampled (it only gives that edge). The signal is interpolated at those instants by 6-point Lagrange
   interpolation of its (uniformly spaced) DAQ samples, the nodes k-2 .. k+3 around each instant.
3. Time-synchronous average (TSA): the mean of the last ``tsa_revolutions`` resampled revolutions; the
   indicators are computed once that many revolutions are in.
4. Indicators of the TSA (Stewart 1977; Zakrajsek, Townsend & Decker 1993, NASA TM-106032), with A(o) the
   amplitude of shaft order o in the TSA's spectrum and z the shaft's tooth count (its mesh order):

   - ``rms``: root mean square of the TSA.
   - ``kurtosis``: m4 / m2^2 of the TSA (central moments; 3 for Gaussian noise).
   - ``fm0``: peak-to-peak of the TSA over the sum of the mesh harmonics' amplitudes A(h z), h = 1, 2, ... below
     the Nyquist order ``points_per_rev / 2``.
   - residual signal: the TSA without its mean, the shaft orders 1 .. ``low_shaft_orders`` and every mesh
     harmonic h z (``residual_orders``).
   - ``fm4``: kurtosis of the difference signal: the residual without, also, the first-order sidebands
     h z - 1 and h z + 1 of every mesh harmonic (``difference_orders``).
   - ``na4``: the residual's fourth central moment over the square of the mean of the residual's variance over
     the revolutions indicated so far (this one included): Zakrajsek's running normalisation, so that a growing
     fault raises it instead of being normalised away.
   - ``sideband_h`` (h = 1, 2, 3): the sidebands of the h-th mesh harmonic relative to it,
     sum over k = 1 .. ``sideband_orders`` of A(h z - k) + A(h z + k), over A(h z).

A revolution whose TSA is degenerate (not finite, no variance, or one of the first three mesh harmonics absent:
below ``DEGENERATE_FRACTION`` of the largest order's amplitude) yields no indicator row: it is counted in
``skipped`` instead, so no NaN is ever published.

5. Healthy baseline (:class:`Baseline`): per shaft and indicator, the mean and standard deviation of the first
   ``baseline_revolutions`` indicator rows (or of a given healthy recording); the thresholds are
   mean + ``WARN_SIGMAS`` sigma (warn) and mean + ``ERROR_SIGMAS`` sigma (error), one-sided.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .. import signals as sg
from ..model.config import ConfigError

SHAFTS = ("pinion", "wheel")
SHAFT_CODES = {name: code for code, name in enumerate(SHAFTS)}  # the ``shaft`` column of the health table
TACHO_CHANNELS = {"pinion": "pinion_tacho", "wheel": "wheel_tacho"}
ANGLE_CHANNELS = {"pinion": "pinion_shaft_angle", "wheel": "wheel_shaft_angle"}
EDGE_TIMINGS = ("tacho", "encoder")
TACHO_THRESHOLD_V = 2.5  # half the TTL high level
# The housing accelerometer nearest the mesh on the pinion side: drive end, along y (the line of action's main
# direction for the default position angle).
DEFAULT_CHANNEL = "housing_pinion_drive_end_y_accel"
ACCELEROMETER_CHANNELS = tuple(c.name for c in sg.SENSOR_CHANNELS if c.unit == "m/s^2")
DEFAULT_POINTS_PER_REV = {"pinion": 2048, "wheel": 4096}  # above the samples per revolution at 1000 r/min and
# 25.6 kHz (1536 pinion, 3805 wheel), so the resampling interpolates and does not decimate
# A longer average rejects more of the motion's non-synchronous vibration, a shorter one answers sooner and keeps
# the healthy spread wider than the slow beats of healthy motion. Of the lengths whose first row comes within 10
# revolutions, 4 and 6 met the detection goal at the most speeds, 6 in more of the rows (docs/condition_monitoring.md,
# "The TSA's length").
DEFAULT_TSA_REVOLUTIONS = 6
DEFAULT_BASELINE_REVOLUTIONS = 20
LOW_SHAFT_ORDERS = 2  # shaft orders 1..2 (unbalance, misalignment, eccentricity) leave the residual
SIDEBAND_ORDERS = 3  # the sideband level sums the sidebands +-1..3 shaft orders around a mesh harmonic
N_SIDEBAND_HARMONICS = 3
WARN_SIGMAS = 3.0
ERROR_SIGMAS = 6.0
INDICATORS = ("rms", "kurtosis", "fm0", "fm4", "na4", "sideband_1", "sideband_2", "sideband_3")
HEALTH_COLUMNS = tuple(c.name for c in sg.HEALTH_COLUMNS)
assert HEALTH_COLUMNS[-len(INDICATORS):] == INDICATORS and len(HEALTH_COLUMNS) == 4 + len(INDICATORS)  # indicator_rows
# The smallest spread a threshold is set with, as a fraction of the baseline mean: a noise-free baseline has no
# spread at all, and mean + 3 x 0 would flag every rounding difference.
MIN_RELATIVE_SIGMA = 1e-3
DEGENERATE_FRACTION = 1e-9  # a mesh harmonic below this fraction of the largest order is taken as absent


@dataclass(frozen=True)
class MonitorSettings:
    """What the indicators are computed from and how (each default is stated in the module docstring)."""

    channel: str = DEFAULT_CHANNEL
    points_per_rev: tuple[int, int] = (DEFAULT_POINTS_PER_REV["pinion"], DEFAULT_POINTS_PER_REV["wheel"])
    tsa_revolutions: int = DEFAULT_TSA_REVOLUTIONS
    baseline_revolutions: int = DEFAULT_BASELINE_REVOLUTIONS
    low_shaft_orders: int = LOW_SHAFT_ORDERS
    sideband_orders: int = SIDEBAND_ORDERS
    edge_timing: str = "tacho"  # "tacho": the TTL edges alone; "encoder": refined by the shaft angle channels

    def check(self, teeth: tuple[int, int]) -> "MonitorSettings":
        """This, checked against the gears' tooth counts (pinion, wheel); ConfigError names what is wrong."""
        if self.channel not in ACCELEROMETER_CHANNELS:
            raise ConfigError(f"channel: got {self.channel!r}; accepted: one of {', '.join(ACCELEROMETER_CHANNELS)}")
        if self.edge_timing not in EDGE_TIMINGS:
            raise ConfigError(f"edge timing: got {self.edge_timing!r}; accepted: one of {', '.join(EDGE_TIMINGS)}")
        for shaft, n, z in zip(SHAFTS, self.points_per_rev, teeth):
            least = 2 * (N_SIDEBAND_HARMONICS * z + max(self.sideband_orders, 1)) + 2
            if isinstance(n, bool) or not isinstance(n, int) or not least <= n <= 65536:
                raise ConfigError(f"points per revolution of the {shaft}: got {n!r}; accepted: an int in "
                                  f"[{least}, 65536] (the Nyquist order above the {N_SIDEBAND_HARMONICS}rd mesh "
                                  f"harmonic {N_SIDEBAND_HARMONICS * z} and its sidebands)")
        for name, value, least, most in (("tsa_revolutions", self.tsa_revolutions, 1, 1000),
                                         ("baseline_revolutions", self.baseline_revolutions, 2, 100000),
                                         ("low_shaft_orders", self.low_shaft_orders, 0, min(teeth) - 2),
                                         ("sideband_orders", self.sideband_orders, 1, min(teeth) // 2)):
            if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
                raise ConfigError(f"{name}: got {value!r}; accepted: an int in [{least}, {most}]")
        return self


# ------------------------------------------------------------------------------------------ the pieces


def rising_edges(time: np.ndarray, volts: np.ndarray, threshold: float = TACHO_THRESHOLD_V,
                 angle: np.ndarray | None = None) -> np.ndarray:
    """Times at which ``volts`` crosses ``threshold`` upwards, interpolated linearly between the two samples.

    A TTL pulse sampled by the DAQ jumps from 0 to 5 V between two samples, so the interpolation puts the edge
    halfway between them: within half a sample of the truth. With ``angle`` (the shaft angle, wrapped to
    [0, 2 pi), whose wrap the pulse's rising edge marks), the edge is placed where the angle wraps instead,
    interpolated linearly between the same two samples (an encoder's precision)."""
    v = np.asarray(volts, dtype=float)
    t = np.asarray(time, dtype=float)
    i = np.flatnonzero((v[:-1] < threshold) & (v[1:] >= threshold))
    if angle is None:
        frac = (threshold - v[i]) / (v[i + 1] - v[i])
    else:
        a = np.asarray(angle, dtype=float)
        before, after = a[i], a[i + 1] + 2.0 * math.pi  # unwrapped across the edge
        frac = np.clip((2.0 * math.pi - before) / (after - before), 0.0, 1.0)
    return t[i] + frac * (t[i + 1] - t[i])


@njit(cache=True, error_model="numpy")
def revolution_instants(t_prev, t0, t1, n):
    """The ``n`` instants of the angles 2 pi j / n, j = 0..n-1, of the revolution from edge ``t0`` to edge ``t1``,
    the angle being the quadratic through (t_prev, -2 pi), (t0, 0), (t1, 2 pi) (constant acceleration)."""
    out = np.empty(n)
    p0, p1 = t0 - t_prev, t1 - t0
    # revolutions r(tau) = a tau^2 + b tau, tau = t - t0, through r(-p0) = -1 and r(p1) = 1
    a = (1.0 / p1 - 1.0 / p0) / (p0 + p1)
    b = 1.0 / p1 - a * p1
    for j in range(n):
        frac = j / n  # angle over 2 pi
        disc = max(b * b + 4.0 * a * frac, 0.0)
        out[j] = t0 + 2.0 * frac / (b + math.sqrt(disc))  # the root near the linear one, stable for a -> 0
    return out


def kurtosis(x: np.ndarray) -> float:
    """m4 / m2^2 with central moments (3 for a Gaussian); NaN for a constant ``x``."""
    _, m2, m4, _ = central_moments(np.ascontiguousarray(x, dtype=float))
    return m4 / (m2 * m2) if m2 > 0 else math.nan


def regular_orders(n_points: int, teeth: int, low_shaft_orders: int = LOW_SHAFT_ORDERS,
                   sidebands: bool = False) -> np.ndarray:
    """The shaft orders (rfft bins of a one-revolution record of ``n_points``) removed from the TSA for the
    residual (order 0, shaft orders 1..low_shaft_orders, every mesh harmonic h z below the Nyquist order), and,
    with ``sidebands``, for the difference signal (also h z - 1 and h z + 1)."""
    nyquist = n_points // 2
    mesh = np.arange(teeth, nyquist + 1, teeth)
    orders = [np.arange(0, low_shaft_orders + 1), mesh]
    if sidebands:
        orders += [mesh - 1, mesh + 1]
    out = np.unique(np.concatenate(orders))
    return out[(out >= 0) & (out <= nyquist)]


def order_amplitudes(record: np.ndarray) -> np.ndarray:
    """Amplitude of each shaft order 0..n/2 of a one-revolution record (a sinusoid of amplitude a at order o
    gives a at bin o)."""
    n = len(record)
    amp = np.abs(np.fft.rfft(record)) * (2.0 / n)
    amp[0] *= 0.5
    if n % 2 == 0:
        amp[-1] *= 0.5
    return amp


def difference_signal(record: np.ndarray, teeth: int, low_shaft_orders: int = LOW_SHAFT_ORDERS) -> np.ndarray:
    """The difference signal of one-revolution records (the last axis): without order 0, shaft orders
    1..low_shaft_orders, the mesh harmonics and their first-order sidebands (``regular_orders(sidebands=True)``),
    as FM4 takes it."""
    x = np.asarray(record, dtype=float)
    n = x.shape[-1]
    spectrum = np.fft.rfft(x, axis=-1)
    spectrum[..., regular_orders(n, teeth, low_shaft_orders, sidebands=True)] = 0.0
    return np.fft.irfft(spectrum, n, axis=-1)


def tooth_window_energy(record: np.ndarray, teeth: int) -> np.ndarray:
    """Mean square of one-revolution records (the last axis) in each of ``teeth`` equal angle windows from the
    tachometer's angle 0 (window j: points round(j n / z) .. round((j + 1) n / z)); shape (..., teeth). A tooth-wise
    view: a fault on one tooth concentrates its energy in the windows of that tooth's mesh."""
    x = np.asarray(record, dtype=float)
    bounds = np.round(np.arange(teeth + 1) * x.shape[-1] / teeth).astype(int)
    return np.add.reduceat(x * x, bounds[:-1], axis=-1) / np.diff(bounds)


LAGRANGE_LOW = 2  # the interpolation's nodes: k - LAGRANGE_LOW .. k + LAGRANGE_LOW + 1 around an instant


def _lagrange_power_coefficients() -> np.ndarray:
    """(6, 6): row i, column a: the coefficient of mu^i in the Lagrange basis polynomial of node a, nodes
    -2 .. 3, in exact rational arithmetic (then rounded once)."""
    from fractions import Fraction

    nodes = range(-LAGRANGE_LOW, LAGRANGE_LOW + 2)
    out = np.zeros((len(nodes), len(nodes)))
    for col, xa in enumerate(nodes):
        poly = [Fraction(1)]  # coefficients in mu, lowest first
        for xb in nodes:
            if xb != xa:  # times (mu - xb) / (xa - xb)
                padded = [Fraction(0), *poly, Fraction(0)]
                poly = [(padded[i] - xb * padded[i + 1]) / (xa - xb) for i in range(len(poly) + 1)]
        out[:, col] = [float(c) for c in poly]
    return out


LAGRANGE_POWER = _lagrange_power_coefficients()


@njit(cache=True, error_model="numpy")
def lagrange_resample(values, first_time, period, instants, out):
    """``out[j]``: ``values`` (samples at first_time + i period) at ``instants[j]``, 6-point Lagrange on the nodes
    k-2 .. k+3 with k the sample at or before the instant (the end nodes where fewer lie on a side). The quintic
    through those nodes is formed once per interval, in powers of the offset mu (``LAGRANGE_POWER``), and
    evaluated by Horner's rule at each instant in it: resampling 192 samples a revolution to 2048 points puts
    about 10 instants in each interval."""
    n = values.shape[0]
    c = LAGRANGE_POWER
    k_formed = -1
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    for j in range(instants.shape[0]):
        p = (instants[j] - first_time) / period
        k = int(math.floor(p))
        k = min(max(k, LAGRANGE_LOW), n - LAGRANGE_LOW - 2)
        if k != k_formed:
            v0, v1, v2 = values[k - 2], values[k - 1], values[k]
            v3, v4, v5 = values[k + 1], values[k + 2], values[k + 3]
            c0 = c[0, 0] * v0 + c[0, 1] * v1 + c[0, 2] * v2 + c[0, 3] * v3 + c[0, 4] * v4 + c[0, 5] * v5
            c1 = c[1, 0] * v0 + c[1, 1] * v1 + c[1, 2] * v2 + c[1, 3] * v3 + c[1, 4] * v4 + c[1, 5] * v5
            c2 = c[2, 0] * v0 + c[2, 1] * v1 + c[2, 2] * v2 + c[2, 3] * v3 + c[2, 4] * v4 + c[2, 5] * v5
            c3 = c[3, 0] * v0 + c[3, 1] * v1 + c[3, 2] * v2 + c[3, 3] * v3 + c[3, 4] * v4 + c[3, 5] * v5
            c4 = c[4, 0] * v0 + c[4, 1] * v1 + c[4, 2] * v2 + c[4, 3] * v3 + c[4, 4] * v4 + c[4, 5] * v5
            c5 = c[5, 0] * v0 + c[5, 1] * v1 + c[5, 2] * v2 + c[5, 3] * v3 + c[5, 4] * v4 + c[5, 5] * v5
            k_formed = k
        mu = p - k
        out[j] = c0 + mu * (c1 + mu * (c2 + mu * (c3 + mu * (c4 + mu * c5))))


@njit(cache=True, error_model="numpy")
def resample_revolutions(time, signal, period, triples, margin, out):
    """``out[r]``: the revolution from edge ``triples[r, 1]`` to ``triples[r, 2]`` (``triples[r, 0]`` the edge before),
    order-resampled from the uniformly sampled ``signal`` at ``time``: :func:`lagrange_resample` at
    :func:`revolution_instants`, on the samples from ``margin`` before the opening edge to ``margin`` after the
    closing one; one call for every revolution a block closes."""
    n = out.shape[1]
    for r in range(triples.shape[0]):
        t_prev, t0, t1 = triples[r, 0], triples[r, 1], triples[r, 2]
        lo = max(np.searchsorted(time, t0) - margin, 0)
        hi = min(np.searchsorted(time, t1) + margin, time.shape[0])
        lagrange_resample(signal[lo:hi], time[lo], period, revolution_instants(t_prev, t0, t1, n), out[r])


@njit(cache=True, error_model="numpy")
def central_moments(x):
    """(mean, m2, m4, peak-to-peak) of ``x``, two passes."""
    n = x.shape[0]
    mean = 0.0
    lo, hi = x[0], x[0]
    for i in range(n):
        mean += x[i]
        lo = min(lo, x[i])
        hi = max(hi, x[i])
    mean /= n
    m2 = 0.0
    m4 = 0.0
    for i in range(n):
        d = x[i] - mean
        d2 = d * d
        m2 += d2
        m4 += d2 * d2
    return mean, m2 / n, m4 / n, hi - lo


@dataclass
class Revolution:
    shaft: str
    index: int  # 0-based, counted from the first resampled revolution (the second complete one seen)
    t_start: float  # s, the tachometer edge that opens it
    t_end: float  # s, the edge that closes it
    samples: np.ndarray  # (points_per_rev,) the order-resampled signal

    @property
    def speed_rpm(self) -> float:
        return 60.0 / (self.t_end - self.t_start)


class RevolutionTracker:
    """One shaft: takes blocks of (time, signal, tacho) samples and returns each revolution, order-resampled,
    as soon as its closing edge and a few samples after it are in. Holds only the samples of the revolution under
    way (plus the margin of the spline)."""

    MARGIN_SAMPLES = 3  # samples beyond either edge the spline takes (and waits for)

    def __init__(self, shaft: str, points_per_rev: int):
        self.shaft, self.points_per_rev = shaft, int(points_per_rev)
        self._time = np.empty(0)
        self._signal = np.empty(0)
        self._last_volts: float | None = None
        self._last_time: float | None = None
        self._last_angle: float | None = None
        self._edges: list[float] = []  # edges not yet closed into a revolution (and the one before)
        self._prev_edge: float | None = None
        self._sample_period = 0.0
        self.count = 0

    def feed(self, time: np.ndarray, signal: np.ndarray, tacho: np.ndarray,
             angle: np.ndarray | None = None) -> list[Revolution]:
        """``angle``: the shaft angle (wrapped) to time the edges with (see :func:`rising_edges`), or None."""
        if not len(time):
            return []
        if self._last_volts is not None:  # an edge between the previous block's last sample and this first one
            t_edge = np.concatenate([[self._last_time], time])
            v_edge = np.concatenate([[self._last_volts], tacho])
            a_edge = None if angle is None else np.concatenate([[self._last_angle], angle])
        else:
            t_edge, v_edge, a_edge = time, tacho, angle
        self._edges += list(rising_edges(t_edge, v_edge, angle=a_edge))
        self._last_volts, self._last_time = float(tacho[-1]), float(time[-1])
        self._last_angle = None if angle is None else float(angle[-1])
        self._time = np.concatenate([self._time, time])
        self._signal = np.concatenate([self._signal, signal])
        if not self._sample_period and len(self._time) > 1:
            self._sample_period = float(self._time[1] - self._time[0])
        triples = []  # (edge before, opening edge, closing edge) of each revolution to resample
        wait = self.MARGIN_SAMPLES * self._sample_period
        while len(self._edges) >= 2 and self._time[-1] >= self._edges[1] + wait:
            t0, t1 = self._edges[0], self._edges[1]
            if self._prev_edge is not None:  # the first revolution only gives the edge before the second
                triples.append((self._prev_edge, t0, t1))
            self._prev_edge = t0
            self._edges.pop(0)
        out = []
        if triples:
            samples = np.empty((len(triples), self.points_per_rev))
            resample_revolutions(self._time, self._signal, self._sample_period, np.array(triples, dtype=float),
                                 self.MARGIN_SAMPLES, samples)
            for (_, t0, t1), row in zip(triples, samples):
                out.append(Revolution(self.shaft, self.count, float(t0), float(t1), row))
                self.count += 1
        self._trim()
        return out

    def _trim(self) -> None:
        """Drop the samples before the open revolution's edge (less the spline's margin)."""
        keep_from = self._edges[0] if self._edges else self._time[-1]
        i = max(int(np.searchsorted(self._time, keep_from)) - self.MARGIN_SAMPLES - 1, 0)
        if i > 0:
            self._time, self._signal = self._time[i:], self._signal[i:]


class IndicatorState:
    """One shaft's TSA ring and running residual variance; :meth:`add_many` turns revolutions into indicator rows.

    The revolutions that one block of samples closes are indicated together: their TSAs stacked, one rfft and one
    irfft call for all of them (the same numbers as one at a time; the call's fixed cost is paid once)."""

    def __init__(self, shaft: str, teeth: int, settings: MonitorSettings):
        self.shaft, self.teeth = shaft, int(teeth)
        self.n = settings.points_per_rev[SHAFT_CODES[shaft]]
        self.k = settings.tsa_revolutions
        self.sideband_orders = settings.sideband_orders
        self._ring = np.zeros((self.k, self.n))  # the last k revolutions, the oldest at _slot once full
        self._filled = 0
        self._slot = 0
        self._sum = np.zeros(self.n)
        self._residual_mask = np.zeros(self.n // 2 + 1, dtype=np.bool_)
        self._residual_mask[regular_orders(self.n, self.teeth, settings.low_shaft_orders)] = True
        self._difference_mask = np.zeros(self.n // 2 + 1, dtype=np.bool_)
        self._difference_mask[regular_orders(self.n, self.teeth, settings.low_shaft_orders, sidebands=True)] = True
        self._capacity = 0  # revolutions the work arrays hold
        self._reserve(1)
        self._variance = np.zeros(2)  # the sum and the count of the residual variances so far (NA4)
        self.skipped = 0
        self.tsa: np.ndarray | None = None  # the latest TSA that gave a row

    def _reserve(self, m: int) -> None:
        """Work arrays for ``m`` revolutions at once (kept, grown when a block closes more)."""
        if self._capacity >= m:
            return
        self._capacity = m
        nb = self.n // 2 + 1
        self._tsas = np.empty((m, self.n))
        self._moments = np.empty((m, 4))  # mean, m2, m4, peak-to-peak of each TSA
        self._spectra = np.empty((m, nb), dtype=complex)
        self._two_spectra = np.empty((2 * m, nb), dtype=complex)  # per TSA: the residual's, the difference's
        self._two_signals = np.empty((2 * m, self.n))
        self._terms = np.empty((m, 1 + N_SIDEBAND_HARMONICS))  # mesh sum, sideband levels
        self._signal_moments = np.empty((m, 4))  # m2, m4 of the residual, of the difference

    def add(self, rev: Revolution) -> np.ndarray | None:
        """The health row [time, shaft, revolution, speed_rpm, indicators...] once ``tsa_revolutions`` are in,
        else None (None also for a degenerate TSA, counted in ``skipped``)."""
        rows = self.add_many([rev])
        return rows[0] if rows else None

    def add_many(self, revs: list[Revolution]) -> list[np.ndarray]:
        """The health rows of consecutive revolutions (see :meth:`add`), in their order."""
        m = 0  # TSAs to indicate
        ends = []  # the revolution each of them ends with
        self._reserve(len(revs))
        for rev in revs:
            full = self._filled == self.k
            tsa_update(self._ring, self._slot, full, rev.samples, self._sum, self._tsas[m], self._moments[m])
            self._slot = (self._slot + 1) % self.k
            if not full:
                self._filled += 1
                if self._filled < self.k:
                    continue
            ends.append(rev)
            m += 1
        if not m:
            return []
        with np.errstate(invalid="ignore"):  # a non-finite TSA is stacked with the others, and gives no row
            spectra = np.fft.rfft(self._tsas[:m], axis=1, out=self._spectra[:m])
            batch_spectral_terms(spectra, self.n, self.teeth, self.sideband_orders, self._residual_mask,
                                 self._difference_mask, self._two_spectra, self._terms)
            signals = np.fft.irfft(self._two_spectra[:2 * m], self.n, axis=1, out=self._two_signals[:2 * m])
        batch_signal_moments(signals, self._signal_moments)
        header = np.array([(rev.t_end, SHAFT_CODES[self.shaft], rev.index, rev.speed_rpm) for rev in ends])
        valid = np.zeros(m, dtype=np.bool_)
        table = np.empty((m, len(HEALTH_COLUMNS)))
        indicator_rows(self._moments[:m], self._terms[:m], self._signal_moments[:m], self._variance, header, table,
                       valid)
        good = np.flatnonzero(valid)
        self.skipped += m - len(good)
        if len(good):
            self.tsa = self._tsas[good[-1]].copy()
        return list(table[good])


@njit(cache=True, error_model="numpy")
def indicator_rows(moments, terms, signal_moments, variance, header, rows, valid):
    """The health rows of a batch of TSAs: ``header[j]`` (time, shaft, revolution, speed) and the indicators from
    the TSA's ``moments`` (mean, m2, m4, peak-to-peak), ``terms`` (mesh sum, sideband levels) and
    ``signal_moments`` (m2, m4 of the residual and of the difference signal) into ``rows[j]``; ``valid[j]`` false
    where the TSA is degenerate (not finite, no variance, no mesh, no residual or difference). ``variance``:
    (sum, count) of the residual variances so far, NA4's running normalisation, carried from batch to batch;
    every TSA that reaches it counts in it, in order."""
    for j in range(moments.shape[0]):
        valid[j] = False
        mean, m2, m4, ptp = moments[j, 0], moments[j, 1], moments[j, 2], moments[j, 3]
        mesh_sum = terms[j, 0]
        if not (math.isfinite(mean) and m2 > 0 and mesh_sum > 0):  # non-finite samples, or no mesh to judge
            continue
        r_var, r_m4, d_var, d_m4 = signal_moments[j, 0], signal_moments[j, 1], signal_moments[j, 2], \
            signal_moments[j, 3]
        if not (r_var > 0 and d_var > 0):
            continue
        variance[0] += r_var
        variance[1] += 1.0
        mean_var = variance[0] / variance[1]
        row = rows[j]
        row[0], row[1], row[2], row[3] = header[j, 0], header[j, 1], header[j, 2], header[j, 3]
        row[4] = math.sqrt(m2 + mean * mean)  # rms
        row[5] = m4 / (m2 * m2)  # kurtosis
        row[6] = ptp / mesh_sum  # fm0
        row[7] = d_m4 / (d_var * d_var)  # fm4
        row[8] = r_m4 / (mean_var * mean_var)  # na4
        total = row[4] + row[5] + row[6] + row[7] + row[8]
        for h in range(N_SIDEBAND_HARMONICS):
            row[9 + h] = terms[j, 1 + h]
            total += row[9 + h]
        valid[j] = math.isfinite(total)


@njit(cache=True, error_model="numpy")
def tsa_update(ring, slot, full, samples, total, tsa, moments):
    """Put ``samples`` into row ``slot`` of the ``ring`` of the last k revolutions (taking out the one it replaces
    from the running ``total`` when the ring is ``full``), ``tsa`` = total / k, and ``moments`` = the TSA's
    central_moments (mean, m2, m4, peak-to-peak), in one pass over the revolution and the moments' two.

    A non-finite sample would stay in a running total after its revolution has left the ring, so a non-finite
    TSA has its total summed afresh from the ring: finite again once that revolution is out."""
    k, n = ring.shape
    for i in range(n):
        s = total[i] + samples[i]
        if full:
            s -= ring[slot, i]
        total[i] = s
        ring[slot, i] = samples[i]
        tsa[i] = s / k
    moments[0], moments[1], moments[2], moments[3] = central_moments(tsa)
    if not math.isfinite(moments[0]):
        for i in range(n):
            s = 0.0
            for r in range(k):  # the rows not filled yet are zeros
                s += ring[r, i]
            total[i] = s
            tsa[i] = s / k
        moments[0], moments[1], moments[2], moments[3] = central_moments(tsa)


@njit(cache=True, error_model="numpy")
def batch_spectral_terms(spectra, n, teeth, sideband_orders, residual_mask, difference_mask, two_spectra, terms):
    """:func:`spectral_terms` of each row of ``spectra``: row j's residual and difference spectra into rows 2j and
    2j + 1 of ``two_spectra``, its mesh sum and sideband levels into ``terms[j]``."""
    for j in range(spectra.shape[0]):
        terms[j, 0] = spectral_terms(spectra[j], n, teeth, sideband_orders, residual_mask, difference_mask,
                                     two_spectra[2 * j:2 * j + 2], terms[j, 1:])


@njit(cache=True, error_model="numpy")
def batch_signal_moments(signals, moments):
    """Per TSA j: (m2, m4) of its residual (row 2j of ``signals``) and of its difference signal (row 2j + 1)."""
    for j in range(signals.shape[0] // 2):
        _, moments[j, 0], moments[j, 1], _ = central_moments(signals[2 * j])
        _, moments[j, 2], moments[j, 3], _ = central_moments(signals[2 * j + 1])


@njit(cache=True, error_model="numpy")
def spectral_terms(spectrum, n, teeth, sideband_orders, residual_mask, difference_mask, two_spectra, sidebands):
    """From the rfft ``spectrum`` of an ``n``-point TSA: the sum of the mesh harmonics' amplitudes A(h z) below the
    Nyquist order (returned; 0 where one of the first N_SIDEBAND_HARMONICS is below DEGENERATE_FRACTION of the
    largest order's amplitude), the sideband levels into ``sidebands``, and into ``two_spectra`` the spectrum
    with the residual's and with the difference signal's orders removed."""
    nb = spectrum.shape[0]
    scale = 2.0 / n
    largest_sq = 0.0  # of |spectrum|: squares, one square root at the end (abs is a hypot per bin)
    for i in range(nb):
        v = spectrum[i]
        largest_sq = max(largest_sq, v.real * v.real + v.imag * v.imag)
        two_spectra[0, i] = 0.0 if residual_mask[i] else v
        two_spectra[1, i] = 0.0 if difference_mask[i] else v
    floor = DEGENERATE_FRACTION * math.sqrt(largest_sq) * scale  # below this a mesh harmonic is rounding noise
    mesh_sum = 0.0
    h = 1
    while h * teeth < nb:
        a = abs(spectrum[h * teeth]) * scale
        if h <= N_SIDEBAND_HARMONICS and not a > floor:
            return 0.0
        mesh_sum += a
        h += 1
    if h - 1 < N_SIDEBAND_HARMONICS:
        return 0.0
    for h in range(1, N_SIDEBAND_HARMONICS + 1):
        centre = h * teeth
        around = 0.0
        for k in range(max(centre - sideband_orders, 0), min(centre + sideband_orders + 1, nb)):
            if k != centre:
                around += abs(spectrum[k]) * scale
        sidebands[h - 1] = around / (abs(spectrum[centre]) * scale)
    return mesh_sum


# ------------------------------------------------------------------------------------------ the baseline


@dataclass
class Baseline:
    """Per shaft, the mean and standard deviation of each indicator over healthy revolutions, and the thresholds
    mean + WARN_SIGMAS sigma and mean + ERROR_SIGMAS sigma (sigma at least MIN_RELATIVE_SIGMA of |mean|)."""

    mean: dict[str, np.ndarray]  # shaft -> (len(INDICATORS),)
    sigma: dict[str, np.ndarray]
    revolutions: dict[str, int]
    source: str = "learned"

    @staticmethod
    def from_rows(rows: dict[str, np.ndarray], source: str = "learned") -> "Baseline":
        """From health rows per shaft ((n, len(HEALTH_COLUMNS)) arrays, n >= 2)."""
        mean, sigma, count = {}, {}, {}
        for shaft, table in rows.items():
            values = np.asarray(table)[:, -len(INDICATORS):]
            if len(values) < 2:
                raise ConfigError(f"healthy baseline of the {shaft} ({source}): {len(values)} indicator "
                                  f"revolution(s); accepted: at least 2")
            mean[shaft] = values.mean(axis=0)
            sigma[shaft] = np.maximum(values.std(axis=0, ddof=1), MIN_RELATIVE_SIGMA * np.abs(mean[shaft]))
            count[shaft] = len(values)
        return Baseline(mean, sigma, count, source)

    def include(self, other: "Baseline") -> None:
        """Take the shafts of ``other`` (a shaft's baseline learned later than another's)."""
        self.mean |= other.mean
        self.sigma |= other.sigma
        self.revolutions |= other.revolutions

    def thresholds(self, shaft: str, sigmas: float = WARN_SIGMAS) -> np.ndarray:
        return self.mean[shaft] + sigmas * self.sigma[shaft]

    def level(self, shaft: str, row: np.ndarray) -> tuple[int, list[str]]:
        """(0 OK, 1 WARN, 2 ERROR, the indicators beyond the warn threshold) of one health row."""
        values = np.asarray(row)[-len(INDICATORS):]
        beyond_warn = values > self.thresholds(shaft, WARN_SIGMAS)
        beyond_error = values > self.thresholds(shaft, ERROR_SIGMAS)
        level = 2 if beyond_error.any() else 1 if beyond_warn.any() else 0
        return level, [name for name, b in zip(INDICATORS, beyond_warn) if b]

    def as_dict(self) -> dict:
        return {shaft: {"revolutions": self.revolutions[shaft], "source": self.source,
                        **{name: {"mean": float(self.mean[shaft][i]), "sigma": float(self.sigma[shaft][i]),
                                  "warn": float(self.thresholds(shaft, WARN_SIGMAS)[i]),
                                  "error": float(self.thresholds(shaft, ERROR_SIGMAS)[i])}
                           for i, name in enumerate(INDICATORS)}}
                for shaft in self.mean}


# ------------------------------------------------------------------------------------------ the monitor


@dataclass
class ShaftHealth:
    """What the monitor reports of one shaft: its latest row, level and the indicators beyond their threshold."""

    shaft: str
    row: np.ndarray | None = None
    level: int = 0
    beyond: list[str] = field(default_factory=list)
    learning: bool = True


class ConditionMonitor:
    """Both shafts' revolution trackers and indicator states, and the healthy baseline: learned from each shaft's
    first ``baseline_revolutions`` indicator rows unless one is given. :meth:`feed` takes blocks of sensor rows
    and returns the new health rows (time order within each shaft)."""

    def __init__(self, teeth: tuple[int, int], settings: MonitorSettings | None = None,
                 baseline: Baseline | None = None):
        self.settings = (settings or MonitorSettings()).check(tuple(int(z) for z in teeth))
        self.teeth = tuple(int(z) for z in teeth)
        self.restart_tracking()
        self.states = {s: IndicatorState(s, self.teeth[i], self.settings) for i, s in enumerate(SHAFTS)}
        self.baseline = baseline
        self._learning: dict[str, list[np.ndarray]] = {s: [] for s in SHAFTS}
        self.health = {s: ShaftHealth(s, learning=baseline is None) for s in SHAFTS}

    def restart_tracking(self) -> None:
        """Forget the revolution under way (after a gap or a jump back in time); the TSA and baseline stay."""
        self.trackers = {s: RevolutionTracker(s, self.settings.points_per_rev[i]) for i, s in enumerate(SHAFTS)}

    @property
    def required_channels(self) -> tuple[str, ...]:
        angles = tuple(ANGLE_CHANNELS.values()) if self.settings.edge_timing == "encoder" else ()
        return (self.settings.channel, *TACHO_CHANNELS.values(), *angles)

    def feed(self, time: np.ndarray, columns: dict[str, np.ndarray]) -> list[np.ndarray]:
        """``columns``: the samples of the accelerometer channel and both tachometers at ``time``."""
        signal = np.asarray(columns[self.settings.channel], dtype=float)
        out = []
        for shaft in SHAFTS:
            angle = columns[ANGLE_CHANNELS[shaft]] if self.settings.edge_timing == "encoder" else None
            revs = self.trackers[shaft].feed(time, signal, np.asarray(columns[TACHO_CHANNELS[shaft]], float), angle)
            rows = self.states[shaft].add_many(revs)
            if rows:
                out += rows
                self._judge(shaft, rows)
        return out

    def _judge(self, shaft: str, rows: list[np.ndarray]) -> None:
        """Learn the baseline from the shaft's first rows; then the level of the latest row (the one reported)."""
        h = self.health[shaft]
        h.row = rows[-1]
        if self.baseline is None or shaft not in self.baseline.mean:
            learning = self._learning[shaft]
            need = self.settings.baseline_revolutions - len(learning)
            learning += rows[:need]  # each shaft's own first M rows
            if len(learning) < self.settings.baseline_revolutions:
                return
            learned = Baseline.from_rows({shaft: np.array(learning)})
            if self.baseline is None:
                self.baseline = learned
            else:
                self.baseline.include(learned)
            h.learning = False
            if len(rows) <= need:  # the latest row was one of the baseline's
                return
        h.learning = False
        h.level, h.beyond = self.baseline.level(shaft, h.row)

    @property
    def skipped(self) -> dict[str, int]:
        return {s: self.states[s].skipped for s in SHAFTS}


def warm_up(teeth: tuple[int, int], settings: MonitorSettings | None = None) -> "ConditionMonitor":
    """Run every compiled step of the chain once, on a throwaway monitor and a synthetic stream, so that the
    first real message does not pay the compilation (or the cache load) of the numba functions: a live monitor
    calls this before it subscribes. Returns the throwaway monitor (its rows show that each step ran)."""
    settings = dataclasses.replace(settings or MonitorSettings(), tsa_revolutions=1, baseline_revolutions=2)
    monitor = ConditionMonitor(teeth, settings)
    rate_hz, speed_rpm = 25600.0, 6000.0
    wheel_revolutions = 6  # from the third edge on, rows of both shafts, and a baseline learned
    time = np.arange(int(wheel_revolutions * teeth[1] / teeth[0] * 60.0 / speed_rpm * rate_hz)) / rate_hz
    angle = speed_rpm * math.pi / 30.0 * time
    columns = {settings.channel: np.sin(teeth[0] * angle) + 0.5 * np.sin(2 * teeth[0] * angle)
               + 0.25 * np.sin(3 * teeth[0] * angle) + 0.1 * np.sin(7.3 * angle)}
    for shaft, ratio in zip(SHAFTS, (1.0, teeth[0] / teeth[1])):
        shaft_angle = np.mod(ratio * angle, 2.0 * math.pi)
        columns[TACHO_CHANNELS[shaft]] = np.where(shaft_angle < math.pi, 5.0, 0.0)
        columns[ANGLE_CHANNELS[shaft]] = shaft_angle
    monitor.feed(time, columns)
    return monitor


def contiguous_segments(time: np.ndarray) -> list[slice]:
    """The stretches of ``time`` sampled without a gap (a step more than 1.5 sample periods, or backwards, ends
    one): an offline sweep records only its steps' windows, and a revolution must not span a gap."""
    if len(time) < 2:
        return [slice(0, len(time))]
    step = np.diff(time)
    period = float(np.median(step))
    cuts = np.flatnonzero((step > 1.5 * period) | (step <= 0)) + 1
    bounds = [0, *cuts.tolist(), len(time)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def condition_table(time: np.ndarray, columns: dict[str, np.ndarray], teeth: tuple[int, int],
                    settings: MonitorSettings | None = None, block_samples: int = 4096) -> dict[str, np.ndarray]:
    """The health rows of each shaft of a whole record, fed through a :class:`ConditionMonitor` in blocks (as
    the live monitor receives them), the revolution tracking restarted at each gap (the TSA, NA4's running
    variance and the baseline carry on); ``{shaft: (n, len(HEALTH_COLUMNS))}``."""
    monitor = ConditionMonitor(teeth, settings)
    rows: dict[str, list[np.ndarray]] = {s: [] for s in SHAFTS}
    for segment in contiguous_segments(time):
        monitor.restart_tracking()
        for start in range(segment.start, segment.stop, block_samples):
            sl = slice(start, min(start + block_samples, segment.stop))
            for row in monitor.feed(time[sl], {k: v[sl] for k, v in columns.items()}):
                rows[SHAFTS[int(row[1])]].append(row)
    return {s: np.array(r).reshape(-1, len(HEALTH_COLUMNS)) for s, r in rows.items()}


def order_map(time: np.ndarray, signal: np.ndarray, tacho: np.ndarray, points_per_rev: int,
              revolutions_per_spectrum: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An order map of a run-up (or a sweep's steps): per block of ``revolutions_per_spectrum`` revolutions of the
    shaft whose tachometer is given, the order amplitude spectrum of the order-resampled signal. Returns
    (speed_rpm (m,), orders (k,), amplitude (m, k)), orders in steps of 1 / revolutions_per_spectrum."""
    revs = []
    for segment in contiguous_segments(time):  # each stretch without a gap on its own
        revs += RevolutionTracker("shaft", points_per_rev).feed(time[segment], signal[segment], tacho[segment])
    r = max(int(revolutions_per_spectrum), 1)
    speeds, spectra = [], []
    for i in range(0, len(revs) - r + 1, r):
        block = revs[i:i + r]
        record = np.concatenate([b.samples for b in block])
        spectra.append(order_amplitudes(record))
        speeds.append(60.0 * r / (block[-1].t_end - block[0].t_start))
    orders = np.arange(points_per_rev * r // 2 + 1) / r
    return np.array(speeds), orders, np.array(spectra).reshape(len(speeds), len(orders))
