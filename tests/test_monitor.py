"""The condition monitor around its computation: the sensor messages it takes (and those it skips), the health
table and status it builds, the topic map's health entries, the offline twin ``gearbox-analyze condition`` and
``order`` on recordings, and (slow) ``gearbox-sim monitor`` in its own process against the node."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gearbox_sim_node import signals as sg
from gearbox_sim_node.analysis import condition as cm
from gearbox_sim_node.cli import analyze as analyze_cli
from gearbox_sim_node.cli import main as sim_main
from gearbox_sim_node.model.config import ConfigError
from gearbox_sim_node.record.cdr import decode_table, float64_table_cdr
from gearbox_sim_node.record.topics import load_topics
from gearbox_sim_node.ros.monitor import MonitorCore, sensor_topic

TEETH = (23, 57)
FS = 25600.0
TOPICS = load_topics()
SENSORS = TOPICS.one("sensors")


def _refuse(constant):
    raise ValueError(f"not JSON: {constant}")


def sensor_rows(rpm=6000.0, revs=40, seed=0, pulse=0.0):
    """Synthetic DAQ rows in the sensors topic's columns: mesh harmonics, noise, an optional impulse per pinion
    revolution, TTL tachometers and wrapped shaft angles."""
    t = np.arange(int(revs * 60.0 / rpm * FS)) / FS
    a = rpm * math.pi / 30.0 * t
    rng = np.random.default_rng(seed)
    z = TEETH[0]
    acc = np.sin(z * a) + 0.5 * np.sin(2 * z * a) + 0.25 * np.sin(3 * z * a) + rng.normal(scale=0.1, size=len(t))
    acc += pulse * np.exp(-0.5 * (np.mod(a - 1.0, 2 * np.pi) / 0.02) ** 2)
    wheel = a * TEETH[0] / TEETH[1]
    values = {"pinion_tacho": np.where(np.mod(a, 2 * np.pi) < 0.2, 5.0, 0.0),
              "wheel_tacho": np.where(np.mod(wheel, 2 * np.pi) < 0.2, 5.0, 0.0),
              "pinion_shaft_angle": np.mod(a, 2 * np.pi), "wheel_shaft_angle": np.mod(wheel, 2 * np.pi)}
    rows = np.zeros((len(t), 1 + len(SENSORS.channels)))
    rows[:, 0] = t
    for i, name in enumerate(SENSORS.channels):
        rows[:, 1 + i] = values.get(name, acc if name == cm.DEFAULT_CHANNEL else 0.01 * acc)
    return rows


def messages(rows, batch=1280):
    return [float64_table_cdr(rows[i:i + batch], "samples", SENSORS.column_names) for i in range(0, len(rows), batch)]


def test_the_health_topics_are_the_monitors_not_the_nodes():
    health, status = TOPICS.optional("health"), TOPICS.optional("health_status")
    assert health.topic == "/gearbox/health" and health.msg_type == "std_msgs/msg/Float64MultiArray"
    assert status.topic == "/gearbox/health_status" and status.msg_type == "diagnostic_msgs/msg/DiagnosticArray"
    assert health not in TOPICS.published and status not in TOPICS.published and health not in TOPICS.recorded
    assert health.column_names == tuple(c.name for c in sg.HEALTH_COLUMNS) == cm.HEALTH_COLUMNS
    assert sensor_topic(TOPICS, ("pinion_tacho", "wheel_tacho", cm.DEFAULT_CHANNEL)) is SENSORS
    with pytest.raises(ConfigError, match="no sensors topic carries"):
        sensor_topic(TOPICS, ("no_such_channel",))


def test_a_map_without_the_health_entries_still_loads_but_the_monitor_refuses_it(tmp_path):
    import yaml

    from gearbox_sim_node.ros.monitor import run_monitor

    raw = yaml.safe_load(TOPICS.path.read_text())
    del raw["topics"]["health"]
    path = tmp_path / "topics.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert load_topics(path).optional("health") is None
    with pytest.raises(ConfigError, match="no health entry"):
        run_monitor(TEETH, cm.MonitorSettings(), topics_file=path, duration_s=0.1)
    raw["topics"]["health2"] = dict(raw["topics"]["health_status"], topic="gearbox/other")
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="2 entries of kind health_status; accepted: at most one"):
        load_topics(path)


def test_the_core_takes_sensor_messages_as_the_offline_table_does():
    rows = sensor_rows()
    core = MonitorCore(TEETH, cm.MonitorSettings())
    got = [r for m in messages(rows) if (r := core.take(m)) is not None]
    live = np.concatenate(got)
    cols = {c: rows[:, 1 + SENSORS.channels.index(c)] for c in core.channels}
    offline = cm.condition_table(rows[:, 0], cols, TEETH)
    for shaft in cm.SHAFTS:
        mine = live[live[:, 1] == cm.SHAFT_CODES[shaft]]
        assert len(mine) and np.allclose(mine, offline[shaft])
    assert core.rows == {s: len(offline[s]) for s in cm.SHAFTS}
    # the health table message round-trips with its declared columns
    names, table = decode_table(float64_table_cdr(live, "revolutions", cm.HEALTH_COLUMNS))
    assert names == list(cm.HEALTH_COLUMNS) and np.array_equal(table, live)
    # the status: one entry per shaft, learned (40 revolutions > 20), every value a finite number
    entries = core.status_entries()
    assert [e["name"] for e in entries] == ["gearbox_monitor: pinion", "gearbox_monitor: wheel"]
    pinion = entries[0]
    assert pinion["level"] in ("ok", "warn", "error") and "fm4_warn" in pinion["values"]
    assert all(math.isfinite(float(v)) for e in entries for v in e["values"].values())


def test_a_crack_like_impulse_raises_the_status_beyond_the_baseline():
    healthy = sensor_rows(revs=40, seed=1)
    core = MonitorCore(TEETH, cm.MonitorSettings(baseline_revolutions=20))
    for m in messages(healthy):
        core.take(m)
    # healthy noise may cross a 3-sigma warning on some indicator now and then, never the 6-sigma error
    assert core.status_entries()[0]["level"] in ("ok", "warn") and not core.monitor.health["pinion"].learning
    faulty = sensor_rows(revs=12, seed=2, pulse=2.0)
    faulty[:, 0] += healthy[-1, 0] + 1.0 / FS  # continues in time
    for m in messages(faulty):
        core.take(m)
    entry = core.status_entries()[0]
    assert entry["level"] == "error" and "fm4" in entry["message"]


def test_bad_messages_are_skipped_and_a_time_jump_restarts_the_tracking():
    rows = sensor_rows(revs=20)
    core = MonitorCore(TEETH, cm.MonitorSettings())
    assert core.take(b"\x00\x01\x00\x00garbage") is None and core.skipped_messages == 1
    assert "skipped a sensor message" in core.last_warning
    other = float64_table_cdr(rows[:10, :3], "samples", ["time", *SENSORS.channels[:2]])
    assert core.take(other) is None and core.skipped_messages == 2
    msgs = messages(rows)
    for m in msgs[:5]:
        core.take(m)
    for m in msgs[:5]:  # the node was reset: time starts again
        core.take(m)
    assert core.restarts == 1


# ------------------------------------------------------------------------------------------ the offline twin


@pytest.fixture(scope="module")
def sensor_recording(tmp_path_factory):
    """An offline recording with the sensors on: 3000 r/min, 30 pinion revolutions recorded."""
    out = tmp_path_factory.mktemp("condition") / "r3000.mcap"
    assert sim_main(["run", "--set", "sensors.enabled=true", "--speed-rpm", "3000", "--settle-periods", "50",
                     "--mesh-periods", "690", "--out", str(out)]) == 0
    return out


def test_analyze_condition_json_is_strict_and_has_the_indicators(capsys, sensor_recording):
    assert analyze_cli.main(["condition", str(sensor_recording), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out, parse_constant=_refuse)
    pinion = summary["shafts"]["pinion"]["revolutions"]
    assert len(pinion) >= 20 and summary["baseline"] is not None
    assert {"rms", "kurtosis", "fm0", "fm4", "na4", "sideband_1", "time", "revolution", "level"} <= set(pinion[0])
    assert all(r["rms"] > 0 and r["kurtosis"] > 1 for r in pinion)  # an accelerometer signal, not zeros
    # consecutive revolutions, one pinion period apart
    times = np.array([r["time"] for r in pinion])
    assert np.allclose(np.diff(times), 60.0 / 3000.0, rtol=0.01)
    assert summary["shafts"]["wheel"]["teeth"] == 57
    assert analyze_cli.main(["condition", str(sensor_recording)]) == 0
    assert "revolutions indicated" in capsys.readouterr().out


def test_analyze_condition_refuses_what_it_cannot_use(capsys, sensor_recording, tmp_path):
    assert analyze_cli.main(["condition", str(sensor_recording), "--tsa-revolutions", "0"]) == 2
    assert "tsa_revolutions" in capsys.readouterr().err
    assert analyze_cli.main(["condition", str(sensor_recording), "--points-per-rev", "100"]) == 2
    assert "PINION,WHEEL" in capsys.readouterr().err
    plain = tmp_path / "plain.mcap"
    assert sim_main(["run", "--speed-rpm", "3000", "--settle-periods", "0", "--mesh-periods", "50",
                     "--out", str(plain)]) == 0
    capsys.readouterr()
    assert analyze_cli.main(["condition", str(plain), "--json"]) == 2
    err = capsys.readouterr().err
    assert "plain.mcap" in err and "sensors were off" in err and "Traceback" not in err


def test_condition_of_a_lumped_recording_with_sensors_enabled_names_the_lumped_model(capsys, tmp_path):
    """Before: the run said nothing, and condition "the sensors were off (sensors.enabled false)" for a run that
    had set them true."""
    lumped = tmp_path / "lumped.mcap"
    assert sim_main(["run", "--set", "model.fidelity=lumped", "--set", "sensors.enabled=true", "--speed-rpm", "3000",
                     "--settle-periods", "0", "--mesh-periods", "50", "--out", str(lumped)]) == 0
    assert "warning: sensors.enabled is true but model.fidelity is lumped" in capsys.readouterr().err  # was silent
    assert analyze_cli.main(["condition", str(lumped), "--json"]) == 2
    err = capsys.readouterr().err
    assert "lumped model" in err and "model.fidelity fe" in err and "sensors were off" not in err


def test_condition_at_a_daq_rate_below_the_mesh_frequency_warns_that_the_mesh_was_filtered_out(capsys, tmp_path):
    """Before: at sensors.daq_rate_hz 1000 (anti-alias passband 400 Hz) the 1533 Hz mesh of 4000 r/min is filtered
    out, and condition printed FM0/FM4/NA4 of what is left without a word."""
    rec = tmp_path / "daq1k.mcap"
    assert sim_main(["run", "--set", "sensors.enabled=true", "--set", "sensors.daq_rate_hz=1000", "--set",
                     "sensors.tacho_pulse_width_deg=90", "--speed-rpm", "4000", "--settle-periods", "0",
                     "--mesh-periods", "300", "--out", str(rec)]) == 0
    capsys.readouterr()
    assert analyze_cli.main(["condition", str(rec), "--json"]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out, parse_constant=_refuse)
    assert "warning:" in captured.err and "mesh frequency 1533.33 Hz" in captured.err
    assert "passband edge 400 Hz" in captured.err and "Traceback" not in captured.err


def test_analyze_order_map_of_a_stepped_run_up(capsys, tmp_path):
    rec = tmp_path / "steps.mcap"
    assert sim_main(["sweep", "--set", "sensors.enabled=true", "--start", "2000", "--stop", "6000", "--steps", "5",
                     "--settle-periods", "20", "--record-periods", "100", "--workers", "1", "--no-progress",
                     "--out", str(rec)]) == 0
    capsys.readouterr()
    png = tmp_path / "order.png"
    assert analyze_cli.main(["order", str(rec), "--out", str(png), "--json"]) == 0
    s = json.loads(capsys.readouterr().out, parse_constant=_refuse)
    assert png.stat().st_size > 10000 and s["mesh_order"] == 23
    lo, hi = s["speed_range_rpm"]
    assert lo == pytest.approx(2000, rel=0.01) and hi == pytest.approx(6000, rel=0.01)


@pytest.mark.parametrize("out, fragment", [("map.mcap", "no figure format .mcap"), ("map", "no figure format (none)"),
                                           ("folder", "a folder")])
def test_order_out_that_is_no_figure_file_is_refused_before_reading(capsys, tmp_path, out, fragment):
    """Before: a foreign suffix was matplotlib's ValueError traceback (exit 1); a folder or a bare name wrote
    OUT.png while the summary named OUT. The recording is not even opened (it does not exist here)."""
    (tmp_path / "folder").mkdir()
    assert analyze_cli.main(["order", str(tmp_path / "none.mcap"), "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and ".png" in err and "Traceback" not in err and err.count("\n") == 1
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("max_order", ["-1", "0", "nan", "inf", "1e300", "257"])
def test_order_max_order_out_of_range_is_refused(capsys, tmp_path, max_order):
    """Before: -1 and nan a ValueError traceback, inf another, 1e300 drew 1e298 arrows until the kernel killed it
    for memory. The range is checked before the recording is read (it does not exist here)."""
    assert analyze_cli.main(["order", str(tmp_path / "none.mcap"), "--out", str(tmp_path / "map.png"),
                             "--max-order", max_order]) == 2
    err = capsys.readouterr().err
    assert "--max-order" in err and "accepted: (0, 256]" in err and "Traceback" not in err


def test_order_map_out_through_a_file_is_a_recording_error_not_a_traceback(tmp_path):
    from gearbox_sim_node.analysis.condition_report import draw_order_map
    from gearbox_sim_node.analysis.recording import RecordingError

    (tmp_path / "file").write_text("x")
    orders = np.arange(64) / 2.0
    with pytest.raises(RecordingError, match="cannot write the figure"):
        draw_order_map(tmp_path / "file" / "map.png", np.array([1000.0, 2000.0]), orders, np.ones((2, 64)), 23,
                       "pinion", cm.DEFAULT_CHANNEL)


# ------------------------------------------------------------------------------------------ against the node


def test_the_live_benchs_hunting_cycle_repeats_without_a_seam_the_monitor_sees():
    """bench --monitor streams one simulated hunting period over and over: the shafts' revolutions must run on
    across the seam as they do within the cycle (every revolution's speed within a DAQ sample of the nominal),
    and the revolution tracking must never restart."""
    from gearbox_sim_node.cli.bench_monitor import hunting_cycle_rows
    from gearbox_sim_node.model.config import load_config

    speed = 8000.0
    cycle, daq_hz = hunting_cycle_rows(load_config(), speed)
    pinion_revolutions = TEETH[1] // math.gcd(*TEETH)
    assert len(cycle) == round(pinion_revolutions * 60.0 / speed * daq_hz)
    index = np.arange(3 * len(cycle))
    rows = cycle[index % len(cycle)]
    rows[:, 0] = cycle[0, 0] + index / daq_hz
    core = MonitorCore(TEETH, cm.MonitorSettings())
    for m in messages(rows, SENSORS.batch_samples):
        core.take(m)
    assert core.restarts == 0 and core.skipped_messages == 0
    table = cm.condition_table(rows[:, 0], {c: rows[:, 1 + SENSORS.channels.index(c)]
                                            for c in core.channels}, TEETH)
    one_sample = speed / 60.0 / daq_hz  # a revolution's period to within one sample, relative
    for shaft, nominal in (("pinion", speed), ("wheel", speed * TEETH[0] / TEETH[1])):
        rpm = table[shaft][:, cm.HEALTH_COLUMNS.index("shaft_speed_rpm")]
        assert len(rpm) > 2 * pinion_revolutions * (1.0 if shaft == "pinion" else TEETH[0] / TEETH[1]) - 10
        assert np.allclose(rpm, nominal, rtol=1.01 * one_sample), shaft
    assert core.rows["pinion"] == len(table["pinion"])  # the live core and the offline table: the same rows


@pytest.mark.slow  # a node process and a monitor process
def test_the_monitor_in_its_own_process_publishes_health_rows_from_the_node(tmp_path):
    from rosprobe import NodeProcess, RosProbe, fresh_domain, node_env
    from std_msgs.msg import Float64MultiArray

    domain = fresh_domain()
    node = NodeProcess(tmp_path / "node", {"real_time_factor": 1.0, "sensors.enabled": "true",
                                           "load.speed_rpm": 6000.0}, domain_id=domain)
    probe = RosProbe({"/gearbox/health": Float64MultiArray, SENSORS.topic: Float64MultiArray}, domain_id=domain)
    monitor = None
    try:
        # the node's first sensor rows first (on a fresh clone the kernel compiles), then the monitor
        probe.wait_for(lambda: probe.count(SENSORS.topic) >= 1, 240.0, "the node's first sensor message")
        monitor = subprocess.Popen([sys.executable, "-m", "gearbox_sim_node.cli", "monitor", "--duration", "12",
                                    "--baseline-revolutions", "10", "--json"], env=node_env(domain),
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        probe.wait_for(lambda: probe.count("/gearbox/health") >= 3, 60.0, "health rows from the monitor")
        out, err = monitor.communicate(timeout=60)
    except AssertionError:
        print(node.log())
        raise
    finally:
        if monitor is not None and monitor.poll() is None:
            monitor.kill()
        probe.close()
        node.stop()
    assert monitor.returncode == 0, err
    summary = json.loads(out, parse_constant=_refuse)
    assert summary["health_rows"]["pinion"] > 0 and summary["skipped_messages"] == 0
    names, table = decode_table(probe.raw("/gearbox/health")[0])
    assert names == list(cm.HEALTH_COLUMNS) and np.all(np.isfinite(table))
    assert np.allclose(table[table[:, 1] == 0, 3], 6000.0, rtol=0.01)


@pytest.mark.slow  # a monitor process (no node)
def test_the_monitor_in_a_namespace_where_no_node_runs_says_so():
    """Before: four seconds of silence and "0 sensor messages", nothing saying that no node publishes there."""
    from rosprobe import fresh_domain, node_env

    done = subprocess.run([sys.executable, "-m", "gearbox_sim_node.cli", "monitor", "--namespace", "/nobody_here",
                           "--duration", "4"], env=node_env(fresh_domain()), capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "no node publishes /nobody_here/gearbox/sensors" in done.stderr and "Traceback" not in done.stderr
    assert "nothing heard on /nobody_here/gearbox/sensors" in done.stdout
