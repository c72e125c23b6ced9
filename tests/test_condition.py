"""Condition indicators (analysis/condition.py) on synthetic signals with known answers: Gaussian statistics, the
time-synchronous average's attenuation, exact order resampling under a speed ramp, FM0 / FM4 / NA4 / sideband
levels of constructed signals, the baseline's thresholds, and the monitor's independence of the block size."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gearbox_sim_node.analysis import condition as cm
from gearbox_sim_node.model.config import ConfigError

TEETH = (23, 57)
FS = 25600.0
CH = cm.DEFAULT_CHANNEL


def kurtosis_se(n: int) -> float:
    """Standard error of the sample kurtosis of n Gaussian values (sqrt(24 / n), large n)."""
    return math.sqrt(24.0 / n)


def ramp_angle(t, rpm0, rpm1, duration):
    """Pinion angle (rad) of a linear speed ramp from rpm0 to rpm1 over ``duration``."""
    w0, w1 = rpm0 * math.pi / 30.0, rpm1 * math.pi / 30.0
    return w0 * t + 0.5 * (w1 - w0) / duration * t * t


def ttl(angle):
    """0/5 V once per revolution, high over the first half turn: rising edge at angle 0 mod 2 pi."""
    return np.where(np.mod(angle, 2 * math.pi) < math.pi, 5.0, 0.0)


def smooth_tacho(angle):
    """A tachometer whose threshold crossing linear interpolation finds to O(dt^3): 2.5 + 2.5 sin(angle)."""
    return 2.5 + 2.5 * np.sin(angle)


def columns(angle_p, signal, tacho=ttl):
    angle_w = angle_p * TEETH[0] / TEETH[1]
    return {CH: signal, "pinion_tacho": tacho(angle_p), "wheel_tacho": tacho(angle_w)}


def independent_points(rpm):
    """The independent noise values in one resampled revolution: the samples per revolution (the resampling
    interpolates between them) or the points per revolution, the fewer."""
    return min(int(60.0 / rpm * FS), cm.DEFAULT_POINTS_PER_REV["pinion"])


def steady(rpm, revs, seed=0):
    t = np.arange(int(revs * 60.0 / rpm * FS)) / FS
    return t, rpm * math.pi / 30.0 * t, np.random.default_rng(seed)


def pinion_rows(t, cols, settings=None):
    return cm.condition_table(t, cols, TEETH, settings)["pinion"]


def col(rows, name):
    return rows[:, cm.HEALTH_COLUMNS.index(name)]


def test_gaussian_kurtosis_is_three():
    rng = np.random.default_rng(1)
    n = 1 << 16
    assert abs(cm.kurtosis(rng.normal(size=n)) - 3.0) < 4 * kurtosis_se(n)
    # a sinusoid: 1.5 exactly
    assert cm.kurtosis(np.sin(2 * np.pi * np.arange(1000) / 1000)) == pytest.approx(1.5, rel=1e-9)


def test_tsa_attenuates_noise_as_one_over_sqrt_k():
    t, a, rng = steady(3000, 140)
    noise = rng.normal(scale=1.0, size=len(t))
    mesh = 0.05 * np.sin(TEETH[0] * a) + 0.05 * np.sin(2 * TEETH[0] * a) + 0.05 * np.sin(3 * TEETH[0] * a)
    for k in (1, 4, 16):
        s = cm.MonitorSettings(tsa_revolutions=k)
        state = cm.IndicatorState("pinion", TEETH[0], s)
        tracker = cm.RevolutionTracker("pinion", s.points_per_rev[0])
        revs = tracker.feed(t, noise + mesh, ttl(a))
        rms_noise = []
        for rev in revs:
            if state.add(rev) is not None:
                residual = state.tsa - _mesh_part(state.tsa, TEETH[0])
                rms_noise.append(np.sqrt(np.mean(residual ** 2)))
        # the TSA keeps the noise within the resampled band (the spline interpolates samples spaced
        # samples_per_rev / n apart); compare with the single-revolution level
        if k == 1:
            level_1 = np.mean(rms_noise)
        else:
            ratio = np.mean(rms_noise) / level_1
            # sampling error of a mean of many rms values is small; allow 10 %
            assert ratio == pytest.approx(1.0 / math.sqrt(k), rel=0.1), k


def _mesh_part(record, z):
    spec = np.fft.rfft(record)
    keep = np.zeros_like(spec)
    keep[z::z] = spec[z::z]
    return np.fft.irfft(keep, len(record))


def test_tsa_of_a_non_synchronous_sinusoid_is_the_dirichlet_kernel():
    """A sinusoid at the non-integer shaft order o averages over K revolutions to |sin(pi K f) / (K sin(pi f))| of
    its amplitude, f the fractional part of o."""
    order, k = 10.37, 8
    t, a, _ = steady(1500, k + 3)
    sig = np.sin(order * a)
    s = cm.MonitorSettings(tsa_revolutions=k)
    tracker = cm.RevolutionTracker("pinion", s.points_per_rev[0])
    revs = tracker.feed(t, sig, smooth_tacho(a))[:k]
    assert len(revs) == k
    tsa = np.mean([r.samples for r in revs], axis=0)
    f = order % 1.0
    expected = abs(math.sin(math.pi * k * f) / (k * math.sin(math.pi * f)))
    assert np.sqrt(2 * np.mean(tsa ** 2)) == pytest.approx(expected, rel=0.05)


def test_revolution_instants_exact_for_constant_acceleration():
    # r(t) revolutions = r0 + w t + c t^2: edges where r is an integer
    w, c = 20.0, 15.0
    edges = [(-w + math.sqrt(w * w + 4 * c * k)) / (2 * c) for k in range(3)]
    inst = cm.revolution_instants(edges[0], edges[1], edges[2], 64)
    revs = w * inst + c * inst ** 2
    assert np.allclose(revs, 1.0 + np.arange(64) / 64, atol=1e-12)


def test_order_resampling_exact_under_a_speed_ramp():
    """A pure shaft-order sinusoid under a linear ramp 1000 -> 3000 r/min resamples to the same sinusoid in
    angle every revolution (the quadratic angle is exact for constant acceleration)."""
    duration = 1.0
    t = np.arange(int(duration * FS)) / FS
    a = ramp_angle(t, 1000.0, 3000.0, duration)
    order = 5
    sig = np.cos(order * a + 0.3)
    n = 256
    revs = cm.RevolutionTracker("pinion", n).feed(t, sig, smooth_tacho(a))
    assert len(revs) >= 25
    expected = np.cos(order * 2 * np.pi * np.arange(n) / n + 0.3)
    for rev in revs[1:]:  # the first revolution has no edge before it: constant speed assumed
        assert np.max(np.abs(rev.samples - expected)) < 2e-3
    # the revolution speeds follow the ramp: mean speed of a revolution ~ speed at its middle
    mid = np.array([0.5 * (r.t_start + r.t_end) for r in revs])
    assert np.allclose([r.speed_rpm for r in revs], 1000.0 + 2000.0 * mid / duration, rtol=1e-3)
    # a TTL tachometer (edges known to a sample): the same within the edge timing error
    ttl_revs = cm.RevolutionTracker("pinion", n).feed(t, sig, ttl(a))
    for rev in ttl_revs[1:]:
        assert np.max(np.abs(rev.samples - expected)) < 0.05


def test_fm0_and_sidebands_of_a_modulated_mesh_tone():
    """Mesh tone of amplitude A at order z, amplitude-modulated at shaft order 1 with depth m: sidebands z +- 1 of
    A m / 2 each, so sideband_1 = m; FM0 = peak-to-peak / A."""
    t, a, _ = steady(2000, 12)
    z = TEETH[0]
    m = 0.2
    sig = (1.0 + m * np.cos(a)) * np.sin(z * a) + 0.5 * np.sin(2 * z * a) + 0.25 * np.sin(3 * z * a)
    rows = pinion_rows(t, columns(a, sig, smooth_tacho))
    assert len(rows)
    assert np.allclose(col(rows, "sideband_1"), m, rtol=2e-3)
    assert np.allclose(col(rows, "sideband_2"), 0.0, atol=2e-3)
    tone = np.sin(z * a) + 0.5 * np.sin(2 * z * a) + 0.25 * np.sin(3 * z * a)
    rows = pinion_rows(t, columns(a, tone, smooth_tacho))
    theta = 2 * np.pi * np.arange(20000) / 20000
    ptp = np.ptp(np.sin(z * theta) + 0.5 * np.sin(2 * z * theta) + 0.25 * np.sin(3 * z * theta))
    assert np.allclose(col(rows, "fm0"), ptp / 1.75, rtol=2e-3)


def test_fm4_near_three_for_mesh_harmonics_and_noise_and_raised_by_an_impulse():
    t, a, rng = steady(3000, 40)
    z = TEETH[0]
    mesh = sum(np.sin(h * z * a + h) / h for h in range(1, 5)) + 0.3 * np.sin(a)
    noise = rng.normal(scale=0.2, size=len(t))
    rows = pinion_rows(t, columns(a, mesh + noise))
    n = independent_points(3000)
    fm4 = col(rows, "fm4")
    # each FM4 is a kurtosis of n Gaussian values (the TSA's noise): within 4 standard errors of 3 on average
    assert abs(np.mean(fm4) - 3.0) < 4 * kurtosis_se(n)
    assert np.all(np.abs(fm4 - 3.0) < 5 * kurtosis_se(n))
    # the TSA's own kurtosis is that of the harmonics, far from 3: FM4 is 3 because they were removed
    assert np.all(col(rows, "kurtosis") < 2.5)
    # an impulse once per revolution (a cracked tooth meshing): FM4 far above
    pulse = 3.0 * np.exp(-0.5 * ((np.mod(a - 1.0, 2 * np.pi)) / 0.02) ** 2)
    fm4_faulty = col(pinion_rows(t, columns(a, mesh + noise + pulse)), "fm4")
    assert np.all(fm4_faulty > 3.0 + 20 * kurtosis_se(n))


def test_na4_three_when_stationary_and_rising_with_a_growing_fault():
    t, a, rng = steady(3000, 60)
    z = TEETH[0]
    mesh = np.sin(z * a) + 0.5 * np.sin(2 * z * a) + 0.3 * np.sin(3 * z * a)
    noise = rng.normal(scale=0.2, size=len(t))
    rows = pinion_rows(t, columns(a, mesh + noise))
    n = independent_points(3000)
    assert abs(np.mean(col(rows, "na4")) - 3.0) < 4 * kurtosis_se(n)
    # a fault whose amplitude grows with time: its residual variance outgrows the running mean, NA4 climbs
    growth = np.clip((t - t[-1] / 2) / (t[-1] / 2), 0, None)
    pulse = 2.0 * growth * np.exp(-0.5 * ((np.mod(a - 1.0, 2 * np.pi)) / 0.02) ** 2)
    na4 = col(pinion_rows(t, columns(a, mesh + noise + pulse)), "na4")
    assert na4[-1] > 3.0 + 10 * kurtosis_se(n) and na4[-1] > na4[len(na4) // 2]


def test_monitor_is_independent_of_the_block_size_and_learns_its_baseline():
    t, a, rng = steady(4000, 45)
    z = TEETH[0]
    sig = np.sin(z * a) + 0.4 * np.sin(2 * z * a) + 0.2 * np.sin(3 * z * a) + rng.normal(scale=0.1, size=len(t))
    sig += 0.3 * np.sin(TEETH[1] * a * TEETH[0] / TEETH[1])  # (the same mesh seen from the wheel)
    cols = columns(a, sig)
    whole = cm.condition_table(t, cols, TEETH, block_samples=len(t))
    small = cm.condition_table(t, cols, TEETH, block_samples=37)
    for shaft in cm.SHAFTS:
        assert whole[shaft].shape == small[shaft].shape and len(whole[shaft])
        assert np.allclose(whole[shaft], small[shaft], rtol=1e-9, atol=1e-12)
    pin = whole["pinion"]
    assert np.all(np.diff(col(pin, "revolution")) == 1)
    # a TTL edge is placed between its two samples: each revolution's period within one sample
    one_sample = 4000.0 / 60.0 / FS
    assert np.allclose(col(pin, "shaft_speed_rpm"), 4000.0, rtol=1.01 * one_sample)
    wheel = whole["wheel"]
    assert np.allclose(col(wheel, "shaft_speed_rpm"), 4000.0 * TEETH[0] / TEETH[1], rtol=1.01 * one_sample)
    # the learned baseline: mean and sample standard deviation of the first M rows, thresholds mean + 3 sigma
    s = cm.MonitorSettings(baseline_revolutions=10)
    mon = cm.ConditionMonitor(TEETH, s)
    mon.feed(t, cols)
    ref = pin[:10, -len(cm.INDICATORS):]
    assert mon.baseline is not None
    assert np.allclose(mon.baseline.mean["pinion"], ref.mean(axis=0))
    sigma = np.maximum(ref.std(axis=0, ddof=1), cm.MIN_RELATIVE_SIGMA * np.abs(ref.mean(axis=0)))
    assert np.allclose(mon.baseline.thresholds("pinion"), ref.mean(axis=0) + 3 * sigma)
    level, beyond = mon.baseline.level("pinion", np.concatenate([pin[0, :4], ref.mean(axis=0) + 4 * sigma]))
    assert level == 1 and beyond == list(cm.INDICATORS)
    level, _ = mon.baseline.level("pinion", np.concatenate([pin[0, :4], ref.mean(axis=0) + 7 * sigma]))
    assert level == 2


def test_degenerate_revolutions_give_no_rows():
    t, a, _ = steady(3000, 12)
    rows = cm.condition_table(t, columns(a, np.zeros_like(t)), TEETH)
    assert all(len(r) == 0 for r in rows.values())
    mon = cm.ConditionMonitor(TEETH)
    mon.feed(t, columns(a, np.zeros_like(t)))
    assert mon.skipped["pinion"] > 0
    # no tachometer edge at all: nothing, and no error
    assert all(len(r) == 0 for r in cm.condition_table(t, {CH: np.ones_like(t), "pinion_tacho": np.zeros_like(t),
                                                           "wheel_tacho": np.zeros_like(t)}, TEETH).values())


def test_revolutions_indicated_together_equal_one_at_a_time_around_a_degenerate_one():
    """add_many stacks a block's TSAs into one FFT call; the rows, the skipped count and NA4's running variance
    (fed in order by every TSA with a residual and a difference signal) must be those of one revolution at a time,
    also when a non-finite revolution in the middle of the block spoils the TSAs that include it."""
    z = TEETH[0]
    s = cm.MonitorSettings(tsa_revolutions=3)
    n = s.points_per_rev[0]
    angle = 2 * math.pi * np.arange(n) / n
    rng = np.random.default_rng(5)
    revs = []
    for i in range(14):
        samples = np.sin(z * angle) + 0.3 * np.sin(2 * z * angle) + 0.2 * np.sin(3 * z * angle)
        samples = samples + rng.normal(scale=0.05 * (1 + i), size=n)  # a growing residual: NA4 moves
        if i == 6:
            samples[100] = math.nan
        revs.append(cm.Revolution("pinion", i, 0.01 * i, 0.01 * (i + 1), samples))
    single, together = cm.IndicatorState("pinion", z, s), cm.IndicatorState("pinion", z, s)
    one_by_one = [r for r in (single.add(rev) for rev in revs) if r is not None]
    batched = together.add_many(revs[:2]) + together.add_many(revs[2:11]) + together.add_many(revs[11:])
    # the TSAs that include revolution 6 (ending at 6, 7 and 8) give no row
    assert single.skipped == together.skipped == 3
    assert len(one_by_one) == len(batched) == 14 - 2 - 3
    assert np.array_equal(np.array(one_by_one), np.array(batched))
    assert np.all(np.isfinite(np.array(batched)))
    assert np.array_equal(single.tsa, together.tsa)
    # the running total recovered once the non-finite revolution left the ring: the TSA is the last three's mean
    assert np.allclose(together.tsa, np.mean([r.samples for r in revs[-3:]], axis=0), rtol=0, atol=1e-12)


def test_warm_up_runs_every_step_for_both_shafts():
    """The live monitor's warm-up (before it subscribes) must reach the indicators and the baseline of both
    shafts, or the first real message still pays the numba compilation."""
    for settings in (None, cm.MonitorSettings(edge_timing="encoder", points_per_rev=(1024, 2048))):
        monitor = cm.warm_up(TEETH, settings)
        assert all(monitor.health[s].row is not None and not monitor.health[s].learning for s in cm.SHAFTS)
        assert monitor.settings.points_per_rev == (settings or cm.MonitorSettings()).points_per_rev


@pytest.mark.parametrize("kw, text", [
    ({"channel": "dte"}, "channel"),
    ({"points_per_rev": (64, 4096)}, "points per revolution of the pinion"),
    ({"tsa_revolutions": 0}, "tsa_revolutions"),
    ({"baseline_revolutions": 1}, "baseline_revolutions"),
    ({"sideband_orders": 40}, "sideband_orders"),
])
def test_bad_settings_are_refused_naming_them(kw, text):
    with pytest.raises(ConfigError, match=text):
        cm.ConditionMonitor(TEETH, cm.MonitorSettings(**kw))


def test_order_map_of_a_run_up_finds_the_mesh_order():
    duration = 1.0
    t = np.arange(int(duration * FS)) / FS
    a = ramp_angle(t, 600.0, 3000.0, duration)
    sig = np.sin(TEETH[0] * a) + 0.1 * np.sin(7 * a)
    speed, orders, amp = cm.order_map(t, sig, ttl(a), 256)
    assert len(speed) > 10 and np.all(np.diff(speed) > 0)
    assert np.all(orders[np.argmax(amp, axis=1)] == TEETH[0])
    assert np.allclose(amp[1:, TEETH[0]], 1.0, atol=0.05)
    assert np.allclose(amp[1:, 7], 0.1, atol=0.02)


def test_encoder_edge_timing_is_exact_where_the_ttl_edge_is_within_a_sample():
    duration = 1.0
    t = np.arange(int(duration * FS)) / FS
    a = ramp_angle(t, 1000.0, 3000.0, duration)
    cols = columns(a, np.cos(5 * a + 0.3))
    cols |= {"pinion_shaft_angle": np.mod(a, 2 * np.pi), "wheel_shaft_angle": np.mod(a * TEETH[0] / TEETH[1],
                                                                                     2 * np.pi)}
    w0, c = 1000.0 * np.pi / 30.0, 0.5 * 2000.0 * np.pi / 30.0 / duration
    k = np.arange(1, 25)
    exact = (-w0 + np.sqrt(w0 * w0 + 4 * c * 2 * np.pi * k)) / (2 * c)
    found = cm.rising_edges(t, cols["pinion_tacho"], angle=cols["pinion_shaft_angle"])[:24]
    assert np.max(np.abs(found - exact)) < 1e-3 / FS
    assert np.max(np.abs(cm.rising_edges(t, cols["pinion_tacho"])[:24] - exact)) <= 0.5 / FS + 1e-12
    revs = cm.RevolutionTracker("pinion", 256).feed(t, cols[CH], cols["pinion_tacho"], cols["pinion_shaft_angle"])
    expected = np.cos(5 * 2 * np.pi * np.arange(256) / 256 + 0.3)
    assert all(np.max(np.abs(r.samples - expected)) < 2e-3 for r in revs[1:])
    cols[CH] = np.sin(TEETH[0] * a) + 0.5 * np.sin(2 * TEETH[0] * a) + 0.25 * np.sin(3 * TEETH[0] * a)
    rows = cm.condition_table(t, cols, TEETH, cm.MonitorSettings(edge_timing="encoder"))["pinion"]
    assert len(rows) > 10 and np.allclose(col(rows, "sideband_1"), 0.0, atol=1e-3)


def test_lagrange_resampling_is_exact_for_quintics():
    """Six nodes: a polynomial of degree 5 is reproduced exactly anywhere between them."""
    x = np.arange(30.0) * 0.5 + 3.0  # samples at 3.0 + 0.5 i
    poly = np.polynomial.Polynomial([1.0, -2.0, 0.5, 0.1, -0.02, 0.003])
    instants = np.linspace(4.05, 16.4, 97)
    out = np.empty_like(instants)
    cm.lagrange_resample(poly(x), 3.0, 0.5, instants, out)
    assert np.allclose(out, poly(instants), rtol=1e-11, atol=1e-9)


N_REV = cm.DEFAULT_POINTS_PER_REV["pinion"]


def window_bounds(n, z):
    return np.round(np.arange(z + 1) * n / z).astype(int)


def test_tooth_window_energy_locates_a_one_tooth_event_and_conserves_energy():
    z = TEETH[0]
    bounds = window_bounds(N_REV, z)
    record = np.zeros(N_REV)
    a, b = bounds[7], bounds[8]
    record[a + 10:a + 30] = 2.0  # an event inside tooth window 7 only
    energy = cm.tooth_window_energy(record, z)
    assert energy.shape == (z,) and np.flatnonzero(energy).tolist() == [7]
    assert energy[7] == pytest.approx(20 * 4.0 / (b - a))
    # Gaussian noise: the windows' mean squares, weighted by their lengths, are the record's; each is sigma^2 within
    # its chi-square spread (sqrt(2 / points) relative)
    rng = np.random.default_rng(3)
    noise = rng.normal(scale=0.5, size=(40, N_REV))
    e = cm.tooth_window_energy(noise, z)
    assert e.shape == (40, z)
    assert np.allclose((e * np.diff(bounds)).sum(axis=1) / N_REV, np.mean(noise ** 2, axis=1))
    assert np.all(np.abs(e / 0.25 - 1.0) < 5.0 * math.sqrt(2.0 / (N_REV // z)))


def test_difference_signal_removes_exactly_the_mesh_orders_their_first_sidebands_and_low_orders():
    z = TEETH[0]
    theta = 2 * np.pi * np.arange(N_REV) / N_REV
    regular = 1.5 + sum(np.cos(o * theta + 0.3 * o) for o in (1, 2, z - 1, z, z + 1, 2 * z - 1, 2 * z, 3 * z + 1))
    other = 0.7 * np.sin(5 * theta) + 0.2 * np.cos((z + 2) * theta)  # neither a mesh order nor a first sideband
    assert np.max(np.abs(cm.difference_signal(regular, z))) < 1e-10
    assert np.allclose(cm.difference_signal(regular + other, z), other, atol=1e-10)


def _study_case(revs, severity=0.0, seed=1, settle=None):
    from gearbox_sim_node.studies import condition as study

    c = study.Case(3000.0, severity, seed, settle_revolutions=settle or study.SETTLE_REVOLUTIONS)
    c.revs, c.rev_end_s, c.start_s = revs, (np.arange(len(revs)) + 2) * 0.02, 0.0
    return c


def _one_tooth_event(tooth, amplitude):
    """A once-per-revolution event inside one tooth window (a cracked tooth meshing), one revolution's record."""
    bounds = window_bounds(N_REV, TEETH[0])
    centre = 0.5 * (bounds[tooth] + bounds[tooth + 1])
    return amplitude * np.exp(-0.5 * ((np.arange(N_REV) - centre) / 8.0) ** 2)


def test_toothwise_indicator_null_in_gaussian_noise_and_raised_by_a_one_tooth_event():
    from gearbox_sim_node.studies import condition as study

    z = TEETH[0]
    rng = np.random.default_rng(5)
    noise = lambda n: rng.normal(size=(n, N_REV))  # noqa: E731
    # Gaussian noise: each window's mean square is a chi-square over about N/z points (less the removed orders),
    # so the largest of z over the median is a little above 1: within 1 + 5 sqrt(2 / (N / z))
    _, null = study.tooth_ratio_rows(_study_case(noise(60)), z)
    assert len(null) == 60 - cm.DEFAULT_TSA_REVOLUTIONS + 1
    assert np.all(null > 1.0) and np.all(null < 1.0 + 5.0 * math.sqrt(2.0 / (N_REV / z)))
    event = _one_tooth_event(11, 3.0)
    cases = [_study_case(noise(60)), _study_case(noise(100), seed=2), _study_case(noise(100), seed=3, settle=73),
             _study_case(noise(30) + event, severity=0.2)]
    got = study.toothwise(cases, z)
    assert got["detection"]["0.2"]["share"] == 1.0
    assert got["detection"]["0.2"]["first"] == pytest.approx(cm.DEFAULT_TSA_REVOLUTIONS + 1)
    # the null's threshold: the largest of z windows is skewed (Gumbel-like: about 1 % beyond mean + 3 sigma), and
    # 56 rows of 5-revolution TSAs are about 11 independent ones, so the threshold itself is uncertain: a loose bound
    assert all(v <= 0.2 for v in got["false_alarms"].values()) and len(got["false_alarms"]) == 2


def test_signature_finds_a_synchronous_event_under_broadband_noise_at_its_tooth():
    from gearbox_sim_node.studies import condition as study

    z = TEETH[0]
    rng = np.random.default_rng(7)
    sigma, m = 2.0, 28
    event = _one_tooth_event(4, 12.0)
    cases = [_study_case(rng.normal(scale=sigma, size=(60, N_REV))),
             _study_case(rng.normal(scale=sigma, size=(100, N_REV)), seed=2),
             _study_case(rng.normal(scale=sigma, size=(100, N_REV)), seed=3, settle=73),
             _study_case(rng.normal(scale=sigma, size=(m, N_REV)) + event, severity=0.4)]
    sig = study.signature(cases, z)
    assert sig["revolutions"] == m
    # the difference band keeps most of white noise's power: between 80 % and 100 % of sigma (less 1/m, the mean)
    assert 0.8 * sigma < sig["nonsync_rms"] < sigma
    floor = sig["cases"][cases[2].label]["peak_window_rms"]
    broadband = sig["nonsync_rms"] * math.sqrt(2.0 / m)  # two m-revolution means of white noise differ by this
    assert 0.8 * broadband < floor < 1.6 * broadband
    crack = sig["cases"]["crack 0.4"]
    bounds = window_bounds(N_REV, z)
    own = math.sqrt(np.mean(cm.difference_signal(event, z)[bounds[4]:bounds[5]] ** 2))
    assert crack["window"] == 4 and own > 5 * floor
    assert abs(crack["peak_window_rms"] - own) < 2.0 * floor


@pytest.mark.parametrize("argv, fragment", [
    (["--set", "model.fidelity=lumped"], "model.fidelity: got 'lumped'; accepted: 'fe'"),
    (["--out", "{tmp}/file"], "is a file; accepted: a folder"),
    (["--out", "{tmp}/file/figures"], "is a file; accepted: a folder")])
def test_condition_study_with_the_lumped_model_or_out_at_a_file_is_refused_before_it_runs(capsys, tmp_path, argv,
                                                                                          fragment):
    """Before: the lumped model was a TypeError traceback after an empty figure folder was made; --out at or
    through a file "[Errno 17] File exists" (exit 1)."""
    from gearbox_sim_node.cli import main

    (tmp_path / "file").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "figures")]
    assert main(["condition-study", "--quick", *argv]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing made


DEFAULT_CONFIG = str(Path(__file__).resolve().parents[1] / "msg_configs" / "paper.yaml")


@pytest.mark.parametrize("argv, torque, label", [
    ([], 10.15, "msg_configs/paper_10Nm.yaml"),
    (["--config", DEFAULT_CONFIG], None, DEFAULT_CONFIG),
    (["--set", "load.input_torque=20"], 20.0, "msg_configs/paper_10Nm.yaml")])
def test_condition_study_runs_on_the_loaded_preset_unless_told_otherwise(monkeypatch, tmp_path, argv, torque, label):
    """The study's model is msg_configs/paper_10Nm.yaml (a loaded gearbox), not the calibrated default; --config
    replaces it and --set changes it, and the report names what it ran on."""
    from gearbox_sim_node.cli import main
    from gearbox_sim_node.model.config import load_config
    from gearbox_sim_node.studies import condition as study

    got = {}
    monkeypatch.setattr(study, "reproduce", lambda out, cfg, **kw: got.update(cfg=cfg, **kw))
    assert main(["condition-study", "--quick", "--out", str(tmp_path / "figures"), *argv]) == 0
    expected = torque if torque is not None else load_config()["load"]["input_torque"]
    assert got["cfg"]["load"]["input_torque"] == expected
    assert got["config_label"] == label
    assert all(a in got["command"] for a in argv)


def test_a_crossing_with_frequent_healthy_false_alarms_is_no_detection():
    """The study's verdict: a crossing within the goal counts only where both healthy stretches cross at most
    FALSE_ALARM_LIMIT of their revolutions."""
    from gearbox_sim_node.studies import condition as study

    def result(fa, late):
        return {"false_alarms": {"any": fa}, "late_false_alarms": {"any": late}}

    early = {"any": 6.0}
    assert study.detected(result(0.0, 0.0), early)
    assert study.detected(result(study.FALSE_ALARM_LIMIT, 0.0), early)
    assert not study.detected(result(0.01, 0.15), early)  # the later healthy stretch crosses too often
    assert not study.detected(result(0.0, 0.0), {"any": study.GOAL_REVOLUTIONS + 1.0})
    assert not study.detected(result(0.0, 0.0), {"any": None})


def test_tsa_lengths_give_each_length_its_first_row_and_find_a_strong_event_there():
    from gearbox_sim_node.studies import condition as study

    z = TEETH[0]
    rng = np.random.default_rng(11)
    noise = lambda n: rng.normal(size=(n, N_REV))  # noqa: E731
    cases = [_study_case(noise(60)), _study_case(noise(100), seed=2), _study_case(noise(100), seed=3, settle=73),
             _study_case(noise(30) + _one_tooth_event(5, 20.0), severity=0.2)]
    got = study.tsa_lengths(cases, z, lengths=(3, 6, 9))
    assert list(got) == ["3", "6", "9"]
    for k, r in got.items():
        # the first revolution only opens the count: a TSA of K has its first row K + 1 revolutions in
        assert r["first_row_revolution"] == pytest.approx(int(k) + 1)
        assert r["detection"]["0.2"]["any"] == pytest.approx(int(k) + 1) and r["detection"]["0.2"]["share_any"] == 1
        assert r["false_alarms"]["any"] <= 0.2 and r["late_false_alarms"]["any"] <= 0.2
    # within the goal's 10 revolutions only while K + 1 <= 10 (and where the healthy checks stay quiet)
    assert not got["9"]["meets"] or 9 + 1 <= study.GOAL_REVOLUTIONS
    assert got["3"]["meets"] == (max(got["3"]["false_alarms"]["any"], got["3"]["late_false_alarms"]["any"])
                                 <= study.FALSE_ALARM_LIMIT)


@pytest.mark.slow
def test_rows_with_tsa_equal_the_monitors_rows_on_a_simulated_case():
    from gearbox_sim_node.model.config import load_config
    from gearbox_sim_node.studies import condition as study

    cfg = load_config("gearbox_sim_node/msg_configs/paper.yaml")
    case = study.run_case(cfg, 6000.0, 0.2, 1, 12, settle_revolutions=2)
    again = study.rows_with_tsa(case, cfg["gears"]["pinion_teeth"], cm.DEFAULT_TSA_REVOLUTIONS)
    assert len(case.rows) >= 3 and len(again) == len(case.rows)
    assert np.allclose(again[:, 0], case.rows[:, 0], rtol=0, atol=1e-12)  # the same revolutions, closed alike
    assert np.allclose(again[:, -len(cm.INDICATORS):], case.rows[:, -len(cm.INDICATORS):], rtol=1e-12, atol=0)
