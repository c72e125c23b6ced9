"""The ROS 2 node, headless: started as a subprocess, watched from this process over loopback DDS.

One node (``live``, default config, real_time_factor 4) serves the streaming, command, parameter and replay
tests in file order; the clock-pacing, signal, start-up-error and blow-up tests start nodes of their own.
"""

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from rosprobe import NodeProcess, RosProbe, fresh_domain, node_env, running_node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from gearbox_sim_node import signals as sg
from gearbox_sim_node.analysis.recording import read_recording
from gearbox_sim_node.model.config import load_config
from gearbox_sim_node.record import BagReader, type_hash
from gearbox_sim_node.record.cdr import table_from_message
from gearbox_sim_node.record.topics import load_topics
from gearbox_sim_node.ros.messages import status_values
from presets import PAPER_100NM

pytestmark = pytest.mark.slow  # every test here starts the node in a subprocess

TOPICS = load_topics()
FS = 20000.0  # the default config's sample rate
DT = 1.0 / FS
MSG = {"std_msgs/msg/Float64MultiArray": Float64MultiArray, "sensor_msgs/msg/JointState": JointState,
       "geometry_msgs/msg/WrenchStamped": WrenchStamped, "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
       "std_msgs/msg/String": String, "rosgraph_msgs/msg/Clock": Clock}
T = {s.key: s.topic for s in TOPICS.specs}
EVENTS = T["events"]


def published_topics():
    return {s.topic: MSG[s.msg_type] for s in TOPICS.published}


def events(probe):
    return [json.loads(m.data) for m in probe.decoded(EVENTS)]


def wait_event(probe, name, timeout=60.0, after=0, **match):
    """The first event ``name`` (with fields ``match``) beyond the first ``after`` events."""
    found = []

    def pred():
        found[:] = [e for e in events(probe)[after:] if e["event"] == name and
                    all(e.get(k) == v for k, v in match.items())]
        return bool(found)
    probe.wait_for(pred, timeout, f"event {name} {match}")
    return found[0]


def batched_times(probe, topic):
    return np.concatenate([table_from_message(m)[1][:, 0] for m in probe.decoded(topic)])


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with running_node(tmp_path_factory.mktemp("live"), {"real_time_factor": 4.0, "sensors.enabled": True},
                      published_topics(),
                      lambda probe: all(probe.count(t) >= (1 if t == EVENTS else 2) for t in probe.types),
                      "messages on every topic", transient_local=(EVENTS,)) as (node, probe):
        yield node, probe


def test_every_declared_topic_is_received(live):
    node, probe = live
    for spec in TOPICS.published:
        assert probe.count(spec.topic) >= 1, spec.topic
    started = events(probe)[0]
    assert started["event"] == "node_started" and started["case"] == "coupled"


def test_batched_topics_name_their_columns_and_are_contiguous(live):
    node, probe = live
    for spec in TOPICS.of_kind("batched"):
        msgs = probe.decoded(spec.topic)
        for m in msgs:
            names, table = table_from_message(m)
            assert names == ["time", *sg.GROUPS[spec.key]]
            assert table.shape == (spec.batch_samples, 1 + len(sg.GROUPS[spec.key]))
            assert np.all(np.isfinite(table))
        t = batched_times(probe, spec.topic)
        steps = np.round(np.diff(t) / DT, 6)
        assert np.all(steps == 1.0), f"{spec.topic}: gap or overlap at {t[1:][steps != 1.0][:3]}"
    # the sensor channels: contiguous rows at the DAQ rate, named with their units
    daq_dt = 1.0 / load_config()["sensors"]["daq_rate_hz"]
    spec = TOPICS.one("sensors")
    for m in probe.decoded(spec.topic):
        names, table = table_from_message(m)
        assert names == ["time", *sg.SENSOR_CHANNEL_NAMES] and table.shape == (spec.batch_samples, len(names))
        assert np.all(np.isfinite(table)) and set(np.unique(table[:, 1 + sg.COL_PINION_TACHO])) <= {0.0, 5.0}
    t = batched_times(probe, spec.topic)
    assert np.all(np.round(np.diff(t) / daq_dt, 6) == 1.0)  # the first messages may beat discovery
    assert "housing_pinion_drive_end_x_accel[m/s^2]" in probe.decoded(spec.topic)[0].layout.dim[1].label
    # the labels carry the units declared in signals.py
    label = probe.decoded(T["mesh"])[0].layout.dim[1].label
    assert "mesh_force[N]" in label and "mesh_stiffness[N/m]" in label and label.startswith("time[s],")


def test_clock_advances_by_the_simulated_time(live):
    node, probe = live
    clocks = np.array([c.clock.sec + c.clock.nanosec * 1e-9 for c in probe.decoded("/clock")])
    assert np.all(np.diff(clocks) > 0)
    t = batched_times(probe, T["torsional"])
    inside = (clocks > t[0]) & (clocks <= t[-1])
    c = clocks[inside]
    # between two clock ticks, exactly (tick difference) / dt samples were published
    k, kc = np.round(t / DT).astype(np.int64), np.round(c / DT).astype(np.int64)  # sample indices
    counts = np.diff(np.searchsorted(k, kc))
    assert np.array_equal(counts, np.diff(kc))
    assert np.allclose(c / DT, kc, atol=1e-6)  # the clock sits on the sample grid
    assert len(c) >= 5


def test_decimated_and_strobe_topics(live):
    node, probe = live
    for key in ("joint_states", "mesh_wrench"):
        stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in probe.decoded(T[key])])
        d = TOPICS.specs[[s.key for s in TOPICS.specs].index(key)].decimation
        assert np.allclose(np.diff(stamps), d * DT, atol=1e-9)
        assert np.allclose(np.round(stamps / (d * DT)), stamps / (d * DT), atol=1e-6)  # on the decimation grid
    js = probe.decoded(T["joint_states"])[-1]
    assert list(js.name) == ["pinion", "wheel"]
    assert js.velocity[0] == pytest.approx(2 * math.pi * 4000 / 60)
    names, strobes = table_from_message(probe.decoded(T["poincare"])[-1])
    assert names == ["time", *sg.CHANNEL_NAMES]
    f_mesh = 23 * 4000 / 60
    assert np.allclose(np.diff(strobes[:, 0]), 1 / f_mesh, rtol=1e-6)
    assert np.all(strobes[:, 1 + sg.COL_SPEED] == 4000.0)


def test_status_reports_rate_speed_and_fractions(live):
    node, probe = live
    probe.wait_for(lambda: probe.count(T["status"]) >= 3, 10, "three status messages")
    st = status_values(probe.decoded(T["status"])[-1])
    sim = st["gearbox_sim_node: simulation"]
    assert sim["_level"] == 0
    assert float(sim["speed_rpm"]) == 4000.0
    # one window can run above the target while the loop makes up for a stall of the (shared) machine,
    # so the pace is judged over the windows since the node settled
    rates = [float(status_values(m)["gearbox_sim_node: simulation"]["achieved_real_time_factor"])
             for m in probe.decoded(T["status"])[1:]]
    assert np.mean(rates) == pytest.approx(4.0, rel=0.25), rates
    for key in ("separation_fraction", "bearing_clearance_fraction", "sweep_progress"):
        assert 0.0 <= float(sim[key]) <= 1.0
    assert "gearbox_sim_node: commands" in st


def test_speed_command_ramps_to_the_target_and_records_it(live):
    node, probe = live
    n0 = len(events(probe))
    probe.publish(T["speed_command"], Float64(data=5000.0))
    start = wait_event(probe, "runup_start", after=n0)
    reached = wait_event(probe, "target_reached", after=n0)
    end = wait_event(probe, "runup_end", after=n0)
    assert start["from_rpm"] == 4000.0 and start["to_rpm"] == 5000.0
    rate = start["ramp_rate_rpm_per_s"]
    assert reached["time"] - start["time"] == pytest.approx(1000.0 / rate, abs=2 * DT)
    probe.wait_for(lambda: batched_times(probe, T["operating"])[-1] > end["time"], 20, "data past the run-up")
    rows = np.concatenate([table_from_message(m)[1] for m in probe.decoded(T["operating"])])
    t, speed = rows[:, 0], rows[:, 1 + sg.GROUPS["operating"].index("speed_rpm")]
    ramp = (t >= start["time"]) & (t <= reached["time"])
    expected = 4000.0 + rate * (t[ramp] - start["time"])
    assert np.max(np.abs(speed[ramp] - expected)) <= rate * DT * 1.01  # the straight line, within a sample
    assert np.all(speed[(t >= reached["time"]) & (t < end["time"])] == 5000.0)
    files = [p for p in node.bags() if "runup_4000_to_5000rpm" in p.name]
    assert len(files) == 1
    assert not BagReader(files[0]).truncated  # closed before the runup_end marker went out
    rec = read_recording(files[0])
    assert [e["event"] for e in rec.events] == ["runup_start", "target_reached", "runup_end"]
    live_runup = files[0]
    node.runup_file = live_runup


def test_sweep_command_writes_one_rosbag2_layout_file(live):
    node, probe = live
    n0 = len(events(probe))
    before = set(node.bags())
    probe.publish(T["sweep_command"], Float64MultiArray(data=[5000.0, 5400.0, 200.0, 20.0, 15.0]))
    wait_event(probe, "sweep_end", after=n0, timeout=120)
    new = sorted(set(node.bags()) - before)
    assert len(new) == 1 and "sweep_5000_to_5400rpm" in new[0].name
    path = new[0]
    assert not BagReader(path).truncated
    # rosbag2 layout, checked with mcap's own reader and mcap_ros2's decoder
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] in ("reliable", "best_effort")
            assert ch.metadata["topic_type_hash"] == type_hash(schema.name)
        n = 0
        for _, channel, message, decoded in reader.iter_decoded_messages():
            n += 1
        assert n == sum(summary.statistics.channel_message_counts.values())
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["gearbox_sim_node"]["case"] == "coupled"
    assert yaml.safe_load(meta["gearbox_sim_node"]["config"])["mesh"]["half_backlash"] == 6e-6
    assert "serialized_metadata" in meta["rosbag2"]
    rec = read_recording(path)
    steps = rec.sweep_steps()
    assert [s.speed_rpm for s in steps] == [5000.0, 5200.0, 5400.0]
    assert [len(s.strobe_time) for s in steps] == [15, 15, 15]
    ends = [e for e in rec.events if e["event"] == "record_end"]
    assert [e["strobes"] for e in ends] == [15, 15, 15]
    assert [e["event"] for e in rec.events].count("step_start") == 3


BAD_COMMANDS = [
    (T["speed_command"], Float64(data=float("nan")), "not a finite number"),
    (T["speed_command"], Float64(data=-5.0), "accepted: [0, 10000]"),
    (T["speed_command"], Float64(data=12000.0), "accepted: [0, 10000]"),
    (T["sweep_command"], Float64MultiArray(data=[1000.0, 2000.0, 0.0, 10.0, 10.0]), "got 0"),
    (T["sweep_command"], Float64MultiArray(data=[1000.0, 2000.0, -100.0, 10.0, 10.0]), "sign of stop - start"),
    (T["sweep_command"], Float64MultiArray(data=[1000.0, 2000.0, 100.0, 10.0]), "exactly 5"),
    (T["sweep_command"], Float64MultiArray(data=[1000.0, 20000.0, 100.0, 10.0, 10.0]), "stop_rpm"),
]


def test_bad_commands_are_rejected_and_the_node_keeps_publishing(live):
    node, probe = live
    n_start = len(events(probe))
    for topic, msg, fragment in BAD_COMMANDS:
        n0 = len(events(probe))
        probe.publish(topic, msg)
        e = wait_event(probe, "command_rejected", after=n0, timeout=20)
        assert fragment in e["reason"], (e, fragment)
    probe.wait_for(lambda: any(
        status_values(s).get("gearbox_sim_node: commands", {}).get("_level") == 1 and
        fragment in status_values(s)["gearbox_sim_node: commands"]["last_rejection"]
        for s in probe.decoded(T["status"])[-3:]), 10, "a WARN status entry naming the rejection")
    assert "command rejected" in node.log()
    c0 = probe.count("/clock")
    probe.wait_for(lambda: probe.count("/clock") > c0 + 5, 10, "the clock still advancing")
    assert not [e for e in events(probe)[n_start:] if e["event"] in ("runup_start", "sweep_start")]


def test_bad_parameters_are_rejected_with_the_reason_and_good_ones_apply(live):
    node, probe = live
    cases = {  # the descriptor's range and type are checked by rclpy, the rest by the node, each with a reason
        "real_time_factor": (-1.0, "out of range Min: 0.0, Max: 1000.0"),
        "mesh.half_backlash": (0.5, "out of range Min: 0.0, Max: 0.001"),
        "model.case": ("sideways", "accepted: one of tooth_only, uncoupled, coupled"),
        "load.input_torque": ("much", "Wrong parameter type"),
        "ramp_rate_rpm_per_s": (0.0, "accepted: float in (0, 1e+06]"),
        "shafts.elements": (10, "read-only"),
        "no.such_parameter": (1.0, "undeclared"),
    }
    for name, (value, fragment) in cases.items():
        (result,) = probe.set_parameters("gearbox_sim_node", {name: value})
        assert not result.successful, name
        assert fragment in result.reason, (name, result.reason)
    (result,) = probe.set_parameters("gearbox_sim_node", {"load.input_torque": 90.0})  # still a double
    assert result.successful, result.reason
    n0 = len(events(probe))
    (result,) = probe.set_parameters("gearbox_sim_node", {"mesh.stiffness_scale": 1.2})
    assert result.successful, result.reason
    e = wait_event(probe, "parameter_changed", after=n0, timeout=20)
    assert e["name"] == "mesh.stiffness_scale" and e["value"] == 1.2
    (result,) = probe.set_parameters("gearbox_sim_node", {"model.case": "uncoupled"})
    assert result.successful, result.reason
    probe.wait_for(lambda: status_values(probe.decoded(T["status"])[-1])["gearbox_sim_node: simulation"]["case"]
                   == "uncoupled", 10, "the status to show the new case")
    c0 = probe.count(T["torsional"])
    probe.wait_for(lambda: probe.count(T["torsional"]) > c0 + 5, 20, "data after the changes")
    t = batched_times(probe, T["torsional"])
    assert np.all(np.round(np.diff(t) / DT, 6) == 1.0)  # no gap or overlap across the rebuilds


def test_a_command_during_a_sweep_supersedes_it(live):
    node, probe = live
    n0 = len(events(probe))
    before = set(node.bags())
    probe.publish(T["sweep_command"], Float64MultiArray(data=[3000.0, 9000.0, 100.0, 300.0, 100.0]))
    wait_event(probe, "record_end", after=n0, timeout=60)
    probe.publish(T["speed_command"], Float64(data=4000.0))
    aborted = wait_event(probe, "aborted", after=n0, timeout=30)
    assert "superseded" in aborted["reason"]
    wait_event(probe, "runup_start", after=n0, timeout=30)
    sweep_file = [p for p in sorted(set(node.bags()) - before) if "sweep" in p.name][0]
    rec = read_recording(sweep_file)
    assert rec.events[-1]["event"] == "aborted"
    assert len(rec.sweep_steps()) >= 1


def test_replay_republishes_the_same_bytes(live, tmp_path):
    node, probe = live
    path = node.runup_file
    reader = BagReader(path)
    recorded = {}
    for topic, _, data in reader.messages():
        recorded.setdefault(topic, []).append(data)
    # a domain of its own, so the live node's messages do not mix in
    domain = fresh_domain()
    types = {name: MSG[info.msg_type] for name, info in reader.topics.items()} | {"/clock": Clock}
    watcher = RosProbe(types, transient_local=(EVENTS,), domain_id=domain)
    try:
        env = node_env() | {"ROS_DOMAIN_ID": str(domain)}
        out = subprocess.run([sys.executable, "-m", "gearbox_sim_node.cli", "replay", str(path), "--rate", "2",
                              "--wait-subscribers", "1"], env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        log_times = sorted({t for _, t, _ in reader.messages()})
        expected = {t: len(v) for t, v in recorded.items()} | {"/clock": len(log_times)}
        try:
            watcher.wait_for(lambda: all(watcher.count(t) >= n for t, n in expected.items()), 20,
                             "every replayed message")
        except AssertionError as e:
            short = {t: f"{watcher.count(t)}/{n}" for t, n in expected.items() if watcher.count(t) < n}
            raise AssertionError(f"{e}; received/recorded where short: {short}; replay said: {out.stdout}") from None
        for topic, msgs in recorded.items():
            # DDS delivers the CDR payload padded with zeros to a multiple of 4 bytes; nothing else may differ
            assert watcher.raw(topic) == [m + b"\0" * (-len(m) % 4) for m in msgs], topic
        clocks = [c.clock.sec * 10**9 + c.clock.nanosec for c in watcher.decoded("/clock")]
        assert clocks == log_times
    finally:
        watcher.close()


def test_node_and_offline_recordings_give_the_same_poincare_points(live, tmp_path):
    """The same operating point swept by the node and offline: the same analysis reads both, and the settled
    Poincare points agree (the node arrives from a ramp, the offline sweep from the static equilibrium)."""
    from gearbox_sim_node.studies.sweep import make_spec, run_sweep

    node, probe = live
    n0 = len(events(probe))
    before = set(node.bags())
    probe.publish(T["sweep_command"], Float64MultiArray(data=[3000.0, 3000.0, 100.0, 300.0, 40.0]))
    wait_event(probe, "sweep_end", after=n0, timeout=120)
    (path,) = [p for p in sorted(set(node.bags()) - before) if "sweep" in p.name]
    from_node = read_recording(path)
    cfg = from_node.config  # the live node's parameters (changed by the tests above) travel in the file
    offline = tmp_path / "offline.mcap"
    run_sweep(cfg, make_spec(cfg, "speed_rpm", [3000.0], None, 300, 40), offline, workers=1, progress=False)
    from_file = read_recording(offline)
    (a,), (b,) = from_node.sweep_steps(), from_file.sweep_steps()
    assert a.speed_rpm == b.speed_rpm == 3000.0 and len(a.strobe_time) == len(b.strobe_time) == 40
    assert from_node.strobe_columns == from_file.strobe_columns
    dte = from_node.strobe_columns.index("dte")
    pa, pb = a.strobes[:, dte], b.strobes[:, dte]
    scale = np.ptp(np.concatenate([table_from_message(m)[1][:, 3] for m in probe.decoded(T["torsional"])[-20:]]))
    assert abs(pa.mean() - pb.mean()) < 1e-3 * scale
    assert np.ptp(pa) < 1e-3 * scale and np.ptp(pb) < 1e-3 * scale  # both settled on the same period-1 point
    from gearbox_sim_node.analysis.sweep_analysis import classify_sweep

    ca, cb = classify_sweep(from_node), classify_sweep(from_file)
    assert ca["steps"][0]["motion"] == cb["steps"][0]["motion"] == "period-1"


def test_clock_tracks_the_wall_clock_at_real_time_factor_one(tmp_path):
    domain = fresh_domain()
    node = NodeProcess(tmp_path, {"real_time_factor": 1.0}, domain_id=domain)
    probe = RosProbe({"/clock": Clock}, domain_id=domain)
    try:
        probe.wait_for(lambda: probe.count("/clock") >= 10, 60, "the clock")
        time.sleep(4.0)
        with probe._lock:
            rows = list(probe.received["/clock"])
        wall = np.array([w for w, _ in rows])
        sim = np.array([(lambda c: c.clock.sec + c.clock.nanosec * 1e-9)(deserialize_message(d, Clock))
                        for _, d in rows])
        keep = wall >= wall[0] + 0.5  # after start-up
        wall, sim = wall[keep], sim[keep]
        slope = np.polyfit(wall, sim, 1)[0]
        assert slope == pytest.approx(1.0, abs=0.02)
        drift = (sim - sim[0]) - (wall - wall[0])
        # stated tolerance: one chunk (0.05 s) plus 0.1 s of scheduling and delivery jitter
        assert np.max(np.abs(drift)) < 0.15
        assert wall[-1] - wall[0] > 3.0
    finally:
        probe.close()
        node.stop()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_a_sweep_leaves_a_complete_readable_file(tmp_path, sig):
    domain = fresh_domain()
    node = NodeProcess(tmp_path, {"real_time_factor": 0.0}, domain_id=domain)
    probe = RosProbe({EVENTS: String}, transient_local=(EVENTS,), domain_id=domain)
    try:
        probe.publish(T["sweep_command"], Float64MultiArray(data=[1000.0, 9000.0, 100.0, 300.0, 100.0]))
        probe.wait_for(lambda: sum(e["event"] == "record_end" for e in events(probe)) >= 3, 60, "three steps")
        last_seen = max(e["time"] for e in events(probe))
        node.signal(sig)
        assert node.wait(30) == 0
        (path,) = node.bags()
        reader = BagReader(path)
        assert not reader.truncated
        times = []
        for topic, _, data in reader.messages([T["torsional"]]):
            times.append(table_from_message(deserialize_message(data, Float64MultiArray))[1][:, 0])
        t = np.concatenate(times)
        assert np.all(np.round(np.diff(t) / DT, 6) == 1.0)
        assert t[-1] >= last_seen
        rec = read_recording(path)
        assert rec.events[0]["event"] == "sweep_start"
        assert rec.events[-1]["event"] == "aborted" and "signal" in rec.events[-1]["reason"]
        assert len(rec.sweep_steps()) >= 3
        assert all(len(s.strobe_time) == 100 for s in rec.sweep_steps())
    finally:
        probe.close()
        node.stop()


def test_a_killed_node_leaves_a_readable_file_up_to_its_last_written_chunk(tmp_path):
    domain = fresh_domain()
    node = NodeProcess(tmp_path, {"real_time_factor": 0.0}, domain_id=domain)
    probe = RosProbe({EVENTS: String}, transient_local=(EVENTS,), domain_id=domain)
    try:
        probe.publish(T["sweep_command"], Float64MultiArray(data=[1000.0, 9000.0, 100.0, 300.0, 100.0]))
        probe.wait_for(lambda: sum(e["event"] == "record_end" for e in events(probe)) >= 2, 60, "two steps")
        node.signal(signal.SIGKILL)  # no chance to finalise
        node.wait(10)
        (path,) = node.bags()
        reader = BagReader(path)
        assert reader.truncated
        t = np.concatenate([table_from_message(deserialize_message(d, Float64MultiArray))[1][:, 0]
                            for _, _, d in reader.messages([T["torsional"]])])
        assert np.all(np.round(np.diff(t) / DT, 6) == 1.0)  # what is there is complete and in order
        # at most the open MCAP chunk (768 KiB of all topics, well under a second of simulated time) is lost
        assert t[-1] > min(e["time"] for e in events(probe) if e["event"] == "record_end")
        assert reader.metadata["gearbox_sim_node"]["case"] == "coupled"
    finally:
        probe.close()
        node.stop()


@pytest.mark.parametrize("params, fragment", [
    ({"mesh.half_backlash": 1.0}, "mesh.half_backlash"),
    ({"real_time_factor": -2.0}, "real_time_factor"),
    ({"model.case": "sideways"}, "model.case"),
    ({"topics_file": "/no/such/topics.yaml"}, "topics file not found"),
    ({"shafts.elements": 7}, "shafts.elements"),
    ({"kernel_cpu": 4000}, "kernel_cpu"),
])
def test_a_bad_start_up_parameter_exits_with_a_clear_error(tmp_path, params, fragment):
    node = NodeProcess(tmp_path, params, domain_id=fresh_domain())
    assert node.wait(60) == 2
    log = node.log()
    assert fragment in log, log
    assert "accepted" in log or "not found" in log, log


def test_params_file_and_model_overrides_reach_the_recording(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"gearbox_sim_node": {"ros__parameters": {
        "model.case": "uncoupled", "mesh.half_backlash": 4.0e-6, "record_idle": True, "max_sim_time_s": 0.3,
        "real_time_factor": 0.0, "kernel_cpu": 0}}}))
    node = NodeProcess(tmp_path, {}, extra_args=["--params-file", str(params)], domain_id=fresh_domain())
    assert node.wait(60) == 0, node.log()
    (path,) = node.bags()
    rec = read_recording(path)
    assert rec.metadata["case"] == "uncoupled"
    assert rec.config["mesh"]["half_backlash"] == 4.0e-6
    assert json.loads(rec.metadata["settings"])["max_sim_time_s"] == 0.3
    assert json.loads(rec.metadata["settings"])["kernel_cpu"] == 0


def test_a_blow_up_is_reported_and_nothing_non_finite_is_published(tmp_path):
    # Soften the bearings a hundredfold while running: under the 100 N m load the shafts sink past the 1 mm bound on
    # the nonlinear DOFs (solver.max_displacement) some milliseconds later, in the middle of a chunk.
    domain = fresh_domain()
    node = NodeProcess(tmp_path, {"real_time_factor": 1.0, "config_file": str(PAPER_100NM)}, domain_id=domain)
    probe = RosProbe({EVENTS: String, T["status"]: DiagnosticArray, T["torsional"]: Float64MultiArray},
                     transient_local=(EVENTS,), domain_id=domain)
    try:
        probe.wait_for(lambda: probe.count(T["torsional"]) >= 5, 60, "data before the change")
        (result,) = probe.set_parameters("gearbox_sim_node", {"bearings.radial_stiffness_scale": 0.01})
        assert result.successful, result.reason
        diverged = wait_event(probe, "diverged", timeout=60)
        assert "solver.max_displacement" in diverged["reason"]
        changed = wait_event(probe, "parameter_changed")
        assert diverged["time"] > changed["time"]  # it ran on for a while after the change
        probe.wait_for(lambda: any(status_values(s)["gearbox_sim_node: simulation"]["_level"] == 2
                                   for s in probe.decoded(T["status"])), 10, "an ERROR status")
        n = probe.count(T["torsional"])
        time.sleep(1.0)
        assert node.proc.poll() is None  # still running
        assert probe.count(T["torsional"]) == n  # halted: nothing more is published
        t = batched_times(probe, T["torsional"])
        assert t[-1] < diverged["time"]  # the failed chunk was discarded, not published
        for m in probe.decoded(T["torsional"]):
            assert np.all(np.isfinite(m.data))
    finally:
        probe.close()
        node.stop()
