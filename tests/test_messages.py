"""The node's direct CDR writers against rclpy's own serialiser: same length, and rclpy reads back the same
message. (The padding bytes rclpy leaves are not initialised, so the bytes themselves differ only there; ours
are zero.)"""

from __future__ import annotations

import array

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from gearbox_sim_node import signals as sg
from gearbox_sim_node.ros.messages import (JOINT_NAMES, column_label, float64_table_cdr, joint_state_cdr, stamp,
                                           wrench_stamped_cdr)

NAMES = [c.name for c in sg.CHANNELS]


def float64_array(rows: np.ndarray, row_label: str, column_names) -> Float64MultiArray:
    """The reference: the same table built as an rclpy message object."""
    n, c = rows.shape
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=row_label, size=n, stride=n * c),
                      MultiArrayDimension(label=column_label(column_names), size=c, stride=c)]
    msg.data = array.array("d", rows.ravel())
    return msg


@pytest.mark.parametrize("n_rows", [1, 3, 1000])
@pytest.mark.parametrize("n_channels", [1, 2, 5, len(NAMES)])
@pytest.mark.parametrize("row_label", ["samples", "strobes", "x", "ab"])  # label lengths exercise the padding
def test_float64_table_matches_rclpy(n_rows, n_channels, row_label):
    rows = np.random.default_rng(n_rows * 100 + n_channels).standard_normal((n_rows, n_channels + 1))
    columns = ["time", *NAMES[:n_channels]]
    reference = float64_array(rows, row_label, columns)
    ours = float64_table_cdr(rows, row_label, columns)
    theirs = serialize_message(reference)
    assert len(ours) == len(theirs)
    assert ours[-rows.size * 8:] == theirs[-rows.size * 8:] == rows.astype("<f8").tobytes()
    assert deserialize_message(ours, Float64MultiArray) == reference


@pytest.mark.parametrize("t_ns", [0, 123_456_789_012, 5_000_000_001])
@pytest.mark.parametrize("frame_id", ["", "gearbox", "abc"])
def test_joint_state_and_wrench_match_rclpy(t_ns, frame_id):
    js = JointState()
    js.header.stamp, js.header.frame_id = stamp(t_ns), frame_id
    js.name, js.position, js.velocity = list(JOINT_NAMES), [0.1, -2e-5], [837.7, -200.1]
    ours = joint_state_cdr(t_ns, frame_id, JOINT_NAMES, (0.1, -2e-5), (837.7, -200.1))
    assert len(ours) == len(serialize_message(js)) and deserialize_message(ours, JointState) == js
    w = WrenchStamped()
    w.header.stamp, w.header.frame_id = stamp(t_ns), frame_id
    w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = 1.5, -2.0, 3e3
    ours = wrench_stamped_cdr(t_ns, frame_id, (1.5, -2.0, 3e3))
    assert len(ours) == len(serialize_message(w)) and deserialize_message(ours, WrenchStamped) == w
