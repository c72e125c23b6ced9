"""The output signals: one declaration of each channel's name, unit, group and column order.

The fast kernel writes its output rows in exactly this order (see ``solver/kernel.py``, which indexes columns
with the ``COL_*`` constants below); the ROS messages, the recordings and the analysis read the same table.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Channel:
    name: str
    unit: str
    group: str
    description: str


BEARING_NAMES = ("pinion_drive_end", "pinion_free_end", "wheel_drive_end", "wheel_free_end")

CHANNELS: tuple[Channel, ...] = (
    Channel("pinion_torsion", "rad", "torsional", "vibratory rotation of the pinion body about its axis"),
    Channel("wheel_torsion", "rad", "torsional", "vibratory rotation of the wheel body about its axis"),
    Channel("dte", "m", "torsional", "dynamic transmission error: mesh deflection along the line of action"),
    Channel("dte_rate", "m/s", "torsional", "time derivative of the dynamic transmission error"),
    *(Channel(f"{b}_{axis}", "m", "bearings", f"displacement of bearing '{b}' along {axis}")
      for b in BEARING_NAMES for axis in ("x", "y", "z")),
    Channel("mesh_force", "N", "mesh", "dynamic mesh force F_d along the contact normal (Eq. 7)"),
    Channel("mesh_force_x", "N", "mesh", "x component of the force of the pinion on the wheel (Eq. 9)"),
    Channel("mesh_force_y", "N", "mesh", "y component of the force of the pinion on the wheel (Eq. 9)"),
    Channel("mesh_force_z", "N", "mesh", "axial component of the force of the pinion on the wheel (Eq. 9)"),
    Channel("mesh_stiffness", "N/m", "mesh", "time-varying mesh stiffness k_m(t), before tooth separation"),
    Channel("backlash", "m", "mesh", "total tooth backlash b(t) = 2 b0 + Delta b (Eq. 11)"),
    Channel("centre_distance", "m", "mesh", "operating centre distance l(t) (Eq. 2)"),
    Channel("contact_state", "", "mesh", "0 separated, 1 drive-side contact, -1 back-side contact"),
    Channel("speed_rpm", "r/min", "operating", "pinion speed"),
    Channel("mesh_phase", "rad", "operating", "mesh phase, 2 pi per tooth pass"),
)

CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in CHANNELS)
CHANNEL_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHANNEL_NAMES)}
N_CHANNELS = len(CHANNELS)
GROUPS: dict[str, tuple[str, ...]] = {}
for _c in CHANNELS:
    GROUPS.setdefault(_c.group, ())
    GROUPS[_c.group] += (_c.name,)

# Column constants for the numba kernel (it cannot read the table above).
COL_PINION_TORSION = CHANNEL_INDEX["pinion_torsion"]
COL_WHEEL_TORSION = CHANNEL_INDEX["wheel_torsion"]
COL_DTE = CHANNEL_INDEX["dte"]
COL_DTE_RATE = CHANNEL_INDEX["dte_rate"]
COL_BEARING0 = CHANNEL_INDEX["pinion_drive_end_x"]
COL_MESH_FORCE = CHANNEL_INDEX["mesh_force"]
COL_MESH_STIFFNESS = CHANNEL_INDEX["mesh_stiffness"]
COL_BACKLASH = CHANNEL_INDEX["backlash"]
COL_CENTRE_DISTANCE = CHANNEL_INDEX["centre_distance"]
COL_CONTACT_STATE = CHANNEL_INDEX["contact_state"]
COL_SPEED = CHANNEL_INDEX["speed_rpm"]
COL_MESH_PHASE = CHANNEL_INDEX["mesh_phase"]
assert COL_MESH_FORCE == COL_BEARING0 + 12 and COL_MESH_STIFFNESS == COL_MESH_FORCE + 4
