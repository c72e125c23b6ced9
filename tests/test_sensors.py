"""The sensor channels (solver/sensors.py): housing accelerometers, tachometers and shaft angles at the DAQ rate.

The references are independent of the chain's code where possible:
* the journal's acceleration from the kernel's own displacement channel (its spectrum times omega^2), on a
  periodic operating point whose mesh harmonics fall on FFT bins;
* the housing against the analytic transmissibility |T(j w)| of a base-excited oscillator;
* the anti-alias filter against its specification (scipy's response of the designed sections, and sinusoids
  pushed through the streaming chain in chunks of odd lengths);
* the tachometer's edges against the shaft's kinematics (revolution m at m * 60 / n);
* the noise's power spectral density against the stated density.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal

from gearbox_sim_node import signals as sg
from gearbox_sim_node.model.config import ConfigError, load_config
from gearbox_sim_node.record import messages as rm
from gearbox_sim_node.record.layout import recording_metadata
from gearbox_sim_node.record.topics import load_topics
from gearbox_sim_node.solver import sensors as sn
from gearbox_sim_node.solver.kernel import C_ROTATION, N_CAPTURE, N_CAPTURE_BEARINGS
from gearbox_sim_node.solver.stream import Chunk, Simulator, make_simulator
from presets import PAPER_100NM

STEP_S = 1.0 / 80000.0  # a 12.5 us step (20 kHz x 4 substeps, the default)
G = sn.G_STANDARD
# an ideal accelerometer (no mounted resonance, no high-pass, no noise) on a rigid housing
IDEAL = {"sensors.enabled": True, "sensors.housing_rigid": True, "sensors.accel_mounted_resonance_hz": None,
         "sensors.accel_highpass_hz": 0.0, "sensors.accel_noise_density_ug_per_sqrt_hz": 0.0}
MESH_1KHZ_RPM = 1000.0 * 60.0 / 23.0  # mesh frequency 1000 Hz: its harmonics fall on the bins of 0.1 s windows


def sensors_cfg(**overrides):
    return load_config(overrides={**IDEAL, **{f"sensors.{k}": v for k, v in overrides.items()}})


def chain_of(cfg) -> sn.SensorChain:
    return sn.SensorChain(cfg, STEP_S, cfg["gears"]["pinion_teeth"], cfg["gears"]["wheel_teeth"])


def synthetic_capture(n_steps, first_step=0, amplitude_m=0.0, freq_hz=1000.0, rotation_per_step=0.0):
    """Capture rows of journals moving as amplitude sin(2 pi f t) (all eight channels alike) and a rotation
    advancing uniformly (mesh periods per step)."""
    t = (first_step + np.arange(n_steps)) * STEP_S
    w = 2.0 * math.pi * freq_hz
    rows = np.zeros((n_steps, N_CAPTURE))
    rows[:, :N_CAPTURE_BEARINGS] = (amplitude_m * np.sin(w * t))[:, None]
    rows[:, N_CAPTURE_BEARINGS:2 * N_CAPTURE_BEARINGS] = (amplitude_m * w * np.cos(w * t))[:, None]
    rows[:, C_ROTATION] = (first_step + np.arange(n_steps)) * rotation_per_step
    return rows


def stream(chain, total_steps, chunk_steps, **motion):
    """Feed ``total_steps`` of synthetic capture through ``chain`` in chunks; the DAQ (times, rows)."""
    times, rows, done = [], [], 0
    sizes = list(chunk_steps) if isinstance(chunk_steps, (list, tuple)) else None
    i = 0
    while done < total_steps:
        n = min(sizes[i % len(sizes)] if sizes else chunk_steps, total_steps - done)
        buffer, view = chain.capture_buffer(n)
        view[:] = synthetic_capture(n, done, **motion)
        t, r = chain.process(buffer, done)
        times.append(t)
        rows.append(r)
        done += n
        i += 1
    return np.concatenate(times), np.concatenate(rows)


def amplitude_at(t, x, freq_hz):
    """Least-squares amplitude of the sinusoid of ``freq_hz`` in x(t) (with an offset)."""
    w = 2.0 * math.pi * freq_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return math.hypot(c[0], c[1])


# -- configuration -----------------------------------------------------------------------------------------------
def test_a_daq_rate_above_the_step_rate_is_refused_naming_the_step_rate():
    step_rate = {"solver.sample_rate_hz": 20000.0, "solver.substeps": 5}  # 100 kHz
    with pytest.raises(ConfigError, match=r"sensors\.daq_rate_hz: got 110000.0, above the solver's step rate; "
                                          r"accepted: \[1000, 100000\] Hz"):
        load_config(overrides=step_rate | {"sensors.daq_rate_hz": 110000.0})
    load_config(overrides=step_rate | {"sensors.daq_rate_hz": 100000.0})  # up to the step rate itself
    load_config(overrides={"sensors.daq_rate_hz": 160000.0, "solver.substeps": 8})  # a finer step allows more
    with pytest.raises(ConfigError, match=r"above the solver's step rate; accepted: \[1000, 40000\] Hz"):
        Simulator(load_config(overrides={"sensors.enabled": True, "sensors.daq_rate_hz": 51200.0}), substeps=2)


@pytest.mark.parametrize("overrides, fragment", [
    ({"sensors.anti_alias_stopband_fraction": 0.3}, r"anti_alias_stopband_fraction: got 0.3; accepted: \("),
    ({"sensors.daq_rate_hz": 2000.0, "sensors.accel_highpass_hz": 900.0},
     r"accel_highpass_hz: got 900.0; accepted: \[0, 800\) Hz, below the anti-alias passband edge"),
    ({"sensors.tacho_pulse_width_deg": 0.5}, r"tacho_pulse_width_deg: got 0.5, shorter than one DAQ sample at "
                                             r"load.max_speed_rpm = 10000; accepted: \[2.344, 180\] deg"),
    ({"sensors.daq_rate_hz": 500.0}, r"sensors.daq_rate_hz: got 500.0, out of range"),
])
def test_inconsistent_sensor_settings_are_refused_with_the_accepted_range(overrides, fragment):
    with pytest.raises(ConfigError, match=fragment):
        load_config(overrides=overrides)


# -- the housing ---------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def periodic_runs():
    """The 100 N m preset at a 1000 Hz mesh (period-1), DAQ at the output rate: rigid and soft housings."""
    runs = {}
    for name, extra in (("rigid", {}), ("soft", {"sensors.housing_rigid": False,
                                                  "sensors.housing_natural_frequency_hz": 1500.0,
                                                  "sensors.housing_damping_ratio": 0.05})):
        cfg = load_config(PAPER_100NM, {**IDEAL, "sensors.daq_rate_hz": 20000.0, "load.speed_rpm": MESH_1KHZ_RPM,
                                        **extra})
        sim = Simulator(cfg)
        runs[name] = Chunk.concatenate([sim.run(2000) for _ in range(4)])
    return runs


def last_window(chunk, n=2000):
    """The output samples and the DAQ samples (here on the same instants) of one 0.1 s window near the end."""
    t0 = chunk.time[-n - 100]
    out = (chunk.time >= t0 - 1e-9) & (chunk.time < t0 + (n - 0.5) / 20000.0)
    daq = (chunk.sensor_time >= t0 - 1e-9) & (chunk.sensor_time < t0 + (n - 0.5) / 20000.0)
    assert out.sum() == daq.sum() == n
    np.testing.assert_allclose(chunk.sensor_time[daq], chunk.time[out], rtol=0, atol=1e-12)
    return out, daq


def test_a_rigid_housing_gives_the_journals_acceleration(periodic_runs):
    """At each mesh harmonic, the housing accelerometer's amplitude is omega^2 times that of the bearing
    displacement channel, within the anti-alias filter's passband ripple (0.1 dB)."""
    c = periodic_runs["rigid"]
    out, daq = last_window(c)
    f = np.fft.rfftfreq(2000, 1.0 / 20000.0)
    low = 10 ** (-0.1 / 20.0) - 2e-3  # the ripple, and the acceleration estimate's and discretisation's 0.2 %
    for b in sg.BEARING_NAMES:
        for axis in "xy":
            x = np.fft.rfft(c.channel(f"{b}_{axis}")[out])
            a = np.fft.rfft(c.sensor(f"housing_{b}_{axis}_accel")[daq])
            for k in (100, 200, 300):  # 1, 2 and 3 kHz
                expected = abs(x[k]) * (2.0 * math.pi * f[k]) ** 2
                if expected > 1e-3 * np.abs(a).max():
                    assert low <= abs(a[k]) / expected <= 1.002, (b, axis, f[k])


def test_a_soft_housing_follows_the_transmissibility_and_attenuates_above_resonance(periodic_runs):
    rigid, soft = periodic_runs["rigid"], periodic_runs["soft"]
    np.testing.assert_array_equal(rigid.data, soft.data)  # one-way: the housing does not act on the shafts
    _, daq = last_window(rigid)
    wn, zeta = 2.0 * math.pi * 1500.0, 0.05
    for name in ("housing_pinion_drive_end_y_accel", "housing_wheel_free_end_x_accel"):
        r, s = np.fft.rfft(rigid.sensor(name)[daq]), np.fft.rfft(soft.sensor(name)[daq])
        for k, f_hz in ((100, 1000.0), (200, 2000.0), (300, 3000.0)):
            w = 2.0 * math.pi * f_hz
            transmissibility = abs((2j * zeta * wn * w + wn ** 2) / (wn ** 2 - w ** 2 + 2j * zeta * wn * w))
            assert abs(s[k]) / abs(r[k]) == pytest.approx(transmissibility, rel=0.01), (name, f_hz)
        assert abs(s[300]) < 0.4 * abs(r[300])  # well above resonance the housing attenuates


def estimate_response(theta, n_hold):
    """The acceleration estimate's response to a tone (theta = w h) over the true acceleration's, from its stencil:
    [alpha (2 - 2 cos theta) + beta theta sin theta] / theta^2."""
    alpha, beta = sn.acceleration_weights(n_hold)
    return (alpha * (2.0 - 2.0 * np.cos(theta)) + beta * theta * np.sin(theta)) / theta ** 2


@pytest.mark.parametrize("rigid, mount", [(False, False), (True, True), (False, True)])
def test_the_housing_and_mount_stages_match_their_analytic_responses(rigid, mount):
    """The acceleration estimate and the hold sections together against T(j w) M(j w): within 1 % up to 9 kHz and
    3 % up to 12 kHz (0.15 of the step rate; the mounted resonance, at 0.31 of it, is the least exact)."""
    f = np.linspace(50.0, 12000.0, 200)
    w = 2.0 * math.pi * f
    wn, zeta, wr, zr = 2.0 * math.pi * 2000.0, 0.05, 2.0 * math.pi * 25000.0, 0.03
    sections, analog = [], np.ones_like(w, dtype=complex)
    if not rigid:
        sections.append(sn.housing_section(2000.0, zeta, STEP_S))
        analog *= (2j * zeta * wn * w + wn ** 2) / (wn ** 2 - w ** 2 + 2j * zeta * wn * w)
    if mount:
        sections.append(sn.mounted_resonance_section(25000.0, zr, STEP_S))
        analog *= wr ** 2 / (wr ** 2 - w ** 2 + 2j * zr * wr * w)
    _, h = signal.sosfreqz(np.array(sections), f, fs=1.0 / STEP_S)
    digital = np.abs(h) * estimate_response(w * STEP_S, len(sections))
    low = f <= 9000.0
    np.testing.assert_allclose(digital[low], np.abs(analog[low]), rtol=0.01)
    np.testing.assert_allclose(digital, np.abs(analog), rtol=0.03)


def test_the_journal_acceleration_is_fourth_order_exact_on_a_sinusoid():
    n = 400
    rows = synthetic_capture(n, amplitude_m=1e-6, freq_hz=3000.0)
    out = np.empty((n - 2, N_CAPTURE_BEARINGS))
    sn.journal_acceleration(rows, 1, STEP_S, *sn.acceleration_weights(0), out)
    t = np.arange(1, n - 1) * STEP_S
    w = 2.0 * math.pi * 3000.0
    exact = -1e-6 * w * w * np.sin(w * t)
    theta = w * STEP_S
    np.testing.assert_allclose(out[:, 0], exact, rtol=0, atol=1e-6 * w * w * (theta ** 4 / 360.0) * 1.01)


# -- the anti-alias filter ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("rigid, mounted", [(False, True), (True, True), (True, False)])  # 7, 6, 5 sections
def test_the_streamed_cascade_is_scipys_sosfilt(rigid, mounted):
    """The cascade (two sections at a time, block by block, state carried across uneven chunks) filters as
    scipy.signal.sosfilt does the whole record at once, channel by channel."""
    cfg = load_config(overrides={"sensors.housing_rigid": rigid} |
                      ({} if mounted else {"sensors.accel_mounted_resonance_hz": None}))
    sos = sn.step_rate_sos(cfg["sensors"], STEP_S)
    assert sos.shape[0] == 5 + int(not rigid) + int(mounted)
    x = np.random.default_rng(5).standard_normal((3000, N_CAPTURE_BEARINGS))
    expected = signal.sosfilt(sos, x, axis=0)
    state, done, out = np.zeros((sos.shape[0], 2, N_CAPTURE_BEARINGS)), 0, x.copy()
    for n in (1, 700, 255, 257, 1000, 787):
        sn.sos_filter(sos, state, out[done:done + n])
        done += n
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("rate", [20000.0, 25600.0, 51200.0])
def test_the_anti_alias_filter_meets_its_specification(rate):
    s = sensors_cfg(daq_rate_hz=rate)["sensors"]
    sos = sn.anti_alias_sos(s, 1.0 / STEP_S)
    passband, stopband = 0.4 * rate, 0.5 * rate
    assert sn.anti_alias_edges_hz(s, 1.0 / STEP_S) == (passband, stopband)
    _, hp = signal.sosfreqz(sos, np.linspace(0.0, passband, 2000), fs=1.0 / STEP_S)
    gain_db = 20.0 * np.log10(np.abs(hp))
    assert gain_db.max() <= 1e-9 and gain_db.min() >= -0.1 - 1e-6  # ripple within 0.1 dB
    _, hs = signal.sosfreqz(sos, np.linspace(stopband, 0.5 / STEP_S, 4000), fs=1.0 / STEP_S)
    assert 20.0 * np.log10(np.abs(hs).max()) <= -80.0 + 1e-6  # 80 dB from the DAQ's Nyquist frequency on


@pytest.mark.parametrize("freq_hz, passband", [(2000.0, True), (9000.0, True), (13500.0, False), (30000.0, False)])
def test_sinusoids_through_the_streaming_chain_meet_the_filter_specification(freq_hz, passband):
    """A journal sinusoid in chunks of odd lengths (crossing chunk boundaries) at 25.6 kHz DAQ: passband tones
    come out with the designed gain (within the interpolation's error) and within the ripple; tones from the
    DAQ's Nyquist frequency on come out at least 80 dB down, aliased or not."""
    cfg = sensors_cfg(daq_rate_hz=25600.0)
    amplitude = 1e-7
    t, rows = stream(chain_of(cfg), 40000, [997, 1501, 3203], amplitude_m=amplitude, freq_hz=freq_hz)
    np.testing.assert_allclose(np.diff(t), 1.0 / 25600.0, rtol=1e-9)
    keep = t > 0.1  # past the start transient
    a_in = amplitude * (2.0 * math.pi * freq_hz) ** 2
    seen_hz = freq_hz if freq_hz < 12800.0 else abs(freq_hz - 25600.0 * round(freq_hz / 25600.0))
    for c in (0, 5):
        a_out = amplitude_at(t[keep], rows[keep, c], seen_hz)
        if passband:
            _, h = signal.sosfreqz(chain_of(cfg).sos, [freq_hz], fs=1.0 / STEP_S)
            assert a_out / a_in == pytest.approx(abs(h[0]), rel=2e-3)  # the 6-point interpolation's error
            assert 10 ** (-0.1 / 20.0) - 2e-3 <= a_out / a_in <= 1.002
        else:
            assert a_out / a_in <= 10 ** (-80.0 / 20.0) * 1.05


def test_the_sensor_rows_do_not_depend_on_the_chunking():
    cfg = sensors_cfg(daq_rate_hz=51200.0, accel_noise_density_ug_per_sqrt_hz=4.0, accel_highpass_hz=0.5,
                      housing_rigid=False, accel_mounted_resonance_hz=25000.0)
    motion = {"amplitude_m": 1e-7, "freq_hz": 3300.0, "rotation_per_step": 0.01}
    t1, r1 = stream(chain_of(cfg), 12000, 12000, **motion)
    t2, r2 = stream(chain_of(cfg), 12000, [701, 1999, 333], **motion)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(r1, r2)


# -- noise ---------------------------------------------------------------------------------------------------------
def test_the_noise_has_the_stated_density_and_repeats_with_its_seed():
    cfg = sensors_cfg(daq_rate_hz=25600.0, accel_noise_density_ug_per_sqrt_hz=4.0, accel_highpass_hz=0.5)
    t, rows = stream(chain_of(cfg), 160000, 4000)  # 2 s at rest: the noise alone
    f, psd = signal.welch(rows[:, :N_CAPTURE_BEARINGS], fs=25600.0, nperseg=4096, axis=0)
    band = (f >= 100.0) & (f <= 10000.0)
    level = np.sqrt(psd[band].mean(axis=0)) / G * 1e6  # ug/sqrt(Hz), per channel
    np.testing.assert_allclose(level, 4.0, rtol=0.03)
    _, again = stream(chain_of(cfg), 160000, 4000)
    np.testing.assert_array_equal(rows, again)
    _, other = stream(chain_of(load_config(overrides={**IDEAL, "sensors.accel_noise_density_ug_per_sqrt_hz": 4.0,
                                                      "sensors.noise_seed": 1})), 8000, 4000)
    assert not np.array_equal(other[:, :8], rows[:len(other), :8])
    assert abs(np.corrcoef(other[:, 0], rows[:len(other), 0])[0, 1]) < 0.1


def test_the_output_range_clips_and_the_sensitivity_sets_it():
    cfg = sensors_cfg(accel_output_range_v=5.0, accel_sensitivity_mv_per_g=100.0)
    _, rows = stream(chain_of(cfg), 20000, 4000, amplitude_m=1e-4, freq_hz=1000.0)  # 400 g peaks
    assert np.abs(rows[:, :8]).max() == pytest.approx(50.0 * G)  # +-5 V at 100 mV/g: +-50 g


# -- tachometer ----------------------------------------------------------------------------------------------------
def test_the_tachometer_edges_fall_exactly_on_the_first_sample_after_each_revolution():
    speed = 3100.0  # r/min: the revolutions' instants times the DAQ rate are far from whole numbers
    cfg = load_config(overrides={"sensors.enabled": True, "load.speed_rpm": speed})
    sim = Simulator(cfg)
    c = Chunk.concatenate([sim.run(1000) for _ in range(8)])  # 0.4 s
    fs = cfg["sensors"]["daq_rate_hz"]
    t = c.sensor_time
    for shaft, teeth in (("pinion", 23), ("wheel", 57)):
        period = 60.0 / speed * teeth / 23.0
        tacho = c.sensor(f"{shaft}_tacho")
        assert set(np.unique(tacho)) == {0.0, 5.0}
        rising = np.flatnonzero((tacho[1:] == 5.0) & (tacho[:-1] == 0.0)) + 1
        crossings = period * np.arange(1, int(t[-1] / period) + 1)
        assert len(rising) == len(crossings) and tacho[0] == 5.0  # high at t = 0, the angle's zero
        for i, tc in zip(rising, crossings):
            assert abs(tc * fs - round(tc * fs)) > 1e-6  # no crossing sits on a sample (the check is sharp)
            assert i == math.ceil(tc * fs)
        # the angle channel is the shaft's: 2 pi t / period, wrapped, and the pulse is its first 10 degrees
        angle = c.sensor(f"{shaft}_shaft_angle")
        expected = np.mod(2.0 * math.pi * t / period, 2.0 * math.pi)
        diff = np.angle(np.exp(1j * (angle - expected)))
        assert np.abs(diff).max() < 1e-9
        np.testing.assert_array_equal(tacho == 5.0, angle < math.radians(10.0))
        assert angle.min() >= 0.0 and angle.max() < 2.0 * math.pi


# -- the simulator's side ------------------------------------------------------------------------------------------
def test_sensors_on_leave_the_other_channels_bit_identical():
    runs = {}
    for on in (False, True):
        sim = Simulator(load_config(overrides={"sensors.enabled": on, "load.speed_rpm": 6000.0}))
        runs[on] = [sim.run(n) for n in (700, 1300)]
    for off, on in zip(runs[False], runs[True]):
        np.testing.assert_array_equal(off.data, on.data)
        np.testing.assert_array_equal(off.time, on.time)
        np.testing.assert_array_equal(off.strobe_data, on.strobe_data)
        assert off.sensor_time is None and on.sensor_time is not None
    spec = load_topics().one("sensors")
    builders = rm.make_builders([spec], 5e-5, 57 / 23, lambda: None)
    c = runs[False][0]
    assert rm.chunk_messages(builders, c.time, c.data, c.strobe_time, c.strobe_data) == []


def test_the_daq_clock_goes_on_across_chunks_deferral_restarts_and_parameter_changes():
    cfg = load_config(overrides={"sensors.enabled": True, "sensors.daq_rate_hz": 51200.0})
    sim = Simulator(cfg)
    chunks = [sim.run(1000)]
    deferred = sim.run(999, defer_sensors=True)
    assert deferred.sensor_time is None
    sim.complete_sensors(deferred)
    chunks.append(deferred)
    sim = sim.reconfigured({"load.input_torque": 12.0})
    chunks.append(sim.run(1000))
    sim.restart()
    chunks.append(sim.run(1000))
    t = np.concatenate([c.sensor_time for c in chunks])
    np.testing.assert_allclose(np.diff(t), 1.0 / 51200.0, rtol=1e-9)
    assert t[0] == 0.0 and sim.time - t[-1] < 10 * sim.step  # a few steps behind the chunks' end
    reference = Simulator(cfg)
    a = reference.run(1000)
    b = reference.run(999)
    np.testing.assert_array_equal(np.concatenate([a.sensor_data, b.sensor_data]),
                                  np.concatenate([chunks[0].sensor_data, chunks[1].sensor_data]))


def test_the_lumped_model_has_no_sensor_rows():
    sim = make_simulator(load_config(overrides={"sensors.enabled": True, "model.fidelity": "lumped"}))
    c = sim.run(500)
    assert c.sensor_time is None and sim.complete_sensors(c) is c


# -- topic and recording -------------------------------------------------------------------------------------------
def test_the_sensors_topic_carries_the_sensor_table_and_the_recording_the_daq_settings(tmp_path):
    topics = load_topics()
    spec = topics.one("sensors")
    assert spec.topic == "/gearbox/sensors" and spec.record
    assert spec.column_names == ("time",) + sg.SENSOR_CHANNEL_NAMES
    cfg = load_config(overrides={"sensors.enabled": True})
    meta = recording_metadata(cfg, topics, {}, {}, 20000.0, 0.0)
    sensors = json.loads(meta["sensors"])
    assert sensors["enabled"] and sensors["daq_rate_hz"] == 25600.0
    assert sensors["anti_alias"]["order"] == 9  # the least elliptic order for 0.1 dB to 10.24 kHz, 80 dB from 12.8
    assert sensors["settings"]["sensors.noise_seed"] == 0
    assert [c["name"] for c in json.loads(meta["sensor_channels"])] == list(sg.SENSOR_CHANNEL_NAMES)
    assert json.loads(meta["topics"])["/gearbox/sensors"]["columns"] == list(spec.column_names)


def test_a_sensors_entry_of_the_topic_map_is_checked(tmp_path):
    import yaml

    from gearbox_sim_node.record.topics import DEFAULT_TOPICS_PATH

    raw = yaml.safe_load(DEFAULT_TOPICS_PATH.read_text())
    raw["topics"]["sensors"]["channels"] = ["pinion_tacho", "dte"]
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="topics.sensors.channels: unknown dte; accepted: housing_pinion_drive"):
        load_topics(tmp_path / "t.yaml")
    raw["topics"]["sensors"]["channels"] = ["pinion_tacho", "pinion_shaft_angle"]
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(raw))
    spec = load_topics(tmp_path / "t.yaml").one("sensors")
    builder = rm.BatchedBuilder(spec, sg.SENSOR_CHANNEL_INDEX)
    rows = np.arange(3 * sg.N_SENSOR_CHANNELS, dtype=float).reshape(3, -1)
    builder.add(np.array([0.0, 1.0, 2.0]), rows)
    (msg,) = builder.flush()
    assert msg[0] == "/gearbox/sensors"


def test_a_recording_gives_the_sensor_channels_back_at_the_daq_rate(tmp_path):
    from gearbox_sim_node.analysis.recording import RecordingError, read_signals
    from gearbox_sim_node.ros.session import StreamSession

    sim = Simulator(load_config(overrides={"sensors.enabled": True, "load.speed_rpm": 5000.0}))
    produced = []
    run = sim.run

    def keep(*args, **kw):
        c = run(*args, **kw)
        produced.append(c)
        return c
    sim.run = keep
    session = StreamSession(sim, load_topics(), bag_dir=tmp_path, record_idle=True, compression="none")
    for _ in range(3):
        session.step(overlap=True)
    session.close()
    (path,) = session.files
    for c in produced:
        sim.complete_sensors(c)
    whole = Chunk.concatenate(produced)
    names = ["housing_wheel_free_end_y_accel", "pinion_tacho", "wheel_shaft_angle"]
    t, values = read_signals(path, names)
    n = len(t)
    assert n >= 2 * 1280  # whole messages of 1280 rows; the partial batch is flushed at the end
    np.testing.assert_array_equal(t, whole.sensor_time[:n])
    np.testing.assert_array_equal(values, np.column_stack([whole.sensor(c)[:n] for c in names]))
    t, _ = read_signals(path, "pinion_tacho", 0.01, 0.02)
    assert t[0] == pytest.approx(0.01) and len(t) == 256
    with pytest.raises(RecordingError, match="read pinion_tacho apart from dte"):
        read_signals(path, ["pinion_tacho", "dte"])
    off = StreamSession(Simulator(load_config()), load_topics(), bag_dir=tmp_path / "off", record_idle=True)
    off.step()
    off.close()
    with pytest.raises(RecordingError, match=r"the sensors were off in this recording \(sensors.enabled false\)"):
        read_signals(off.files[0], "pinion_tacho")


def test_an_offline_recording_carries_the_sensor_rows_on_the_recordings_clock(tmp_path):
    from gearbox_sim_node.analysis.recording import read_signals
    from gearbox_sim_node.cli.run import record_point

    out = tmp_path / "point.mcap"
    record_point(load_config(overrides={"sensors.enabled": True}), 3000.0, 50, 100, out)
    t_daq, _ = read_signals(out, ["pinion_tacho"])
    t_out, _ = read_signals(out, ["dte"])
    np.testing.assert_allclose(np.diff(t_daq), 1.0 / 25600.0, rtol=1e-9)
    # the record window's DAQ rows: from a few steps before its first sample (the interpolation's reach) to its end
    assert t_out[0] - 10 / 80000.0 <= t_daq[0] <= t_out[0] + 1.0 / 25600.0
    assert t_out[-1] - 10 / 80000.0 <= t_daq[-1] <= t_out[-1] + 1.0 / 20000.0
