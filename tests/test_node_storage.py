"""The node and its storage: a disk that fills up while recording (an injected writer, and where the tests run
as root a real 3 MiB tmpfs), a bag_dir that cannot be written at start-up, and two nodes of one name on a graph.
The node never dies of its storage: ERROR status, a recording_failed marker, the next command refused with the
reason, the file readable up to the failure."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rosprobe import NodeProcess, RosProbe, fresh_domain, node_env, running_node
from std_msgs.msg import Float64, String
from test_storage_faults import FaultyStorage

from gearbox_sim_node.record import BagReader
from gearbox_sim_node.record.topics import load_topics
from gearbox_sim_node.ros.messages import status_values

pytestmark = pytest.mark.slow  # nodes (in this process or in subprocesses)

TOPICS = load_topics()
T = {s.key: s.topic for s in TOPICS.specs}
SIMULATION = "gearbox_sim_node: simulation"


@contextlib.contextmanager
def small_tmpfs(path, size="3m", options=""):
    """A tmpfs of ``size`` mounted at ``path`` (root only; the test is skipped, with the reason, otherwise)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root; the injected-writer tests cover the same faults")
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (f",{options}" if options else "")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _events(probe):
    return [json.loads(m.data) for m in probe.decoded(T["events"])]


def _sim_status(probe):
    msgs = probe.decoded(T["status"])
    return status_values(msgs[-1])[SIMULATION] if msgs else {}


# --------------------------------------------------------------------------------------------- in process


def test_disk_full_while_recording_leaves_the_node_running_in_process(tmp_path):
    """The node's own callbacks with an injected writer that fills at 2 MB: no exception leaves the node, the
    status is ERROR naming the file and the reason, and the next command is refused with the reason."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from gearbox_sim_node.ros.node import GearboxSimNode

    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain())
    node = GearboxSimNode(context=context, parameter_overrides=[
        Parameter("bag_dir", value=str(tmp_path / "bags")), Parameter("real_time_factor", value=0.0),
        Parameter("compression", value="none"), Parameter("model.fidelity", value="lumped"),
        Parameter("ramp_rate_rpm_per_s", value=5.0)])  # a run-up of 200 simulated s
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    published = []
    node._publish = lambda items: published.extend(items)  # what the node would publish, in order
    try:
        storage = FaultyStorage(capacity=2_000_000, err=errno.ENOSPC)
        node.session.opener = storage
        node._on_speed_command(Float64(data=5000.0))
        (path,) = node.session.files
        failed = []
        end = time.monotonic() + 120
        while not failed and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
            markers = [_marker(d) for t, d in published if t == node.session.events_topic]
            failed = [m for m in markers if m["event"] == "recording_failed"]
        assert failed and failed[0]["file"] == str(path) and failed[0]["reason"] == os.strerror(errno.ENOSPC)
        sim = node.status_entries()[0]
        assert sim["level"] == "error" and str(path) in sim["message"] and "No space left" in sim["message"]
        t0 = node.session.published_time
        for _ in range(50):
            executor.spin_once(timeout_sec=0.01)
        assert node.session.published_time > t0 and node.session.program is not None  # simulating on
        storage.capacity = 0  # still full for a new file
        accepted = node.accepted_commands
        node._on_speed_command(Float64(data=3000.0))
        assert node.accepted_commands == accepted and node.rejected_commands == 1
        assert "cannot record it" in node.last_rejection and "No space left on device" in node.last_rejection
        files = node.finish("test over", publish=False)
        assert files == [path]
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    with BagReader(path) as reader:  # torn at the failure, readable up to it
        assert reader.truncated
        times = [t * 1e-9 for _, t, _ in reader.messages()]
    assert times and max(times) <= failed[0]["time"] + 1e-9


def _marker(data: bytes) -> dict:
    from gearbox_sim_node.record.cdr import decode_string

    return json.loads(decode_string(data))


# --------------------------------------------------------------------------------------------- real tmpfs


def test_disk_full_on_a_real_tmpfs_during_a_run_up(tmp_path):
    with small_tmpfs(tmp_path / "bags", "3m") as bag_dir:
        domain = fresh_domain()
        topics = {T["events"]: String, T["status"]: DiagnosticArray}
        params = {"bag_dir": str(bag_dir), "real_time_factor": 0.0, "compression": "none",
                  "model.fidelity": "lumped", "ramp_rate_rpm_per_s": 100.0}  # a run-down of 10 simulated s
        with running_node(tmp_path, params, topics, lambda p: p.count(T["status"]) >= 1, "the first status",
                          transient_local=(T["events"],), domain_id=domain) as (node, probe):
            probe.publish(T["speed_command"], Float64(data=3000.0))
            probe.wait_for(lambda: any(e["event"] == "recording_failed" for e in _events(probe)), 120,
                           "a recording_failed marker")
            (failed,) = [e for e in _events(probe) if e["event"] == "recording_failed"]
            assert failed["reason"] == "No space left on device" and failed["errno"] == "ENOSPC"
            probe.wait_for(lambda: _sim_status(probe).get("_level") == 2, 10, "an ERROR status")
            status = _sim_status(probe)
            assert failed["file"] in status["_message"] and "No space left on device" in status["_message"]
            # still simulating and publishing
            t0 = float(status["sim_time_s"])
            probe.wait_for(lambda: float(_sim_status(probe)["sim_time_s"]) > t0, 10, "the simulated time to move")
            assert node.proc.poll() is None
            probe.publish(T["speed_command"], Float64(data=3500.0))
            probe.wait_for(lambda: any(e["event"] == "command_rejected" for e in _events(probe)), 20,
                           "the next command refused")
            (rejected,) = [e for e in _events(probe) if e["event"] == "command_rejected"]
            assert "No space left on device" in rejected["reason"] and "cannot record it" in rejected["reason"]
            assert node.proc.poll() is None
        assert node.proc.returncode == 0
        log = node.log_path.read_text()
        assert "Traceback" not in log and f"recording failed: {failed['file']}" in log
        files = sorted(bag_dir.glob("*.mcap"))
        assert [str(f) for f in files] == [failed["file"]]  # the refused command left no stub
        with BagReader(files[0]) as reader:  # readable up to the failure
            assert reader.truncated
            times = [t * 1e-9 for _, t, _ in reader.messages()]
        assert times and max(times) <= failed["time"] + 1e-9


# --------------------------------------------------------------------------------------------- bag_dir


def _refused_at_start_up(bag_dir, tmp_path, *fragments):
    proc = subprocess.run([sys.executable, "-m", "gearbox_sim_node.ros.start", "--ros-args", "-p",
                           f"bag_dir:={bag_dir}", "-p", "record_idle:=true"], capture_output=True, text=True,
                          env=node_env(fresh_domain()), cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if not line.startswith("[")]
    assert len(lines) == 1 and lines[0].startswith("gearbox-sim-node: bag_dir: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def test_a_bag_dir_through_a_regular_file_stops_the_node_at_start_up(tmp_path):
    (tmp_path / "plain").write_text("x")
    _refused_at_start_up(tmp_path / "plain" / "bags", tmp_path, "a part of that path is a file")


def test_a_read_only_or_full_bag_dir_stops_the_node_at_start_up(tmp_path):
    with small_tmpfs(tmp_path / "ro", "1m", "ro") as ro:
        _refused_at_start_up(ro, tmp_path, "Read-only file system")
    with small_tmpfs(tmp_path / "full", "1m") as full:
        with open(full / "filler", "wb") as f:
            with contextlib.suppress(OSError):
                f.write(b"\0" * 2**21)
        _refused_at_start_up(full, tmp_path, "No space left on device")


# --------------------------------------------------------------------------------------------- one name


def test_a_second_node_of_the_same_name_warns_naming_the_namespace(tmp_path):
    domain = fresh_domain()
    probe = RosProbe({T["status"]: DiagnosticArray}, domain_id=domain)
    first = NodeProcess(tmp_path / "a", {"model.fidelity": "lumped"}, domain_id=domain)
    second = None
    try:
        probe.wait_for(lambda: probe.count(T["status"]) >= 1, 60, "the first node's status")
        second = NodeProcess(tmp_path / "b", {"model.fidelity": "lumped"}, domain_id=domain)
        try:
            probe.wait_for(lambda: "another node named /gearbox_sim_node" in second.log(), 60, "the warning")
        except AssertionError:
            print(first.log(), second.log())
            raise
        line = next(x for x in second.log().splitlines() if "another node named" in x)
        assert "WARN" in line and "namespace /" in line
    finally:
        probe.close()
        first.stop()
        if second is not None:
            second.stop()


# --------------------------------------------------------------------------------------------- the soak bench


def test_the_soak_bench_keeps_the_open_part_when_the_previous_one_was_written_last(tmp_path):
    """The node opens part N + 1 before it writes part N's footer, so part N can carry the later mtime; the soak
    bench must still delete part N (its size final) and keep part N + 1, the one being written."""
    from gearbox_sim_node.cli.bench_soak import _note_files

    first, second = tmp_path / "run.mcap", tmp_path / "run_part2.mcap"
    second.write_bytes(b"x" * 10)
    first.write_bytes(b"y" * 1000)
    os.utime(second, ns=(1_000_000_000, 1_000_000_000))
    os.utime(first, ns=(2_000_000_000, 2_000_000_000))  # the footer, written after part 2 was opened
    sizes: dict[str, int] = {}
    _note_files(tmp_path, sizes, keep_files=False)
    assert sizes == {"run.mcap": 1000, "run_part2.mcap": 10}
    assert not first.exists() and second.exists()
    (tmp_path / "run_part10.mcap").write_bytes(b"z")  # numbers, not names: part 10 after part 2
    _note_files(tmp_path, sizes, keep_files=False)
    assert not second.exists() and (tmp_path / "run_part10.mcap").exists()


def test_the_soak_bench_runs_the_node_and_splits_its_recording(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gearbox_sim_node.cli", "bench", "--soak", "0.4",
                           "--max-bag-size-mb", "20", "--json"], capture_output=True, text=True,
                          env=node_env(fresh_domain()), cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["node_exit_code"] == 0 and r["files_written"] >= 2  # split at 20 MB while the node ran
    assert r["bytes_written"] >= 20e6 * (r["files_written"] - 1)
    assert len(r["samples"]) >= 3 and all(rss > 50 for _, rss in r["samples"][1:])
    assert r["growth_mb"] == pytest.approx(r["rss_mb_end"] - r["rss_mb_at_baseline"])
