"""``gearbox-sim bench --monitor``: the condition monitor's cost per revolution and the real-time factor it sustains.

The sensor rows are simulated first (the FE model with its sensors, at each speed) and cut into the messages the
node publishes on ``gearbox/sensors`` (the topic map's batch size, the same CDR bytes); then the monitor's
computation (:class:`~gearbox_sim_node.ros.monitor.MonitorCore`: decode, revolution tracking, order resampling,
TSA, indicators, baseline) takes them one by one, timed alone in this process, without ROS, the fastest of five
passes (two with --quick). Its real-time factor is simulated seconds over wall seconds, its cost per revolution
the wall time over the pinion's revolutions (each of which includes the wheel's share, 23/57 of a wheel
revolution at the default gears).

Then the live monitor on a 20x real-time stream (:func:`monitor_live_stream`): ``gearbox-sim monitor`` in its own
process, pinned to the last core, subscribed to ``gearbox/sensors`` published over DDS (loopback) at 20 times the
simulated rate from this process, pinned to the other cores, at 6000 and at 8000 r/min: whether it takes every
message and whether its health rows keep their delay behind the stream or fall further behind.

Then the node itself at ``real_time_factor`` 1 with its sensors on and ``gearbox-sim monitor`` subscribed in
another process (:func:`monitor_pacing`): whether it keeps pace, judged as ``bench --node`` judges it.
"""

from __future__ import annotations

import time

import numpy as np

from .. import signals as sg
from ..analysis.condition import MonitorSettings
from ..record.cdr import float64_table_cdr
from ..record.topics import load_topics

BENCH_SPEEDS_RPM = (1000.0, 3000.0, 6000.0, 8000.0)
BENCH_PINION_REVOLUTIONS = 60  # simulated per speed (30 with --quick)
TARGET_REAL_TIME_FACTOR = 20.0
PACING_SPEEDS_RPM = (1000.0, 6000.0, 8000.0)
LIVE_SPEEDS_RPM = (6000.0, 8000.0)  # the fastest of the bench: the most revolutions per second to indicate
LIVE_WALL_S = 8.0  # of streaming at TARGET_REAL_TIME_FACTOR (4 with --quick)
LIVE_LAG_GROWTH_S = 0.1  # a lag that grows by more than this from the stream's first to its last quarter: behind


def sensor_rows(cfg: dict, speed_rpm: float, duration_s: float) -> np.ndarray:
    """The gearbox/sensors rows (time first, then the topic map's channels) of ``duration_s`` simulated seconds at
    ``speed_rpm`` with the sensors on, after one revolution of settling."""
    from ..model.config import apply_overrides, validate
    from ..solver.stream import make_simulator

    cfg = validate(apply_overrides(cfg, {"sensors.enabled": True}))
    spec = load_topics().one("sensors")
    sim = make_simulator(cfg, speed_rpm=speed_rpm)
    sim.run_for(60.0 / speed_rpm)
    chunk = sim.run_for(duration_s)
    rows = np.column_stack([chunk.sensor_time, chunk.sensor_data[:, [sg.SENSOR_CHANNEL_INDEX[c]
                                                                     for c in spec.channels]]])
    return rows


def sensor_messages(cfg: dict, speed_rpm: float, revolutions: float) -> tuple[list[bytes], float]:
    """The serialized gearbox/sensors messages of ``revolutions`` pinion revolutions at ``speed_rpm`` (after one
    revolution of settling), and the simulated seconds they span."""
    rows = sensor_rows(cfg, speed_rpm, revolutions * 60.0 / speed_rpm)
    spec = load_topics().one("sensors")
    b = spec.batch_samples
    messages = [float64_table_cdr(rows[i:i + b], "samples", spec.column_names) for i in range(0, len(rows), b)]
    return messages, float(rows[-1, 0] - rows[0, 0])


def monitor_bench(cfg: dict, speeds=BENCH_SPEEDS_RPM, quick: bool = False, log=print) -> list[dict]:
    from ..ros.monitor import MonitorCore

    teeth = (cfg["gears"]["pinion_teeth"], cfg["gears"]["wheel_teeth"])
    revolutions = BENCH_PINION_REVOLUTIONS // (2 if quick else 1)
    out = []
    for speed in speeds:
        messages, simulated_s = sensor_messages(cfg, speed, revolutions)
        best = None
        for _ in range(2 if quick else 5):  # the fastest of a few passes (the machine is shared)
            core = MonitorCore(teeth, MonitorSettings())
            start = time.perf_counter()
            for m in messages:
                core.take(m)
            wall = time.perf_counter() - start
            best = wall if best is None else min(best, wall)
        pinion_revs = simulated_s * speed / 60.0
        row = {"speed_rpm": speed, "simulated_s": simulated_s, "messages": len(messages),
               "health_rows": dict(core.rows), "wall_s": best, "real_time_factor": simulated_s / best,
               "us_per_pinion_revolution": best / pinion_revs * 1e6,
               "keeps_up_with_20x": simulated_s / best >= TARGET_REAL_TIME_FACTOR}
        out.append(row)
        if log:
            log(f"{speed:6.0f} r/min: {row['us_per_pinion_revolution']:7.0f} us per pinion revolution (both shafts), "
                f"real-time factor {row['real_time_factor']:6.1f}, {row['messages']} messages, health rows "
                f"{row['health_rows']}")
    return out


def _start_monitor(cpu: int | None = None):
    """``gearbox-sim monitor --json`` in its own process (on ``cpu`` if given), its stderr kept in a temporary file
    for :func:`_stop_monitor` to report from."""
    import os
    import subprocess
    import sys
    import tempfile

    err = tempfile.TemporaryFile(mode="w+")
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    try:
        proc = subprocess.Popen([sys.executable, "-m", "gearbox_sim_node.cli", "monitor", "--json"],
                                stdout=subprocess.PIPE, stderr=err, text=True, preexec_fn=pin)
    except BaseException:
        err.close()
        raise
    return proc, err


def _stop_monitor(proc, err) -> tuple[dict, str | None]:
    """SIGINT to the monitor, then (its JSON summary, None), or ({}, what went wrong: the exit code or the
    timeout, and the end of its stderr)."""
    import json
    import signal
    import subprocess

    try:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            text, _ = proc.communicate(timeout=30)
            try:
                return json.loads(text), None
            except ValueError:
                problem = f"exit code {proc.returncode}, no JSON summary on stdout ({len(text)} characters)"
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate(timeout=5)
            problem = "no exit within 30 s of SIGINT (killed)"
        err.seek(0)
        tail = " | ".join(line.strip() for line in err.read().splitlines()[-5:])
        return {}, f"{problem}; stderr: {tail}" if tail else problem
    finally:
        err.close()


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of process ``pid`` so far, all its threads (Linux /proc), or None."""
    import os

    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def hunting_cycle_rows(cfg: dict, speed_rpm: float) -> tuple[np.ndarray, float]:
    """The gearbox/sensors rows (time first, the topic map's channels) of one hunting period of the gear pair
    (wheel_teeth / gcd pinion revolutions, after which every tooth pair meets again) at ``speed_rpm``, after one
    revolution of settling, rounded to whole DAQ samples; and the DAQ rate (Hz). Repeated end to end the
    cycle continues the shafts' angles and tachometers (to within one sample at the seam), so a stream of any
    length needs only one cycle simulated."""
    import math

    zp, zw = cfg["gears"]["pinion_teeth"], cfg["gears"]["wheel_teeth"]
    rate_hz = float(cfg["sensors"]["daq_rate_hz"])
    samples = round(zw // math.gcd(zp, zw) * 60.0 / speed_rpm * rate_hz)
    rows = sensor_rows(cfg, speed_rpm, (samples + 2) / rate_hz)
    return rows[:samples], rate_hz


def monitor_live_stream(cfg: dict, speed_rpm: float = LIVE_SPEEDS_RPM[-1], rate: float = TARGET_REAL_TIME_FACTOR,
                        wall_s: float = LIVE_WALL_S, log=print) -> dict:
    """``gearbox-sim monitor`` (its own process, on the last core) fed ``gearbox/sensors`` at ``rate`` times real
    time for ``wall_s`` wall seconds over DDS on loopback, by this process (on the other cores): the messages
    published and taken, the health rows, and their lag: the wall time from the moment the stream reached a
    row's closing tachometer edge to the row's arrival back here on ``gearbox/health``. The monitor keeps up when
    it takes every message and the lag of the stream's last quarter exceeds that of its first quarter by at most
    ``LIVE_LAG_GROWTH_S`` (a monitor slower than the stream falls behind by more every second)."""
    import os

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from ..record import message_class
    from ..record.cdr import decode_table
    from ..ros.node import qos_profile

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    topics = load_topics()
    spec, health = topics.one("sensors"), topics.one("health")
    cycle, daq_hz = hunting_cycle_rows(cfg, speed_rpm)
    batch = spec.batch_samples
    interval_s = batch / daq_hz / rate  # wall seconds between two messages
    count = int(wall_s / interval_s)
    cpus = sorted(os.sched_getaffinity(0))
    monitor_cpu = cpus[-1]
    own_cpus = set(cpus[:-1]) or {monitor_cpu}
    affinity = os.sched_getaffinity(0)
    monitor, monitor_err = _start_monitor(monitor_cpu)
    arrivals = []  # (wall arrival, stream time of the row's closing edge) per health row
    context = Context()
    try:
        os.sched_setaffinity(0, own_cpus)  # this thread: the publisher's and (created after it) DDS's
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("gearbox_bench_stream", context=context)
        pub = node.create_publisher(message_class(spec.msg_type), spec.topic, qos_profile(spec.qos))

        def on_health(data) -> None:
            now = time.monotonic()
            _, table = decode_table(bytes(data))
            arrivals.extend((now, float(t)) for t in table[:, 0])

        node.create_subscription(message_class(health.msg_type), health.topic, on_health, qos_profile(health.qos),
                                 raw=True)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        end = time.monotonic() + 60.0  # the monitor's start-up (imports, numba cache, warm-up) and discovery
        while time.monotonic() < end and monitor.poll() is None and not (
                pub.get_subscription_count() > 0 and node.count_publishers(health.topic) > 0):
            executor.spin_once(timeout_sec=0.05)
        subscribed = pub.get_subscription_count() > 0
        t_first = float(cycle[0, 0])
        w0 = time.monotonic() + 0.1
        cpu0 = _cpu_seconds(monitor.pid)
        for i in range(count if subscribed else 0):  # (nothing to stream to a monitor that never came)
            due = w0 + i * interval_s
            while (delay := due - time.monotonic()) > 0:
                executor.spin_once(timeout_sec=delay)
            index = np.arange(i * batch, (i + 1) * batch)
            rows = cycle[index % len(cycle)]
            rows[:, 0] = t_first + index / daq_hz
            pub.publish(float64_table_cdr(rows, "samples", spec.column_names))
        stream_end = time.monotonic()
        cpu1 = _cpu_seconds(monitor.pid)
        while time.monotonic() < stream_end + 2.0:  # the last rows
            executor.spin_once(timeout_sec=0.05)
        executor.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        os.sched_setaffinity(0, affinity)
        summary, monitor_error = _stop_monitor(monitor, monitor_err)
    lag = np.array([wall - (w0 + (t - t_first) / rate) for wall, t in arrivals])
    quarter = max(len(lag) // 4, 1)
    first, last = (float(np.median(lag[:quarter])), float(np.median(lag[-quarter:]))) if len(lag) else (None, None)
    taken = summary.get("messages")
    row = {"speed_rpm": speed_rpm, "rate": rate, "wall_s": count * interval_s, "simulated_s": count * batch / daq_hz,
           "monitor_cpu": monitor_cpu, "publisher_cpus": sorted(own_cpus), "subscribed": subscribed,
           "messages_published": count, "messages_taken": taken, "health_rows": summary.get("health_rows"),
           "monitor_error": monitor_error, "stream_wall_s": stream_end - w0,
           "monitor_busy_fraction": None if cpu0 is None or cpu1 is None or not subscribed
           else (cpu1 - cpu0) / (stream_end - w0),
           "lag_median_s": float(np.median(lag)) if len(lag) else None, "lag_max_s": float(lag.max()) if len(lag)
           else None, "lag_first_quarter_s": first, "lag_last_quarter_s": last}
    row["keeps_up"] = bool(subscribed and taken == count and len(lag) and last <= first + LIVE_LAG_GROWTH_S)
    if log:
        log(f"live stream at {rate:g}x real time, {speed_rpm:g} r/min, {row['wall_s']:.1f} wall s: {taken} of "
            f"{count} messages taken, health rows {row['health_rows']}; lag median "
            f"{_ms(row['lag_median_s'])}, first / last quarter {_ms(first)} / {_ms(last)}, largest "
            f"{_ms(row['lag_max_s'])}; the monitor on CPU {monitor_cpu}, busy {_percent(row['monitor_busy_fraction'])} "
            f"of the stream's wall time; keeps up: {row['keeps_up']}"
            + (f"; the monitor: {monitor_error}" if monitor_error else ""))
    return row


def _ms(seconds) -> str:
    return "-" if seconds is None else f"{seconds * 1e3:.1f} ms"


def _percent(fraction) -> str:
    return "-" if fraction is None else f"{fraction * 100:.0f} %"


def _paced_window(context, bag_dir, speed, wall_s, with_monitor: bool) -> dict:
    """One window of the node at real_time_factor 1 with its sensors on, with or without the monitor."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ..ros.node import GearboxSimNode

    monitor, monitor_err = _start_monitor() if with_monitor else (None, None)
    node = GearboxSimNode(context=context, parameter_overrides=[
        Parameter("bag_dir", value=bag_dir), Parameter("real_time_factor", value=1.0),
        Parameter("sensors.enabled", value=True), Parameter("load.speed_rpm", value=float(speed))])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    sensors = node._pubs[node.topics.one("sensors").topic]
    end = time.monotonic() + (60.0 if with_monitor else 1.0)  # (without: the same start-up second)
    while time.monotonic() < end and not (with_monitor and sensors.get_subscription_count() > 0):
        executor.spin_once(timeout_sec=0.05)
    node.worst_lag_s = 0.0  # from here on
    s0, w0 = node.session.time, time.monotonic()
    while time.monotonic() < w0 + wall_s:
        executor.spin_once(timeout_sec=0.05)
    row = {"monitor": with_monitor, "monitor_subscribed": sensors.get_subscription_count() > 0,
           "wall_s": time.monotonic() - w0, "sim_s": node.session.time - s0, "worst_lag_s": node.worst_lag_s,
           "chunk_s": node.session.chunk_duration}
    row["kept_pace"] = row["worst_lag_s"] <= row["chunk_s"] + 0.05  # as bench --node judges it
    node.finish("benchmark end", publish=True)
    executor.remove_node(node)
    node.destroy_node()
    if monitor is not None:
        summary, row["monitor_error"] = _stop_monitor(monitor, monitor_err)
        row["health_rows"] = summary.get("health_rows")
        row["monitor_skipped_messages"] = summary.get("skipped_messages")
    return row


def monitor_pacing(speeds=PACING_SPEEDS_RPM, wall_s: float = 4.0, log=print) -> list[dict]:
    """The node at real_time_factor 1 with its sensors on, without and then with ``gearbox-sim monitor``
    subscribed in another process, one after the other at each speed (so that the machine's load of the moment
    hits both): the node's largest lag behind the wall clock over ``wall_s`` (counted from the moment the
    monitor's subscription matched) and the health rows the monitor published. DDS on loopback."""
    import os
    import tempfile

    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from ..blas import one_blas_thread

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    out = []
    try:
        with tempfile.TemporaryDirectory() as bag_dir, one_blas_thread():
            for speed in speeds:
                row = {"speed_rpm": speed, "without_monitor": _paced_window(context, bag_dir, speed, wall_s, False),
                       "with_monitor": _paced_window(context, bag_dir, speed, wall_s, True)}
                out.append(row)
                if log:
                    a, b = row["without_monitor"], row["with_monitor"]
                    log(f"real_time_factor 1 at {speed:g} r/min, sensors on: worst lag without the monitor "
                        f"{a['worst_lag_s'] * 1e3:.1f} ms (kept pace: {a['kept_pace']}), with it "
                        f"{b['worst_lag_s'] * 1e3:.1f} ms (kept pace: {b['kept_pace']}; one chunk = "
                        f"{b['chunk_s'] * 1e3:.0f} ms); the monitor's health rows {b['health_rows']}"
                        + (f"; the monitor: {b['monitor_error']}" if b["monitor_error"] else ""))
    finally:
        rclpy.try_shutdown(context=context)
    return out
