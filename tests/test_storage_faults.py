"""Faults of the storage while recording, without a node: a disk that fills up or turns read-only at a chosen
byte, a bag_dir that cannot be written, two sessions racing for one file name, and the split of a recording
into parts that the analysis reads as one."""

from __future__ import annotations

import datetime as real_datetime
import errno
import json
import os

import numpy as np
import pytest

from gearbox_sim_node.analysis.recording import read_recording, read_signals, recording_parts
from gearbox_sim_node.analysis.sweep_analysis import classify_sweep
from gearbox_sim_node.model.config import ConfigError, load_config
from gearbox_sim_node.record import BagError, BagReader, BagWriteError, BagWriter
from gearbox_sim_node.record.cdr import decode_string
from gearbox_sim_node.record.layout import SPLIT_METADATA
from gearbox_sim_node.record.topics import load_topics
from gearbox_sim_node.ros import session as session_module
from gearbox_sim_node.ros.session import StreamSession, check_bag_dir
from gearbox_sim_node.solver.programs import RunUp, StepSweep, check_sweep_command
from gearbox_sim_node.solver.stream import make_simulator

CHUNK = 200  # samples: 10 ms


class FaultyStorage:
    """An ``opener`` for BagWriter: real files, each of which refuses to take more than ``capacity`` bytes
    (with ``err``, as a full or failing disk does: the bytes that fit are written, then OSError). ``capacity``
    0 refuses the first write of a new file; ``refuse_create`` refuses the create itself."""

    def __init__(self, capacity: int | None, err: int = errno.ENOSPC, refuse_create: bool = False):
        self.capacity, self.err, self.refuse_create = capacity, err, refuse_create
        self.files = []

    def __call__(self, path):
        if self.refuse_create:
            raise OSError(self.err, os.strerror(self.err), str(path))
        f = _CappedFile(open(path, "xb"), self)
        self.files.append(f)
        return f


class _CappedFile:
    def __init__(self, raw, storage: FaultyStorage):
        self.raw, self.storage, self.written = raw, storage, 0

    def write(self, data) -> int:
        cap = self.storage.capacity
        if cap is not None and self.written + len(data) > cap:
            room = max(0, cap - self.written)
            self.raw.write(bytes(data[:room]))
            self.raw.flush()
            self.written += room
            raise OSError(self.storage.err, os.strerror(self.storage.err))
        self.written += len(data)
        return self.raw.write(data)

    def tell(self) -> int:
        return self.raw.tell()

    def flush(self) -> None:
        self.raw.flush()

    def fileno(self) -> int:
        return self.raw.fileno()

    def close(self) -> None:
        self.raw.close()


def _sim():
    return make_simulator(load_config(overrides={"model.fidelity": "lumped"}), speed_rpm=3000.0)


def _session(tmp_path, **kwargs):
    kwargs.setdefault("compression", "none")
    return StreamSession(_sim(), load_topics(), bag_dir=tmp_path, chunk_samples=CHUNK, **kwargs)


def _markers(out, session):
    return [json.loads(decode_string(d)) for t, d in out if t == session.events_topic]


def _status(session):
    (entry,) = [e for e in session.status_entries() if e["name"] == "gearbox_sim_node: simulation"]
    return entry


def _run_until_failed(session, max_steps=400):
    out = []
    for _ in range(max_steps):
        out += session.step()
        if any(m["event"] == "recording_failed" for m in _markers(out, session)):
            return out
    raise AssertionError("the recording never failed")


# --------------------------------------------------------------------------------------------- the writer


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS, errno.EIO])
def test_a_write_error_is_a_bag_write_error_with_its_errno_and_the_writer_writes_no_more(tmp_path, err):
    storage = FaultyStorage(capacity=300_000, err=err)
    bag = BagWriter(tmp_path / "a.mcap", compression="none", chunk_size=50_000, opener=storage)
    bag.add_topic("/x", "std_msgs/msg/String")
    payload = b"\x00\x01\x00\x00" + b"\x00" * 996  # a CDR string's bytes, 1000 bytes of message
    with pytest.raises(BagWriteError) as caught:
        for i in range(10_000):
            bag.write("/x", payload, i * 1000)
    assert caught.value.errno == err and caught.value.reason == os.strerror(err)
    assert str(tmp_path / "a.mcap") in str(caught.value) and isinstance(caught.value, BagError)
    written = storage.files[0].written
    with pytest.raises(BagWriteError):
        bag.write("/x", payload, 10**12)
    bag.close()  # after the failure: closes the handle, writes nothing
    bag.close()
    assert storage.files[0].written == written == 300_000
    # what reached the disk is a torn file: every complete chunk is read back, in order
    with BagReader(tmp_path / "a.mcap") as reader:
        assert reader.truncated
        times = [t for _, t, _ in reader.messages()]
    assert times == [i * 1000 for i in range(len(times))] and 0 < len(times) < i


def test_a_file_the_disk_refuses_at_its_header_is_removed_and_named(tmp_path):
    with pytest.raises(BagWriteError, match="No space left on device") as caught:
        BagWriter(tmp_path / "b.mcap", opener=FaultyStorage(capacity=0))
    assert caught.value.errno == errno.ENOSPC and "b.mcap" in str(caught.value)
    assert not (tmp_path / "b.mcap").exists()


# --------------------------------------------------------------------------------------------- the session


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_disk_full_or_read_only_while_recording_stops_that_recording_and_simulates_on(tmp_path, err):
    storage = FaultyStorage(capacity=2_000_000, err=err)  # past two 768 KiB chunks
    session = _session(tmp_path, opener=storage)
    session.start(RunUp(4000.0, 2000.0, 0.1), "runup")
    (path,) = session.files
    out = _run_until_failed(session)
    (failed,) = [m for m in _markers(out, session) if m["event"] == "recording_failed"]
    assert failed["file"] == str(path) and failed["reason"] == os.strerror(err)
    assert failed["errno"] == errno.errorcode[err]
    assert session.bag is None and session.program is not None  # the run-up goes on, unrecorded
    status = _status(session)
    assert status["level"] == "error" and str(path) in status["message"] and os.strerror(err) in status["message"]
    assert status["values"]["recording"] == ""
    (log_line,) = session.pop_failures()
    assert str(path) in log_line and os.strerror(err) in log_line and session.pop_failures() == []
    # simulating and publishing go on: every later step sends its chunk
    t0 = session.published_time
    sent = [len(session.step()) for _ in range(5)]
    assert all(n > 0 for n in sent) and session.published_time == pytest.approx(t0 + 5 * session.chunk_duration)
    # the file holds every complete chunk up to the failure, and nothing after it
    with BagReader(path) as reader:
        assert reader.truncated
        times = [t * 1e-9 for _, t, _ in reader.messages()]
    assert times and max(times) <= failed["time"] + 1e-9
    # the next command: its file cannot be created either, so it is refused and the run-up runs on
    storage.capacity = 0
    with pytest.raises(BagError, match=os.strerror(err)):
        session.start(RunUp(3000.0, 2000.0, 0.1), "runup_back")
    assert session.program_label == "runup" and len(session.files) == 1
    assert _status(session)["level"] == "error"
    # the storage recovers: the next command records again and the status is ok
    storage.capacity = None
    session.start(RunUp(3000.0, 2000.0, 0.1), "runup_back")
    assert len(session.files) == 2 and session.bag is not None and _status(session)["level"] == "ok"
    session.close()
    with BagReader(session.files[1]) as reader:
        assert not reader.truncated and reader.topics


def test_disk_full_while_finishing_the_file_is_reported_not_raised(tmp_path):
    storage = FaultyStorage(capacity=None)
    session = _session(tmp_path, opener=storage)
    session.start(RunUp(3100.0, 2000.0, 0.0), "runup")
    for _ in range(3):
        session.step()
    storage.capacity = storage.files[0].written  # full: the summary at close cannot be written
    out = session.close()
    (failed,) = [m for m in _markers(out, session) if m["event"] == "recording_failed"]
    assert failed["reason"] == os.strerror(errno.ENOSPC) and failed["file"] == str(session.files[0])
    assert _status(session)["level"] == "error"
    with BagReader(session.files[0]) as reader:  # torn, readable up to its last complete chunk
        assert reader.truncated


def test_disk_full_with_record_idle_retries_the_idle_file_at_the_end_of_the_program(tmp_path):
    storage = FaultyStorage(capacity=None)
    session = _session(tmp_path, opener=storage, record_idle=True)
    session.start(RunUp(3050.0, 20000.0, 0.0), "runup")
    storage.capacity = 0  # full from now on, for the open file and for new ones
    out = []
    while session.program is not None:
        out += session.step()
    failed = [m for m in _markers(out, session) if m["event"] == "recording_failed"]
    assert [m["file"] for m in failed][:1] == [str(session.files[-1])]
    assert failed[-1]["reason"] == os.strerror(errno.ENOSPC) and session.bag is None
    assert len(session.step()) > 0 and _status(session)["level"] == "error"


# --------------------------------------------------------------------------------------------- bag_dir


def test_a_bag_dir_through_a_regular_file_is_a_config_error(tmp_path):
    (tmp_path / "plain").write_text("x")
    with pytest.raises(ConfigError, match="bag_dir: .*plain/bags.*a part of that path is a file"):
        check_bag_dir(tmp_path / "plain" / "bags")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the tmpfs test covers it")
def test_a_read_only_bag_dir_is_a_config_error(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(ConfigError, match="bag_dir: cannot write in"):
            check_bag_dir(ro)
    finally:
        ro.chmod(0o700)


def test_a_missing_bag_dir_is_made_and_the_check_leaves_nothing_in_it(tmp_path):
    path = check_bag_dir(tmp_path / "new" / "bags")
    assert path.is_dir() and list(path.iterdir()) == []


def test_a_full_bag_dir_is_a_config_error(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(session_module.os, "fsync", full)
    with pytest.raises(ConfigError, match=r"bag_dir: cannot write in .*\(No space left on device\)"):
        check_bag_dir(tmp_path)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------- file names


class _FrozenDatetime(real_datetime.datetime):
    @classmethod
    def now(cls, tz=None):
        return cls(2026, 1, 2, 3, 4, 5)


def test_two_sessions_opening_the_same_name_at_once_get_different_files(tmp_path, monkeypatch):
    monkeypatch.setattr(session_module._dt, "datetime", _FrozenDatetime)
    (tmp_path / "20260102-030405_runup.mcap").write_bytes(b"someone else's")  # an old file of that name
    a, b = _session(tmp_path), _session(tmp_path)
    a.start(RunUp(3100.0, 2000.0, 0.0), "runup")
    b.start(RunUp(3100.0, 2000.0, 0.0), "runup")
    assert [p.name for p in a.files + b.files] == ["20260102-030405_runup_2.mcap", "20260102-030405_runup_3.mcap"]
    a.close()
    b.close()
    assert (tmp_path / "20260102-030405_runup.mcap").read_bytes() == b"someone else's"
    for path in a.files + b.files:
        with BagReader(path) as reader:
            assert not reader.truncated


# --------------------------------------------------------------------------------------------- splits

SWEEP = [3000, 3200, 100, 100, 200]  # r/min: start, stop, step; settle and record mesh periods (~7 chunks)


def _sweep_session(tmp_path, **kwargs):
    session = StreamSession(_sim(), load_topics(), bag_dir=tmp_path, compression="none", **kwargs)
    session.start(StepSweep(check_sweep_command(SWEEP, 1e4), 1e5), "sweep")
    while session.program is not None:
        session.step()
    session.close()
    return session


@pytest.fixture(scope="module")
def whole_and_split(tmp_path_factory):
    whole = _sweep_session(tmp_path_factory.mktemp("whole"))
    size = sum(p.stat().st_size for p in whole.files)
    split = _sweep_session(tmp_path_factory.mktemp("split"), max_bag_size_mb=size / 4.5e6)  # 2 chunks a part
    return whole, split


def test_a_sweep_split_by_size_reads_as_the_unsplit_one(whole_and_split):
    whole, split = whole_and_split
    assert len(whole.files) == 1 and len(split.files) >= 3
    assert [p.name for p in split.files[1:]] == [f"{split.files[0].stem}_part{k}.mcap"
                                                   for k in range(2, len(split.files) + 1)]
    one = read_recording(whole.files[0])
    for given in (split.files[0], split.files[-1]):  # the first part or any other
        parts = read_recording(given)
        assert parts.parts == split.files and not parts.truncated
        assert np.array_equal(parts.strobe_time, one.strobe_time) and np.array_equal(parts.strobes, one.strobes)
        steps_a, steps_b = one.sweep_steps(), parts.sweep_steps()
        assert [s.step for s in steps_b] == [s.step for s in steps_a] == list(range(3))
        for a, b in zip(steps_a, steps_b):
            assert np.array_equal(a.strobes, b.strobes)
    t_one, v_one = read_signals(whole.files[0], ["dte", "speed_rpm"])
    t_parts, v_parts = read_signals(split.files[1], ["dte", "speed_rpm"])
    assert np.array_equal(t_one, t_parts) and np.array_equal(v_one, v_parts)
    assert np.all(np.diff(t_parts) * one.sample_rate_hz == pytest.approx(1.0))  # contiguous across the splits
    a, b = classify_sweep(one), classify_sweep(read_recording(split.files[0]))
    assert [r["motion"] for r in a["steps"]] == [r["motion"] for r in b["steps"]]
    assert a["intervals"] == b["intervals"]


def test_split_parts_are_linked_by_markers_and_metadata(whole_and_split):
    _, split = whole_and_split
    limit = split.max_bag_bytes
    for k, path in enumerate(split.files, start=1):
        with BagReader(path) as reader:
            meta = reader.metadata["gearbox_sim_node"]
            link = reader.metadata.get(SPLIT_METADATA)
            events = [json.loads(decode_string(d)) for _, _, d in reader.messages(split.events_topic)]
        if k > 1:
            assert (meta["part"], meta["previous_part"], meta["first_part"]) == \
                (str(k), split.files[k - 2].name, split.files[0].name)
        else:
            assert "part" not in meta
        if k < len(split.files):
            assert link == {"part": str(k), "next_part": split.files[k].name}
            assert events[-1]["event"] == "split" and events[-1]["next_file"] == split.files[k].name
            assert path.stat().st_size >= limit  # split only once the part is full
        else:
            assert link is None and not any(e["event"] == "split" for e in events)
    assert recording_parts(split.files[1]) == split.files


def test_a_split_by_duration_makes_parts_of_that_simulated_span(tmp_path):
    session = _session(tmp_path, record_idle=True, max_bag_duration_s=0.05)
    for _ in range(12):  # 0.12 s of 10 ms chunks
        session.step()
    session.close()
    assert len(session.files) == 3
    spans = []
    for path in session.files:
        with BagReader(path) as reader:
            times = [t for topic, t, _ in reader.messages() if topic != session.events_topic]
        spans.append((min(times) * 1e-9, max(times) * 1e-9))
    assert spans[0][1] < 0.05 <= spans[1][0] and spans[1][1] < 0.10 <= spans[2][0]


def test_a_missing_part_is_named(whole_and_split, tmp_path):
    _, split = whole_and_split
    import shutil

    for p in split.files[:2]:
        shutil.copy(p, tmp_path / p.name)
    with pytest.warns(UserWarning, match="part 3 .* is missing"):
        assert recording_parts(tmp_path / split.files[0].name) == [tmp_path / p.name for p in split.files[:2]]
    with pytest.raises(Exception, match="part 3 .* is missing"):
        recording_parts(tmp_path / split.files[0].name, allow_truncated=False)


# --------------------------------------------------------------------------------------------- replay of a split set


class VirtualWall:
    """now() and sleep() of a wall clock that only moves when slept on (replay's pacing, without waiting)."""

    def __init__(self):
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def test_replay_waits_for_acknowledgements_within_one_budget_and_names_the_late_topics():
    """At its end replay waits until each reliable publisher's messages are acknowledged: one time budget for all
    of them (a publisher that never gets its acknowledgements uses up the rest, the next is only checked), and the
    topics not acknowledged in time are named."""
    from gearbox_sim_node.ros.replay import wait_until_acknowledged

    wall = VirtualWall()

    class Publisher:
        def __init__(self, topic_name, acked_after_s):
            self.topic_name, self.acked_after_s, self.given_s = topic_name, acked_after_s, None

        def wait_for_all_acked(self, timeout):
            self.given_s = timeout.nanoseconds * 1e-9
            waited = min(self.acked_after_s, self.given_s)
            wall.sleep(waited)
            return self.acked_after_s <= self.given_s

    pubs = [Publisher("/a", 0.5), Publisher("/b", float("inf")), Publisher("/c", 0.0), Publisher("/d", 0.1)]
    assert wait_until_acknowledged(pubs, 3.0, now=wall.now) == ["/b", "/d"]
    assert [p.given_s for p in pubs] == pytest.approx([3.0, 2.5, 0.0, 0.0])
    assert wall.now() - 100.0 == pytest.approx(3.0)
    assert wait_until_acknowledged([Publisher("/a", 0.0)], 1.0, now=wall.now) == []


@pytest.mark.parametrize("given", [0, 1, -1])  # the first part, one in the middle, the last
def test_replay_plays_a_split_set_as_one_on_one_timeline(whole_and_split, given):
    """What replay publishes of a split sweep, given any part: every message of every part (the markers those of
    the unsplit recording of the same sweep, plus the split markers; the full-rate samples the same, contiguous),
    paced on one timeline from the first message of the first part, with a /clock that never steps back."""
    from gearbox_sim_node.analysis.recording import RecordingReader
    from gearbox_sim_node.record.cdr import decode_table
    from gearbox_sim_node.ros.replay import play

    whole, split = whole_and_split
    reader = RecordingReader(split.files[given])
    assert reader.parts == split.files
    per_part = []
    for path in split.files:
        with BagReader(path) as bag:
            per_part.append(list(bag.messages()))
    assert reader.message_count == sum(map(len, per_part))
    wall, rate = VirtualWall(), 4.0
    published, clock = [], []
    n = play(reader.messages(), lambda topic, data: published.append((topic, wall.now(), data)), clock.append,
             rate, sleep=wall.sleep, now=wall.now)
    recorded = [m for part in per_part for m in part]
    assert n == len(published) == len(recorded)
    assert [(topic, data) for topic, _, data in published] == [(topic, data) for topic, _, data in recorded]
    t0 = recorded[0][1]
    for (_, at, _), (_, t_ns, _) in zip(published, recorded):  # part k's messages are not restarted at 0
        assert at - 100.0 == pytest.approx((t_ns - t0) * 1e-9 / rate, abs=1e-9)
    assert all(b > a for a, b in zip(clock, clock[1:]))
    assert clock[0] == t0 and clock[-1] == max(t for _, t, _ in recorded)
    assert set(clock) == {t for _, t, _ in recorded}
    # the content against the unsplit recording of the same sweep
    events = [json.loads(decode_string(d)) for topic, _, d in published if topic == split.events_topic]
    with BagReader(whole.files[0]) as bag:
        whole_events = [json.loads(decode_string(d)) for _, _, d in bag.messages(whole.events_topic)]
    assert [e for e in events if e["event"] != "split"] == whole_events
    assert sum(e["event"] == "split" for e in events) == len(split.files) - 1
    dte_topic = read_recording(whole.files[0]).signal_topics["dte"]
    tables = [decode_table(d) for topic, _, d in published if topic == dte_topic]
    samples = np.concatenate([table for _, table in tables])
    column = tables[0][0].index("dte")
    t_whole, v_whole = read_signals(whole.files[0], ["dte"])
    assert np.array_equal(samples[:, 0], t_whole) and np.array_equal(samples[:, column], v_whole[:, 0])


def test_replay_refuses_a_split_set_with_a_missing_part_or_plays_up_to_it(whole_and_split, tmp_path, capsys,
                                                                         monkeypatch):
    """The analysis's rule: refused (exit 2, one line naming the missing part) unless --allow-truncated, which
    plays the parts before it with a warning."""
    import shutil

    from rosprobe import fresh_domain

    from gearbox_sim_node.analysis.recording import RecordingReader
    from gearbox_sim_node.cli import main

    _, split = whole_and_split
    for p in split.files[:2]:
        shutil.copy(p, tmp_path / p.name)
    first = tmp_path / split.files[0].name
    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    assert main(["replay", str(first), "--rate", "0"]) == 2  # refused before any ROS node is made
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"part 3 ({tmp_path / split.files[2].name})" in err[0] and "missing" in err[0], err
    with pytest.warns(UserWarning, match="part 3 .* is missing; reading the 2 part"):
        reader = RecordingReader(tmp_path / split.files[1].name, allow_truncated=True)
    assert reader.parts == [first, tmp_path / split.files[1].name]
    with BagReader(split.files[0]) as a, BagReader(split.files[1]) as b:
        assert reader.message_count == sum(i.message_count for i in [*a.topics.values(), *b.topics.values()])


@pytest.mark.slow
def test_replay_cli_publishes_every_part_and_a_clock_that_runs_on(whole_and_split):
    """gearbox-sim replay LAST_PART: the markers of every part arrive in order (the split markers among them),
    and /clock runs from the first part's first message to the last part's last one without stepping back."""
    import subprocess
    import sys

    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from rosprobe import RosProbe, fresh_domain
    from std_msgs.msg import String

    _, split = whole_and_split
    recorded = []
    for path in split.files:
        with BagReader(path) as bag:
            recorded += list(bag.messages())
    events = [decode_string(d) for topic, _, d in recorded if topic == split.events_topic]
    domain = fresh_domain()
    probe = RosProbe({split.events_topic: String, "/clock": Clock}, domain_id=domain)
    try:
        done = subprocess.run([sys.executable, "-m", "gearbox_sim_node.cli", "replay", str(split.files[-1]),
                               "--wait-subscribers", "1"], capture_output=True, text=True, timeout=120,
                              env={**os.environ, "ROS_DOMAIN_ID": str(domain)})
        assert done.returncode == 0, done.stderr
        assert f"in {len(split.files)} parts" in done.stdout and f"replayed {len(recorded)} messages" in done.stdout
        probe.wait_for(lambda: probe.count(split.events_topic) >= len(events), 20, "every marker")
        assert [m.data for m in probe.decoded(split.events_topic)] == events  # (DDS pads the bytes it delivers)
        assert sum(json.loads(e)["event"] == "split" for e in events) == len(split.files) - 1
        clock = [(m.clock.sec * 10**9 + m.clock.nanosec) for m in
                 (deserialize_message(d, Clock) for d in probe.raw("/clock"))]
        assert all(b > a for a, b in zip(clock, clock[1:]))
        assert clock[-1] == max(t for _, t, _ in recorded) and clock[0] >= recorded[0][1]
    finally:
        probe.close()


# --------------------------------------------------------------------------------------------- a kill


@pytest.mark.parametrize("interval_s, all_there", [(0.0, True), (3600.0, False)])
def test_a_kill_loses_only_what_came_after_the_last_wall_clock_flush(tmp_path, monkeypatch, interval_s, all_there):
    """The file as a kill -9 would leave it (copied while open): with the open chunk ended at every chunk
    boundary (interval 0) it holds every message sent; with no flush in reach, nothing of the open chunk."""
    import shutil

    monkeypatch.setattr(session_module, "FLUSH_INTERVAL_S", interval_s)
    session = _session(tmp_path / "bags", record_idle=True)
    sent = []
    for _ in range(3):
        sent += [t for t, _ in session.step() if t in session.recorded_topics]
    shutil.copy(session.files[0], tmp_path / "killed.mcap")
    session.close()
    with BagReader(tmp_path / "killed.mcap") as reader:
        assert reader.truncated
        kept = [t for t, _, _ in reader.messages()]
    if all_there:
        assert sorted(kept) == sorted(sent)
    else:
        assert kept == []  # 3 chunks of 10 ms are far from a full 768 KiB MCAP chunk


# --------------------------------------------------------------------------------------------- the soak bench


@pytest.mark.parametrize("argv, fragment", [(["--soak", "0"], "--soak: got 0"),
                                            (["--soak", "nan"], "--soak: got nan"),
                                            (["--soak", "1", "--max-bag-size-mb", "-1"], "--max-bag-size-mb: got -1")])
def test_a_bad_soak_duration_or_split_size_is_refused_with_exit_2(capsys, argv, fragment):
    from gearbox_sim_node.cli import main

    assert main(["bench", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0] and "accepted" in err[0]
