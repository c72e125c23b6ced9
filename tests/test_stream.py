"""Tests of the chunked simulation front end (gearbox_sim_node.solver.stream) on the paper's configuration.

The references are independent of the kernel where that is possible:
* chunking and state snapshots must not change a single bit of the output,
* strobe instants follow from the mesh kinematics alone (phase = 2 pi * z1 * integral of n(t)/60 dt),
* the speed channel of a ramp is a straight line through the commanded end points,
* the lumped model's mean DTE is the static deflection b0 + F/k_mean,
* the output channels satisfy the force law's own identities (dead zone, Eq. 7, Eq. 9, Eq. 10-11).

Conventions observed (and asserted) here, FE ``Simulator``:
* sample k of a chunk is the state at t0 + k/fs, the *start* of its sample interval;
* a strobe is written when the accumulated mesh phase reaches 2 pi within a step, so after ``reset()`` the
  first strobe is at t = T_mesh (none at t = 0) and a run of duration D at constant speed yields
  floor(D * f_mesh) strobes when D * f_mesh is not an integer. A crossing that falls exactly on a chunk end may
  land in either chunk (floating-point phase accumulation decides) but is never written twice.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearbox_sim_node import signals as sg
from gearbox_sim_node.model.assembly import GearboxModel
from gearbox_sim_node.model.config import ConfigError, load_config
from gearbox_sim_node.solver.stream import (
    PROJECTION_LABELS,
    Chunk,
    LumpedStream,
    SimulationDiverged,
    Simulator,
    make_simulator,
)
from presets import PAPER_100NM

SPEED = 4000.0  # r/min, load.speed_rpm of the paper config
BEARING_CHANNELS = tuple(f"{b}_{a}" for b in sg.BEARING_NAMES for a in ("x", "y", "z"))


# ----------------------------------------------------------------------------------------------- helpers
def assert_finite(chunk: Chunk) -> Chunk:
    """Every array a successful run returns is finite and well shaped."""
    n = chunk.time.shape[0]
    assert chunk.data.shape == (n, sg.N_CHANNELS)
    assert chunk.strobe_data.shape == (chunk.strobe_time.shape[0], sg.N_CHANNELS)
    for name in ("time", "data", "strobe_time", "strobe_data"):
        arr = getattr(chunk, name)
        assert np.all(np.isfinite(arr)), f"chunk.{name} holds non-finite values"
    return chunk


def f_mesh(rpm: float, teeth: int = 23) -> float:
    return teeth * rpm / 60.0


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def model() -> GearboxModel:
    return GearboxModel(load_config(PAPER_100NM))


@pytest.fixture(scope="module")
def shared_sim(model) -> Simulator:
    return Simulator(model, speed_rpm=SPEED)


@pytest.fixture
def sim(shared_sim) -> Simulator:
    """The module's simulator, back at t = 0 (static equilibrium) and the paper speed."""
    shared_sim.reset()
    shared_sim.speed_rpm = SPEED
    return shared_sim


@pytest.fixture(scope="module")
def static_projection_max(model, shared_sim) -> float:
    """Largest |y| of the nonlinear projections at the static equilibrium (what the bound check sees at t=0)."""
    return float(np.abs(shared_sim.rows @ shared_sim.basis.project(model, model.static_equilibrium())).max())


def test_basic_facts(sim, model):
    assert sim.pinion_teeth == 23
    assert model.geometry.mesh_frequency_hz(SPEED) == pytest.approx(f_mesh(SPEED), rel=1e-15)
    assert sim.sample_period == pytest.approx(1.0 / 20000.0, rel=1e-15)
    assert sim.time == 0.0 and sim.speed_rpm == SPEED
    c = assert_finite(sim.run(3))
    np.testing.assert_allclose(c.time, [0.0, 5e-5, 1e-4], rtol=0, atol=1e-18)
    assert sim.time == pytest.approx(3 * 5e-5, rel=1e-15)
    assert c.channel("dte") is not None and c.channel("dte").shape == (3,)
    with pytest.raises(ValueError, match="accepted: >= 1"):
        sim.run(0)


# ------------------------------------------------------------------------------- 1. chunk independence
@pytest.mark.parametrize("split", [(1, 7, 250, 742), (500, 1, 499), (999, 1)])
def test_chunking_does_not_change_the_output(sim, split):
    n = sum(split)
    assert n == 1000
    whole = assert_finite(sim.run(n))
    dt = sim.sample_period
    sim.reset()
    parts = [assert_finite(sim.run(k)) for k in split]
    for k, p in zip(split, parts):
        assert p.time.shape == (k,)
    # contiguous sample times: no gap, no overlap, chunk i+1 starts one dt after chunk i ends
    for a, b in zip(parts, parts[1:]):
        assert b.time[0] - a.time[-1] == pytest.approx(dt, rel=1e-9)
    joined = Chunk.concatenate(parts)
    np.testing.assert_allclose(np.diff(joined.time), dt, rtol=1e-9, atol=0)
    np.testing.assert_allclose(joined.time, dt * np.arange(n), rtol=0, atol=1e-15)
    np.testing.assert_allclose(joined.time, whole.time, rtol=0, atol=1e-15)
    # the state evolution is bit-identical
    np.testing.assert_array_equal(joined.data, whole.data)
    assert joined.strobe_time.shape == whole.strobe_time.shape
    np.testing.assert_allclose(joined.strobe_time, whole.strobe_time, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(joined.strobe_data, whole.strobe_data)
    # each chunk's strobes lie inside that chunk's span
    for p in parts:
        if p.strobe_time.size:
            assert p.strobe_time.min() >= p.time[0] and p.strobe_time.max() <= p.time[-1] + dt


def test_settling_evolves_the_state_as_a_run_does(sim):
    """``settle`` keeps no rows (a sweep step's settling) but the motion after it is bit for bit the one after a
    ``run`` of the same length: same samples, strobes and time; with the sensors on it is a run."""
    sim.run(333)
    after_run = sim.run(200)
    sim.reset()
    assert sim.settle(333) is None
    after_settle = sim.run(200)
    np.testing.assert_array_equal(after_settle.time, after_run.time)
    np.testing.assert_array_equal(after_settle.data, after_run.data)
    np.testing.assert_array_equal(after_settle.strobe_data, after_run.strobe_data)
    with_sensors = Simulator(load_config(PAPER_100NM, ["sensors.enabled=true"]), speed_rpm=SPEED)
    with_sensors.settle(100)
    assert with_sensors.time == pytest.approx(100 * with_sensors.sample_period)
    assert with_sensors.run(50).sensor_time is not None


def test_chunking_is_exact_while_bearings_cross_their_clearance():
    """Under a light load the bearings move in and out of their clearances (the kernel then treats their springs
    implicitly, and skips that work while all are outside): chunk boundaries still change nothing."""
    sim = Simulator(GearboxModel(load_config(PAPER_100NM, overrides=["load.input_torque=10"])), speed_rpm=3000.0)
    whole = assert_finite(sim.run(1200))
    bearings = np.column_stack([whole.channel(name) for name in BEARING_CHANNELS])
    inside = np.abs(bearings) < sim.law.bcl
    any_inside = inside.any(axis=1)
    assert any_inside.any() and not any_inside.all()  # samples with some bearing inside, and with none
    assert np.count_nonzero(np.diff(inside.astype(int), axis=0)) > 100  # many crossings
    sim.reset()
    split = (3, 17) + (1,) * 1180  # one-sample chunks: some boundaries fall on crossings
    assert sum(split) == 1200
    joined = Chunk.concatenate([assert_finite(sim.run(k)) for k in split])
    np.testing.assert_array_equal(joined.data, whole.data)
    np.testing.assert_array_equal(joined.strobe_data, whole.strobe_data)


def test_chunking_is_exact_while_the_teeth_impact():
    """At the calibrated default the teeth separate and strike again every mesh period at 8000 r/min; the kernel
    carries the mesh force's history (its extrapolation over the next step) and the events' corrections across
    chunk ends: one-sample chunks still change nothing, and a state snapshot restores it."""
    sim = Simulator(GearboxModel(load_config(None)), speed_rpm=8000.0)
    whole = assert_finite(sim.run(900))
    state = whole.channel("contact_state")
    assert (state == 0).any() and (state == 1).any()
    assert np.count_nonzero(np.diff(state)) > 20  # many separations and strikes
    sim.reset()
    parts = [assert_finite(sim.run(k)) for k in (5, 2)]
    snap = sim.get_state()
    parts += [assert_finite(sim.run(1)) for _ in range(893)]
    joined = Chunk.concatenate(parts)
    np.testing.assert_array_equal(joined.data, whole.data)
    np.testing.assert_array_equal(joined.strobe_data, whole.strobe_data)
    sim.set_state(snap)
    np.testing.assert_array_equal(sim.run(893).data, whole.data[7:])


# ------------------------------------------------------------------------------ 2. state round trip
def test_get_state_set_state_round_trip(sim, model):
    assert_finite(sim.run(300))
    snap = sim.get_state()
    t_snap = sim.time
    a = assert_finite(sim.run(500))
    # wander off: more samples, another speed
    sim.speed_rpm = 2000.0
    assert_finite(sim.run(123, speed_end_rpm=2500.0))
    sim.set_state(snap)
    assert sim.time == t_snap and sim.speed_rpm == SPEED
    b = assert_finite(sim.run(500))
    np.testing.assert_array_equal(b.time, a.time)
    np.testing.assert_array_equal(b.data, a.data)
    np.testing.assert_array_equal(b.strobe_time, a.strobe_time)
    np.testing.assert_array_equal(b.strobe_data, a.strobe_data)
    # the snapshot was a copy: running on did not alter it
    sim.set_state(snap)
    np.testing.assert_array_equal(sim.run(500).data, a.data)
    # and it transplants into another simulator of the same model
    other = Simulator(model, speed_rpm=1234.0)
    other.set_state(snap)
    assert other.time == t_snap and other.speed_rpm == SPEED
    c = assert_finite(other.run(500))
    np.testing.assert_array_equal(c.data, a.data)
    np.testing.assert_array_equal(c.strobe_data, a.strobe_data)


# -------------------------------------------------------------------------- 3. constant-speed strobes
@pytest.mark.parametrize("rpm", [1000.0, 4000.0, 7777.0])
def test_constant_speed_strobes(sim, rpm):
    sim.speed_rpm = rpm
    n = 4000
    c = assert_finite(sim.run(n))
    duration = n * sim.sample_period
    T = 1.0 / f_mesh(rpm)
    k = np.arange(1, c.strobe_time.size + 1)
    # first strobe one mesh period after t = 0, then every period
    np.testing.assert_allclose(c.strobe_time, k * T, rtol=1e-9, atol=0)
    cycles = duration * f_mesh(rpm)
    assert abs(cycles - round(cycles)) > 1e-6  # not on a boundary: the count is unambiguous
    assert c.strobe_time.size == math.floor(cycles)
    # strobe rows: phase 0, the running speed
    np.testing.assert_array_equal(c.strobe("mesh_phase"), 0.0)
    np.testing.assert_array_equal(c.strobe("speed_rpm"), rpm)
    phase = c.channel("mesh_phase")
    assert phase[0] == 0.0 and np.all((phase >= 0) & (phase < 2 * np.pi))


def test_strobe_on_sample_instant_equals_that_sample(sim):
    """At f_mesh = 1000 Hz a mesh period is exactly 20 samples: each strobe coincides with a sample instant,
    and the Hermite-interpolated strobe row must equal the sample row there (sample = state at its start)."""
    sim.speed_rpm = 60000.0 / 23.0
    chunks = [assert_finite(sim.run(20)) for _ in range(10)]
    c = Chunk.concatenate(chunks)
    # boundary convention: the crossing exactly at a chunk end lands in one chunk only (here: 9 = the
    # crossings at 1..9 ms; the one at 10 ms = the end of the run is pending or written, never doubled)
    assert c.strobe_time.size in (9, 10)
    np.testing.assert_allclose(c.strobe_time, 1e-3 * np.arange(1, c.strobe_time.size + 1), rtol=1e-9)
    idx = np.rint(c.strobe_time / sim.sample_period).astype(int)
    idx = idx[idx < c.time.size]
    scale = np.abs(c.data).max(axis=0) + 1e-300
    # mesh phase and the teeth in contact: the crossing instant belongs to either period (checked below)
    on_crossing = ("mesh_phase", "pinion_contact_tooth", "wheel_contact_tooth")
    cols = [i for i, name in enumerate(sg.CHANNEL_NAMES) if name not in on_crossing]
    rel = np.abs(c.strobe_data[: idx.size, cols] - c.data[idx][:, cols]) / scale[cols]
    assert rel.max() < 1e-9, rel.max()
    # mesh phase: 0 at the strobe, 0 or 2 pi - epsilon at the sample (same point of the period)
    ph = c.data[idx, sg.CHANNEL_INDEX["mesh_phase"]]
    assert np.all(np.minimum(ph, 2 * np.pi - ph) < 1e-9)
    # the teeth: the strobe's (the new pair), or at a sample still short of the crossing the pair before
    before = ph > np.pi
    for name, teeth in (("pinion_contact_tooth", 23), ("wheel_contact_tooth", 57)):
        at_strobe = c.strobe_data[: idx.size, sg.CHANNEL_INDEX[name]]
        at_sample = c.data[idx, sg.CHANNEL_INDEX[name]]
        np.testing.assert_array_equal(at_sample, np.where(before, (at_strobe - 1) % teeth, at_strobe))


# --------------------------------------------------------------------------------------- 4. speed ramps
def test_speed_ramp_within_a_chunk(sim):
    s0, s1, n = 1000.0, 3000.0, 2000
    sim.speed_rpm = s0
    c = assert_finite(sim.run(n, speed_end_rpm=s1))
    assert sim.speed_rpm == s1
    sp = c.channel("speed_rpm")
    inc = (s1 - s0) / n  # one sample's increment
    j = np.arange(n)
    slope, icpt = np.polyfit(j, sp, 1)
    assert slope == pytest.approx(inc, rel=1e-9)
    assert np.abs(np.polyval([slope, icpt], j) - sp).max() < 1e-9 * s1
    assert s0 <= sp[0] <= s0 + inc
    assert s1 - inc <= sp[-1] <= s1
    # strobes: integrated mesh cycles = z1/60 * integral of n(t) dt
    D = n * sim.sample_period
    cycles = 23.0 / 60.0 * 0.5 * (s0 + s1) * D
    assert abs(c.strobe_time.size - math.floor(cycles)) <= 1
    # and their instants solve 23/60 * (s0 t + a t^2 / 2) = k
    a = (s1 - s0) / D
    k = np.arange(1, c.strobe_time.size + 1)
    t_k = (-s0 + np.sqrt(s0 * s0 + 2.0 * a * k * 60.0 / 23.0)) / a
    np.testing.assert_allclose(c.strobe_time, t_k, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.strobe("speed_rpm"), s0 + a * t_k, rtol=0, atol=inc)
    assert np.all(np.diff(c.strobe("speed_rpm")) > 0)


def test_speed_ramps_across_chunks_are_continuous(sim):
    plan = [(400, 2000.0), (300, 4000.0), (200, None), (500, 1500.0), (100, 0.0)]
    sim.speed_rpm = 1000.0
    chunks, starts = [], []
    for n, end in plan:
        starts.append(sim.speed_rpm)
        chunks.append(assert_finite(sim.run(n, speed_end_rpm=end)))
        assert sim.speed_rpm == (starts[-1] if end is None else end)
    c = Chunk.concatenate(chunks)
    np.testing.assert_allclose(np.diff(c.time), sim.sample_period, rtol=1e-9)
    sp = c.channel("speed_rpm")
    steps = []
    for (n, end), s0 in zip(plan, starts):
        steps.append((s0 if end is None else end) - s0)
        steps[-1] /= n
    # within each chunk the speed moves by its own increment; across a seam by a blend of the two
    # neighbouring increments (no jump back to a stale speed)
    d = np.diff(sp)
    pos = 0
    for i, (n, _) in enumerate(plan):
        np.testing.assert_allclose(d[pos:pos + n - 1], steps[i], rtol=0, atol=1e-9)
        if i + 1 < len(plan):
            seam = d[pos + n - 1]
            lo, hi = sorted((steps[i], steps[i + 1]))
            assert lo - 1e-9 <= seam <= hi + 1e-9, (i, seam, steps[i], steps[i + 1])
        pos += n
    # mesh phase advances by 2 pi f_mesh dt per sample (to first order in the speed change per sample)
    adv = np.diff(np.unwrap(c.channel("mesh_phase")))
    expect = 2 * np.pi * f_mesh(sp[:-1]) * sim.sample_period
    np.testing.assert_allclose(adv, expect, rtol=0, atol=2 * np.pi * f_mesh(max(abs(x) for x in steps)) *
                               sim.sample_period + 1e-12)
    # the strobe count is the integrated number of mesh cycles (+- 1)
    cycles = sum(23.0 / 60.0 * 0.5 * (s0 + (s0 if e is None else e)) * n * sim.sample_period
                 for (n, e), s0 in zip(plan, starts))
    assert abs(c.strobe_time.size - math.floor(cycles)) <= 1
    assert np.all(np.diff(c.strobe_time) > 0)


# -------------------------------------------------------------------------------- 5. speed validation
BAD_SPEEDS = [float("nan"), float("inf"), -float("inf"), -1.0, -1e-12, 10000.000001, 1e9]


@pytest.mark.parametrize("bad", BAD_SPEEDS)
def test_speed_validation(sim, bad):
    assert_finite(sim.run(37))
    snap = sim.get_state()
    t = sim.time
    with pytest.raises(ConfigError, match=r"accepted: \[0, 10000\] r/min"):
        sim.speed_rpm = bad
    assert sim.speed_rpm == SPEED and sim.time == t
    with pytest.raises(ConfigError, match=r"speed_rpm: got .*accepted: \[0, 10000\] r/min"):
        sim.run(10, speed_end_rpm=bad)
    assert sim.speed_rpm == SPEED and sim.time == t
    # still working, and the rejected call left no trace in the state
    after = assert_finite(sim.run(50))
    sim.set_state(snap)
    np.testing.assert_array_equal(sim.run(50).data, after.data)


def test_speed_range_end_points_are_accepted(sim):
    sim.speed_rpm = 10000.0
    assert_finite(sim.run(20))
    c = assert_finite(sim.run(20, speed_end_rpm=0.0))
    assert sim.speed_rpm == 0.0
    c = assert_finite(sim.run(20))  # standing still: the mesh phase does not move, no strobes
    assert c.strobe_time.size == 0
    assert np.ptp(c.channel("mesh_phase")) == 0.0
    with pytest.raises(ValueError):
        sim.run_mesh_periods(5)


# --------------------------------------------------------------------------------- 6. blow-up detection
def test_tiny_displacement_bound_raises_at_once():
    sim = Simulator(load_config(PAPER_100NM, overrides=["solver.max_displacement=1e-8"]))
    with pytest.raises(SimulationDiverged) as info:
        sim.run(100)
    e = info.value
    msg = str(e)
    assert "t = " in msg and "max_displacement = 1e-08 m" in msg
    assert e.time == 0.0  # the static equilibrium already exceeds 10 nm
    assert e.where in PROJECTION_LABELS and e.where in msg
    assert "bearing" in e.where or "mesh" in e.where


def test_bound_crossed_mid_run_reports_its_time(static_projection_max):
    bound = 1.05 * static_projection_max  # passes at t = 0, crossed a few samples later
    sim = Simulator(load_config(PAPER_100NM, overrides=[f"solver.max_displacement={bound!r}"]), speed_rpm=SPEED)
    assert_finite(sim.run(1))
    with pytest.raises(SimulationDiverged) as info:
        sim.run(2000)
    e = info.value
    msg = str(e)
    assert e.time > sim.sample_period * 0.5
    # Checked at every integration step: the time is a whole number of steps.
    assert e.time / sim.step == pytest.approx(round(e.time / sim.step), abs=1e-6)
    assert f"t = {e.time:.6f} s" in msg
    assert e.where in PROJECTION_LABELS and ("bearing" in e.where or "mesh" in e.where)
    assert "exceeded" in msg and f"{bound:g}" in msg
    assert sim.time == sim.sample_period  # the failed chunk was not counted...
    assert np.isfinite(sim.eta).all()  # ...and the state is the one from before it


@pytest.mark.parametrize("which", ["eta", "eta_dot"])
def test_nan_in_state_is_detected(sim, which):
    assert_finite(sim.run(10))
    t = sim.time
    getattr(sim, which)[0] = np.nan
    with pytest.raises(SimulationDiverged, match="non-finite") as info:
        sim.run(10)
    assert "t = " in str(info.value)
    assert info.value.time == pytest.approx(t, abs=1e-15)
    assert info.value.where in PROJECTION_LABELS
    sim.reset()  # reset recovers a clean state
    assert_finite(sim.run(20))


@pytest.mark.parametrize("value", [np.inf, 1e200])
def test_infinite_state_is_reported_as_divergence(sim, value):
    assert_finite(sim.run(3))
    sim.eta[0] = value
    with pytest.raises(SimulationDiverged):
        sim.run(5)


def test_absurd_divergence_bound_is_refused():
    """The bound on the nonlinear DOFs is capped (1 m), so a run cannot pass off an overflowing force as fine."""
    with pytest.raises(ConfigError, match=r"solver.max_displacement.*accepted"):
        load_config(PAPER_100NM, overrides=["solver.max_displacement=1e300"])


def test_successful_run_never_returns_non_finite_data():
    sim = Simulator(load_config(PAPER_100NM, overrides=["solver.max_displacement=1.0", "model.case=uncoupled"]),
                    speed_rpm=SPEED)
    assert_finite(sim.run(10))
    sim.eta *= 1e303  # |y| ~ 1e299: finite and inside the bound, but k_m * y overflows
    try:
        c = sim.run(1)
    except SimulationDiverged:
        return
    assert_finite(c)


def test_data_of_successful_runs_are_finite_over_the_speed_range(sim):
    for rpm in (300.0, 2500.0, 6000.0, 10000.0):
        sim.reset()
        sim.speed_rpm = rpm
        assert_finite(sim.run(1500))


# ------------------------------------------------------------------------------------ 7. lumped fidelity
@pytest.fixture(scope="module")
def lumped():
    s = make_simulator(load_config(PAPER_100NM, overrides=["model.fidelity=lumped"]), speed_rpm=500.0)
    assert isinstance(s, LumpedStream)
    return s


def test_lumped_fidelity(lumped):
    s = lumped
    s.reset()
    s.speed_rpm = 500.0
    m = s.model
    settle = assert_finite(s.run(4000))  # 0.2 s, 38 mesh periods
    parts = [assert_finite(s.run(k)) for k in (1, 7, 2000)]
    c = Chunk.concatenate(parts)
    # contiguous time
    allt = np.concatenate([settle.time, c.time])
    np.testing.assert_allclose(np.diff(allt), s.sample_period, rtol=1e-9)
    for a, b in zip([settle, *parts], parts):
        assert b.time[0] - a.time[-1] == pytest.approx(s.sample_period, rel=1e-9)
    # static deflection
    F, k, b0 = m.static_mesh_force, m.mesh.stiffness_mean, m.mesh.half_backlash
    dte_static = b0 + F / k
    assert c.channel("dte").mean() == pytest.approx(dte_static, rel=0.02)
    # no shafts, no bearings
    for name in BEARING_CHANNELS + ("pinion_torsion", "wheel_torsion"):
        np.testing.assert_array_equal(c.channel(name), 0.0, err_msg=name)
    np.testing.assert_array_equal(c.channel("backlash"), 2 * b0)
    np.testing.assert_array_equal(c.channel("centre_distance"), m.mesh.centre_distance)
    np.testing.assert_allclose(c.channel("speed_rpm"), 500.0, rtol=1e-12)
    assert set(np.unique(c.channel("contact_state"))) <= {-1.0, 0.0, 1.0}
    # strobes: one per mesh period (lumped convention: crossings in (t_start, t_end])
    T = 1.0 / f_mesh(500.0)
    kk = np.arange(1, settle.strobe_time.size + 1)
    np.testing.assert_allclose(settle.strobe_time, kk * T, rtol=1e-9)
    assert settle.strobe_time.size == math.floor(4000 * s.sample_period / T)
    # reset reproduces
    s.reset()
    np.testing.assert_array_equal(s.run(4000).data, settle.data)


def test_lumped_speed_ramp(lumped):
    s = lumped
    s.reset()
    s.speed_rpm = 500.0
    c = assert_finite(s.run(100, speed_end_rpm=1000.0))
    sp = c.channel("speed_rpm")
    inc = 500.0 / 100
    assert 500.0 <= sp[0] <= 500.0 + inc + 1e-9 and 1000.0 - inc - 1e-9 <= sp[-1] <= 1000.0
    np.testing.assert_allclose(np.diff(sp), inc, rtol=1e-9)
    assert s.speed_rpm == 1000.0
    with pytest.raises(ConfigError, match=r"accepted: \[0, 10000\] r/min"):
        s.run(10, speed_end_rpm=float("nan"))


def test_lumped_uses_the_same_sample_time_convention(lumped):
    s = lumped
    s.reset()
    s.speed_rpm = 500.0
    c = s.run(10)
    np.testing.assert_allclose(c.time, s.sample_period * np.arange(10), rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------ 8. FE output sanity
def check_force_law_identities(model, c: Chunk):
    """Channel identities that follow from the force law alone."""
    st = c.channel("contact_state")
    F = c.channel("mesh_force")
    dte, rate = c.channel("dte"), c.channel("dte_rate")
    k = c.channel("mesh_stiffness")
    hb = 0.5 * c.channel("backlash")
    assert set(np.unique(st)) <= {-1.0, 0.0, 1.0}
    # dead zone
    np.testing.assert_array_equal(st == 1, dte > hb)
    np.testing.assert_array_equal(st == -1, dte < -hb)
    # separated: no force at all
    np.testing.assert_array_equal(F[st == 0], 0.0)
    for comp in ("mesh_force_x", "mesh_force_y", "mesh_force_z"):
        np.testing.assert_array_equal(c.channel(comp)[st == 0], 0.0)
    # in contact: Eq. 7, F = k_m (dte -+ b/2) + c_m dte'
    cm = model.mesh.damping
    on = st != 0
    expect = k[on] * (dte[on] - st[on] * hb[on]) + cm * rate[on]
    np.testing.assert_allclose(F[on], expect, rtol=1e-9, atol=1e-9 * np.abs(F).max())
    # Eq. 9: the components are F n with |n| = 1
    mag = np.sqrt(c.channel("mesh_force_x") ** 2 + c.channel("mesh_force_y") ** 2 + c.channel("mesh_force_z") ** 2)
    np.testing.assert_allclose(mag, np.abs(F), rtol=1e-9, atol=1e-9)


def test_fe_output_sanity_coupled_4000rpm(sim, model):
    c = assert_finite(sim.run(4000))  # 0.2 s, 306 mesh periods
    mesh = model.mesh
    # stiffness: k_mean + k_amp * w(phase) with w of zero mean and (max - min)/2 = 1 (helical waveform: not
    # symmetric, min(w) = -1.156, max(w) = 0.844), so the range is 2 k_amp wide but not k_mean +- k_amp
    k = c.channel("mesh_stiffness")
    w = mesh.tvms_table
    lo = mesh.stiffness_mean + mesh.stiffness_amplitude * w.min()
    hi = mesh.stiffness_mean + mesh.stiffness_amplitude * w.max()
    assert mesh.stiffness_mean == 6e8 and mesh.stiffness_amplitude == 6e7
    assert np.all(k >= lo * (1 - 1e-12)) and np.all(k <= hi * (1 + 1e-12))
    assert np.ptp(k) <= 2 * mesh.stiffness_amplitude * (1 + 1e-12)
    assert np.ptp(k) > 1.9 * mesh.stiffness_amplitude
    assert k.mean() == pytest.approx(mesh.stiffness_mean, rel=5e-3)
    assert np.all(k >= 6e8 - 2 * 6e7) and np.all(k <= 6e8 + 2 * 6e7)
    # centre distance near nominal, backlash follows it (Eq. 10-11)
    l0 = model.geometry.centre_distance
    assert l0 == pytest.approx(0.159433, abs=1e-6)
    ell = c.channel("centre_distance")
    assert np.abs(ell - l0).max() < 1e-4
    b = c.channel("backlash")
    assert np.ptp(b) > 1e-7  # the coupled case: backlash varies with the centre distance
    rb = sum(model.geometry.base_radii)
    a0 = model.geometry.transverse_pressure_angle
    alpha = np.arccos(rb / ell)
    expect = 2 * mesh.half_backlash + 2 * rb * ((np.tan(alpha) - alpha) - (math.tan(a0) - a0))
    np.testing.assert_allclose(b, expect, rtol=1e-6)
    # contact
    st = c.channel("contact_state")
    F = c.channel("mesh_force")
    assert np.mean(st == 1) > 0.9
    # drive-side contact at 4000 r/min: the damping term never pulls the force below zero here (measured
    # min ~ 1.2 kN); at >= 6000 r/min it does (Kelvin-Voigt contact), so only the identity is general
    assert F[st == 1].min() > 0.0
    check_force_law_identities(model, c)
    np.testing.assert_array_equal(c.channel("speed_rpm"), SPEED)


@pytest.mark.parametrize("case", ["uncoupled", "tooth_only"])
def test_fe_output_sanity_other_cases(case):
    m = GearboxModel(load_config(PAPER_100NM, overrides=[f"model.case={case}"]))
    s = Simulator(m, speed_rpm=SPEED)
    c = assert_finite(s.run(2000))
    np.testing.assert_array_equal(c.channel("backlash"), 2 * m.mesh.half_backlash)
    np.testing.assert_array_equal(c.channel("backlash"), 12e-6)
    assert np.abs(c.channel("centre_distance") - m.geometry.centre_distance).max() < 1e-4
    check_force_law_identities(m, c)


def test_fe_harmonic_stiffness_stays_within_mean_plus_minus_amplitude():
    m = GearboxModel(load_config(PAPER_100NM, overrides=["mesh.stiffness_waveform=harmonic"]))
    s = Simulator(m, speed_rpm=SPEED)
    k = assert_finite(s.run(2000)).channel("mesh_stiffness")
    assert np.all(k >= (6e8 - 6e7) * (1 - 1e-9)) and np.all(k <= (6e8 + 6e7) * (1 + 1e-9))
    assert np.ptp(k) > 0.99 * 2 * 6e7


# ------------------------------------------------------------------------------ live reconfiguration
def test_reconfigured_without_changes_continues_the_run(model):
    """Carrying the state through the physical DOFs into an identical model maps it exactly and continues the
    same trajectory; the restarted force history (first step at constant force) costs a transient that has
    died out within a few mesh periods."""
    a = Simulator(model, speed_rpm=4000.0)
    a.run(400)
    b = a.reconfigured([])
    np.testing.assert_allclose(b.eta, a.eta, rtol=0, atol=1e-12 * np.abs(a.eta).max())
    np.testing.assert_allclose(b.eta_dot, a.eta_dot, rtol=0, atol=1e-12 * np.abs(a.eta_dot).max())
    ca, cb = a.run(400), b.run(400)
    np.testing.assert_allclose(cb.time, ca.time, rtol=0, atol=1e-15)
    scale = np.ptp(ca.channel("dte"))
    diff = np.abs(cb.channel("dte") - ca.channel("dte"))
    assert diff.max() < 0.05 * scale  # the first step after the restart (measured: 2 %)
    assert diff[200:].max() < 1e-4 * scale  # 10 mesh periods later


def test_reconfigured_backlash_takes_effect_and_keeps_time(model):
    a = Simulator(model, speed_rpm=4000.0)
    a.run(200)
    b = a.reconfigured(["mesh.half_backlash=2e-6", "model.case=uncoupled"])
    c = b.run(200)
    assert c.time[0] == pytest.approx(200 * a.sample_period, abs=1e-15)
    assert np.all(c.channel("backlash") == 4e-6)
    assert np.isfinite(c.data).all()


def test_reconfigured_refuses_bad_and_fixed_values_and_leaves_the_original(model):
    a = Simulator(model, speed_rpm=4000.0)
    a.run(100)
    state = a.get_state()
    with pytest.raises(ConfigError, match="mesh.half_backlash"):
        a.reconfigured(["mesh.half_backlash=-1"])
    with pytest.raises(ConfigError, match="solver.substeps: cannot change while running"):
        a.reconfigured(["solver.substeps=7"])
    after = a.get_state()
    for key in state:
        np.testing.assert_array_equal(np.asarray(after[key]), np.asarray(state[key]))
    assert np.isfinite(a.run(10).data).all()


# ----------------------------------------------------------------------------------------------- reduction
def test_modes_that_nothing_reaches_are_dropped_and_the_rest_kept(model, shared_sim):
    """A mode below the cutoff is left out only when its shape is zero on every projection and torsion row and
    the load does not excite it; then it keeps its zero amplitude whatever the force law does, so leaving it
    out is exact. Every other mode below the cutoff is kept."""
    from gearbox_sim_node.solver.modal import ModalBasis

    law = shared_sim.law
    full = ModalBasis.from_model(model, shared_sim.cutoff_hz)
    basis = shared_sim.basis
    below = basis.n_modes - basis.static_modes  # the static-correction modes come last, above the cutoff
    assert full.uncoupled_dropped == 0
    assert basis.uncoupled_dropped == full.n_modes - below >= 1
    kept = np.isin(full.frequencies_hz, basis.frequencies_hz[:below])
    assert kept.sum() == below
    rows = np.vstack([law.P, law.T])
    reach = np.abs(rows @ full.shapes).max(axis=0)
    load = np.abs(full.static_modal_force)
    # the dropped ones: zero (round-off) coupling, against O(1) for the kept ones
    assert reach[~kept].max() < 1e-9 * reach.max() and load[~kept].max() < 1e-9 * load.max()
    assert np.all((reach[kept] > 1e-6 * reach.max()) | (load[kept] > 1e-6 * load.max()))


def test_padding_of_the_mode_axis_stays_zero(sim):
    """The kernel's zero-padded modes (whole vector lengths) carry no motion after a nonlinear run."""
    sim.speed_rpm = 8000.0
    sim.run_for(0.01)
    n = sim.basis.n_modes
    assert sim._modal_state.shape[1] % sim.MODE_PADDING == 0 and sim._modal_state.shape[1] >= n
    assert np.all(sim._modal_state[:, n:] == 0.0)
    assert np.any(sim._modal_state[0, :n] != 0.0)


def test_an_unknown_implicit_contacts_mode_is_refused_naming_the_accepted_ones(model):
    with pytest.raises(ValueError, match=r"implicit_contacts: got 'bearings'; accepted: 'none', 'mesh', 'all'"):
        Simulator(model, implicit_contacts="bearings")
