"""``gearbox-sim monitor``: a condition-monitoring subscriber in its own process.

It subscribes to the batched topic that carries the chosen housing accelerometer and both tachometers
(``gearbox/sensors`` in the package's topic map), feeds each message's rows to an
:class:`~gearbox_sim_node.analysis.condition.ConditionMonitor` (the same computation as the offline
``gearbox-analyze condition``) and publishes, per revolution of each shaft, the indicator rows on the map's
``health`` topic (a Float64MultiArray table, columns ``signals.HEALTH_COLUMNS``) and, after each message that
brought new rows, the level of each shaft against the healthy baseline on the ``health_status`` topic (a
DiagnosticArray). A message it cannot read (another column layout, malformed bytes) is skipped with one
warning; the monitor keeps running. A jump back in time (the node reset) or a gap restarts the revolution
tracking (the TSA and the baseline are kept).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..analysis.condition import (ERROR_SIGMAS, INDICATORS, SHAFTS, WARN_SIGMAS, Baseline, ConditionMonitor,
                                  MonitorSettings, warm_up)
from ..model.config import ConfigError
from ..record import message_class
from ..record.cdr import decode_table, float64_table_cdr, time_ns
from ..record.topics import load_topics
from .. import signals as sg
from .messages import status_message
from .node import qos_profile

LEVEL_NAMES = ("ok", "warn", "error")
STATUS_MIN_PERIOD_S = 0.1  # wall time between two DiagnosticArrays at most every this often
# Health rows wait at most this wall time to go out together: at 1x real time a sensor message comes every 50 ms
# and each brings its rows at once; at 20x, 400 messages a second would otherwise mean 400 small publications.
ROWS_MIN_PERIOD_S = 0.05
NO_PUBLISHER_WAIT_S = 3.0  # wall time for discovery before a missing sensors publisher is reported (once)
HEALTH_COLUMNS = tuple(c.name for c in sg.HEALTH_COLUMNS)


def message_executor():
    """rclpy's EventsExecutor where this rclpy has it, else a SingleThreadedExecutor. At 20x real time the
    monitor takes 400 sensor messages a second, and on this path the Python executor's wait-set rebuilding per
    message costs as much as a revolution's indicators (docs/performance.md, the condition monitor)."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor()
    return EventsExecutor()


def sensor_topic(topics, channels) -> object:
    """The sensors (or batched) entry of the topic map that carries every one of ``channels``; ConfigError
    otherwise."""
    for spec in topics.of_kind("sensors") + topics.of_kind("batched"):
        if set(channels) <= set(spec.channels):
            return spec
    raise ConfigError(f"topics file {topics.path}: no sensors topic carries {', '.join(channels)}; accepted: a "
                      f"map with the sensors group (gearbox/sensors) or a batched entry listing those channels")


class MonitorCore:
    """The ROS-free part of the monitor: bytes of a sensor message in, health rows and status entries out."""

    def __init__(self, teeth, settings: MonitorSettings, baseline: Baseline | None = None):
        self.monitor = ConditionMonitor(teeth, settings, baseline)
        self.channels = self.monitor.required_channels
        self.messages = 0
        self.skipped_messages = 0
        self.restarts = 0
        self.rows = {s: 0 for s in SHAFTS}
        self.last_warning = ""
        self._last_time: float | None = None
        self._period: float | None = None

    def take(self, data: bytes) -> np.ndarray | None:
        """The health rows (n, len(HEALTH_COLUMNS)) a sensor message brings (None: none, or a skipped message)."""
        try:
            names, table = decode_table(data)
            idx = [names.index(c) for c in ("time", *self.channels)]
        except ValueError as exc:
            self.skipped_messages += 1
            self.last_warning = f"skipped a sensor message: {' '.join(str(exc).split())}"
            return None
        self.messages += 1
        t = table[:, idx[0]]
        if not len(t):
            return None
        self._check_continuity(t)
        rows = self.monitor.feed(t, {c: table[:, i] for c, i in zip(self.channels, idx[1:])})
        for r in rows:
            self.rows[SHAFTS[int(r[1])]] += 1
        return np.array(rows) if rows else None

    def _check_continuity(self, t: np.ndarray) -> None:
        if self._period is None and len(t) > 1:
            self._period = float(t[1] - t[0])
        if self._last_time is not None and self._period:
            step = t[0] - self._last_time
            if step <= 0 or step > 1.5 * self._period:  # the node was reset, or samples were lost
                self.restarts += 1
                self.monitor.restart_tracking()
        self._last_time = float(t[-1])

    def status_entries(self) -> list[dict]:
        out = []
        b = self.monitor.baseline
        for shaft in SHAFTS:
            h = self.monitor.health[shaft]
            values: dict = {"revolutions_indicated": self.rows[shaft],
                            "degenerate_revolutions": self.monitor.skipped[shaft]}
            if h.row is not None:
                values |= {name: float(v) for name, v in zip(HEALTH_COLUMNS[2:], h.row[2:])}
            if h.learning or b is None or shaft not in b.mean:
                need = self.monitor.settings.baseline_revolutions
                level, message = "ok", f"learning the healthy baseline ({self.rows[shaft]} of {need} revolutions)"
            else:
                level = LEVEL_NAMES[h.level]
                message = ("beyond the healthy baseline: " + ", ".join(h.beyond)) if h.beyond else \
                    "within the healthy baseline"
                warn, error = b.thresholds(shaft, WARN_SIGMAS), b.thresholds(shaft, ERROR_SIGMAS)
                for i, name in enumerate(INDICATORS):
                    values[f"{name}_warn"], values[f"{name}_error"] = float(warn[i]), float(error[i])
            out.append({"name": f"gearbox_monitor: {shaft}", "level": level, "message": message,
                        "values": values})
        return out


def run_monitor(teeth, settings: MonitorSettings, baseline: Baseline | None = None, duration_s: float | None = None,
                topics_file=None, namespace: str = "/", log=print) -> dict:
    """Monitor the node in ``namespace`` for ``duration_s`` wall seconds (None: until interrupted); returns a
    summary of what was seen and published."""
    topics = load_topics(topics_file, namespace)
    health, health_status = topics.optional("health"), topics.optional("health_status")
    if health is None or health_status is None:
        raise ConfigError(f"topics file {topics.path}: no {'health' if health is None else 'health_status'} entry; "
                          f"accepted: a map with entries of kind health and health_status (see msg_configs/"
                          f"topics.yaml)")
    core = MonitorCore(teeth, settings, baseline)
    source = sensor_topic(topics, core.channels)
    warm_up(core.monitor.teeth, settings)  # the numba functions loaded before the first message, not during it
    rclpy.init()
    node = rclpy.create_node("gearbox_monitor")
    pub_rows = node.create_publisher(message_class(health.msg_type), health.topic, qos_profile(health.qos))
    pub_status = node.create_publisher(message_class(health_status.msg_type), health_status.topic,
                                       qos_profile(health_status.qos))
    last_status, last_rows = [0.0], [0.0]
    pending: list[np.ndarray] = []  # health rows not yet published
    warned = [""]

    def publish_pending(now: float) -> None:
        last_rows[0] = now
        rows = np.concatenate(pending)
        pending.clear()
        pub_rows.publish(float64_table_cdr(rows, "revolutions", HEALTH_COLUMNS))
        if now - last_status[0] >= STATUS_MIN_PERIOD_S:
            last_status[0] = now
            pub_status.publish(status_message(time_ns(float(rows[-1, 0])), core.status_entries()))

    def on_sensors(data) -> None:
        rows = core.take(bytes(data))
        if core.last_warning and core.last_warning != warned[0]:
            warned[0] = core.last_warning
            node.get_logger().warning(core.last_warning)
        if rows is None:
            return
        pending.append(rows)
        now = time.monotonic()
        if now - last_rows[0] >= ROWS_MIN_PERIOD_S:
            publish_pending(now)

    qos = qos_profile(dataclasses.replace(source.qos, depth=max(100, source.qos.depth)))  # room for bursts
    node.create_subscription(message_class(source.msg_type), source.topic, on_sensors, qos, raw=True)
    log(f"gearbox-sim monitor: {settings.channel} and the tachometers from {source.topic}; health on "
        f"{health.topic} and {health_status.topic}")
    executor = message_executor()
    executor.add_node(node)
    try:
        start = time.monotonic()
        end = None if duration_s is None else start + duration_s
        publisher_checked = False
        while end is None or time.monotonic() < end:
            executor.spin_once(timeout_sec=ROWS_MIN_PERIOD_S)
            if pending and time.monotonic() - last_rows[0] >= ROWS_MIN_PERIOD_S:  # the stream paused or ended
                publish_pending(time.monotonic())
            if not publisher_checked and time.monotonic() - start >= NO_PUBLISHER_WAIT_S:
                publisher_checked = True  # a node started later is still heard; this only says why nothing comes
                if core.messages == 0 and node.count_publishers(source.topic) == 0:
                    node.get_logger().warning(
                        f"no node publishes {source.topic} (is gearbox-sim-node running in namespace {namespace} "
                        f"in this ROS_DOMAIN_ID, with sensors.enabled true and model.fidelity fe?)")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if pending and rclpy.ok():
            publish_pending(time.monotonic())  # the last rows (after SIGINT the context may be gone already)
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    b = core.monitor.baseline
    return {"source": source.topic, "health_topic": health.topic, "status_topic": health_status.topic,
            "channel": settings.channel, "messages": core.messages, "skipped_messages": core.skipped_messages,
            "tracking_restarts": core.restarts, "health_rows": core.rows,
            "degenerate_revolutions": core.monitor.skipped,
            "levels": {s: ("learning" if core.monitor.health[s].learning else LEVEL_NAMES[core.monitor.health[s].level])
                       for s in SHAFTS},
            "baseline": b.as_dict() if b is not None else None}
