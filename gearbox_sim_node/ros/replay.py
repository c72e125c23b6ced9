"""``gearbox-sim replay FILE``: republish a recording on its topics with the recorded timing and ``/clock``.

The topics are those recorded (the names as the node published them, e.g. ``/gb1/gearbox/torsional``), or,
with ``--namespace``, the node's topics moved into another namespace.

For users without rosbag2 (``ros2 bag play FILE`` does the same where rosbag2 is installed). The recorded CDR
bytes are published as they are (byte for byte); each topic gets the QoS it was recorded with; ``/clock``
carries the recorded log time of the messages (publish it yourself with ``--no-clock`` off if you need a
different clock).

A recording the node split into parts is played as one, given any of its parts: all of them in order
(:class:`~gearbox_sim_node.analysis.recording.RecordingReader`), on one timeline, so the pacing and ``/clock``
run on across the parts as they did when it was recorded. A set with a missing part is refused, or with
``allow_truncated`` played up to it with a warning, as the analysis does.
"""

from __future__ import annotations

import sys
import time
import warnings

import rclpy
import yaml
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..analysis.recording import RecordingReader, RecordingWarning
from ..record import RECORDING_METADATA, message_class
from ..record.layout import names_in_namespace
from ..record.topics import check_namespace
from . import messages as mb

CLOCK_TOPIC = "/clock"
CLOCK_HISTORY_DEPTH = 100


def recorded_qos(qos_yaml: str) -> QoSProfile:
    """The QoS of a channel's ``offered_qos_profiles`` (the first profile), reliable/volatile/10 if unreadable."""
    rel, dur, hist, depth = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, HistoryPolicy.KEEP_LAST, 10
    try:
        profiles = yaml.safe_load(qos_yaml) or []
        p = profiles[0] if profiles else {}
    except yaml.YAMLError:
        p = {}
    text = {k: str(v).lower() for k, v in p.items() if not isinstance(v, dict)}
    if text.get("reliability") in ("best_effort", "2"):
        rel = ReliabilityPolicy.BEST_EFFORT
    if text.get("durability") in ("transient_local", "1"):
        dur = DurabilityPolicy.TRANSIENT_LOCAL
    if text.get("history") in ("keep_all", "2"):
        hist = HistoryPolicy.KEEP_ALL
    if str(p.get("depth", "")).isdigit() and int(p["depth"]) > 0:
        depth = int(p["depth"])
    return QoSProfile(reliability=rel, durability=dur, history=hist, depth=depth)


def play(messages, publish, publish_clock=None, rate: float = 1.0, sleep=time.sleep, now=time.monotonic) -> int:
    """Publish ``messages`` ((topic, log_time_ns, data), in time order) with ``publish(topic, data)`` at the
    recorded timing scaled by ``rate`` (0: as fast as possible), one timeline from the first message: the
    wall time of each message is its log time since the first one over ``rate``. ``publish_clock(t_ns)`` before
    each new log time; the clock never steps back (a message stamped earlier than the clock, as where two parts
    of a split recording meet on one time, publishes no clock). Returns the number published."""
    count = 0
    t0_ns = wall0 = None
    last_clock = None
    for topic, t_ns, data in messages:
        if t0_ns is None:
            t0_ns, wall0 = t_ns, now()
        if rate > 0:
            delay = wall0 + (t_ns - t0_ns) / 1e9 / rate - now()
            if delay > 0:
                sleep(delay)
        if publish_clock is not None and (last_clock is None or t_ns > last_clock):
            publish_clock(t_ns)
            last_clock = t_ns
        publish(topic, data)
        count += 1
    return count


def wait_until_acknowledged(publishers, timeout_s: float, now=time.monotonic) -> list[str]:
    """Wait (up to ``timeout_s`` in all) until every reliable publisher's messages are acknowledged by all of its
    matched subscribers, so that nothing still being resent is dropped when the publishers go. Returns the topics
    that were not acknowledged in time (a best-effort publisher or one without subscribers never waits)."""
    end = now() + timeout_s
    late = []
    for pub in publishers:
        left_s = max(end - now(), 0.0)
        if not pub.wait_for_all_acked(Duration(nanoseconds=int(left_s * 1e9))):
            late.append(pub.topic_name)
    return late


def replay(path, rate: float = 1.0, clock: bool = True, wait_subscribers: int = 0, wait_timeout_s: float = 10.0,
           namespace: str | None = None, allow_truncated: bool = False, log=print,
           warn=lambda text: print(f"gearbox-sim: warning: {text}", file=sys.stderr)) -> int:
    """Publish every message of ``path`` (all the parts of a split recording, ``path`` any of them); returns the
    number published. ``rate`` scales the recorded timing (2 = twice as fast, 0 = as fast as possible);
    ``wait_subscribers`` waits (up to ``wait_timeout_s``) until each topic (and /clock) has that many subscribers before
    starting. ``namespace``: republish the node's topics there instead of where they were recorded
    (:func:`names_in_namespace`). A split set with a missing part: RecordingError, or with ``allow_truncated``
    the parts before it and ``warn`` saying so."""
    if not (rate >= 0.0 and rate < float("inf")):
        raise ValueError(f"--rate: got {rate!r}; accepted: a finite number >= 0 (0: as fast as possible)")
    if wait_subscribers < 0:
        raise ValueError(f"--wait-subscribers: got {wait_subscribers}; accepted: an int >= 0 (0: do not wait)")
    if namespace is not None:
        namespace = check_namespace("--namespace", namespace)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecordingWarning)
        reader = RecordingReader(path, allow_truncated=allow_truncated)
    for w in caught:
        if issubclass(w.category, RecordingWarning):
            warn(" ".join(str(w.message).split()))
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    names = {t: t for t in reader.topics} if namespace is None else names_in_namespace(
        list(reader.topics), reader.metadata.get(RECORDING_METADATA), namespace)
    rclpy.init()
    node = rclpy.create_node("gearbox_replay")
    count = 0
    try:
        pubs = {topic: node.create_publisher(message_class(info.msg_type), names[topic],
                                             recorded_qos(info.qos_profiles))
                for topic, info in reader.topics.items()}
        clock_pub = None
        if clock and CLOCK_TOPIC not in names.values():
            # reliable and deep enough that a subscriber whose side of discovery completes late is resent the ticks
            clock_pub = node.create_publisher(message_class("rosgraph_msgs/msg/Clock"), CLOCK_TOPIC,
                                              CLOCK_HISTORY_DEPTH)
        publishers = [*pubs.values(), *([clock_pub] if clock_pub is not None else [])]  # the clock's too
        if wait_subscribers > 0:
            end = time.monotonic() + wait_timeout_s
            while time.monotonic() < end and any(p.get_subscription_count() < wait_subscribers for p in publishers):
                time.sleep(0.05)
        if log:
            parts = f" in {len(reader.parts)} parts" if len(reader.parts) > 1 else ""
            log(f"replaying {reader.parts[0]}{parts}: {reader.message_count} messages on {len(pubs)} topics"
                + (" (truncated recording)" if reader.truncated else ""))

        def publish(topic, data):
            nonlocal count
            pubs[topic].publish(data)
            count += 1

        play(reader.messages(), publish, None if clock_pub is None else
             (lambda t_ns: clock_pub.publish(mb.clock_message(t_ns))), rate)
        ack_timeout_s = max(wait_timeout_s, 1.0)
        unacked = wait_until_acknowledged(publishers, ack_timeout_s)
        if unacked:
            warn(f"{len(unacked)} topic(s) not acknowledged by every subscriber within "
                 f"{ack_timeout_s:g} s: {', '.join(sorted(unacked))}")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        reader.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return count
