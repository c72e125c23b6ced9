"""The nonlinear force law at the 24 nonlinear DOFs, and the output channels computed from them.

Nonlinear DOF layout (``GearboxModel.nonlinear_dofs``): 0-11 the mesh element DOFs of Eq. 3, 12-23 x, y, z of
the four bearings. The linear part (shafts, linear bearings, mean mesh stiffness along the nominal direction,
Rayleigh damping) is integrated exactly by the caller; this module returns the remainder

    R = F_true(u, w, t) - ( -K_lin_nl u )

i.e. the true mesh and bearing forces (with their dampers) plus the linear springs that the linear part
already applied, so that M q'' + C q' + K q = P0 + R reproduces Eq. 22 exactly.

All functions are numba-compiled and shared by the fast kernel, the scipy reference and the tests.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import signals as sg
from ..model.mesh import backlash_change, dead_zone, fill_mesh_direction, operating_geometry

# Layout of the float parameter vector ``mp`` (built by :func:`pack_mesh_parameters`).
P_RB1, P_RB2, P_COS_BB, P_SIN_BB, P_L0, P_PHI0, P_ALPHA0, P_DRIVE, P_K_MEAN, P_K_AMP, P_C_MESH, P_B0, \
    P_TE_AMP, P_TE_PHASE, P_CASE = range(15)
N_MESH_PARAMS = 15
# Layout of the diagnostics vector ``diag`` written by :func:`nonlinear_forces`.
D_DELTA, D_DELTA_RATE, D_FORCE, D_STIFFNESS, D_BACKLASH, D_CENTRE, D_STATE, D_FX, D_FY, D_FZ, D_PHI = range(11)
N_DIAG = 11
N_NL = 24
CASE_TOOTH_ONLY, CASE_UNCOUPLED, CASE_COUPLED = 0, 1, 2


def pack_mesh_parameters(model) -> np.ndarray:
    """Float parameter vector of the force law for a :class:`~gearbox_sim_node.model.assembly.GearboxModel`."""
    mesh = model.mesh
    mp = np.zeros(N_MESH_PARAMS)
    mp[P_RB1], mp[P_RB2] = mesh.rb1, mesh.rb2
    mp[P_COS_BB], mp[P_SIN_BB] = math.cos(mesh.base_helix_angle), math.sin(mesh.base_helix_angle)
    mp[P_L0], mp[P_PHI0], mp[P_ALPHA0] = mesh.centre_distance, mesh.position_angle, mesh.pressure_angle
    mp[P_DRIVE] = mesh.drive_sign
    mp[P_K_MEAN], mp[P_K_AMP], mp[P_C_MESH] = mesh.stiffness_mean, mesh.stiffness_amplitude, mesh.damping
    mp[P_B0], mp[P_TE_AMP], mp[P_TE_PHASE] = mesh.half_backlash, mesh.te_amplitude, mesh.te_phase
    mp[P_CASE] = model.case_code
    return mp


def pack_bearing_parameters(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stiffness, damping, clearance) of the 12 bearing translations; clearance 0 in the tooth-only case."""
    b = model.bearing
    k = np.tile(b.translational_stiffness, 4)
    c = np.full(12, b.damping)
    cl = np.tile(b.translational_clearance, 4)
    if model.case == "tooth_only":
        cl[:] = 0.0
    return k, c, cl


@njit(cache=True)
def tvms_shape(table, phase):
    """Periodic linear interpolation of the unit TVMS shape at mesh phase ``phase`` (rad)."""
    n = table.shape[0]
    x = phase / (2.0 * math.pi)
    x = (x - math.floor(x)) * n
    i = int(x)
    if i >= n:
        i = n - 1
    frac = x - i
    j = i + 1
    if j == n:
        j = 0
    return table[i] + frac * (table[j] - table[i])


@njit(cache=True)
def nonlinear_forces(u, w, mesh_phase, mesh_omega, mp, v0, table, bk, bc, bcl, v_scratch, out, diag):
    """Remainder forces ``out`` (24) at the nonlinear DOFs for displacements ``u`` and velocities ``w`` (24).

    mesh_phase: rad (2 pi per tooth pass); mesh_omega: rad/s. ``diag`` receives the mesh diagnostics."""
    case = int(mp[P_CASE])
    rb1 = mp[P_RB1]
    rb2 = mp[P_RB2]
    drive = mp[P_DRIVE]
    b0 = mp[P_B0]
    # Eq. 2: centre distance and line-of-action angle from the gear centres' motion.
    centre, alpha, phi = operating_geometry(u[6] - u[0], u[7] - u[1], mp[P_L0], mp[P_PHI0], rb1 + rb2, drive)
    if case == CASE_COUPLED:
        half_backlash = b0 + 0.5 * backlash_change(rb1, rb2, centre, mp[P_ALPHA0])  # Eq. 10-11: b(t)/2
    else:
        phi = mp[P_ALPHA0] - drive * mp[P_PHI0]
        half_backlash = b0
    if half_backlash < 0.0:
        half_backlash = 0.0
    fill_mesh_direction(phi, drive, mp[P_COS_BB], mp[P_SIN_BB], rb1, rb2, v_scratch)
    # Eq. 4-5: deflection along the line of action, less the transmission error.
    te_arg = mesh_phase + mp[P_TE_PHASE]
    delta = -mp[P_TE_AMP] * math.sin(te_arg)
    delta_rate = -mp[P_TE_AMP] * mesh_omega * math.cos(te_arg)
    lin = 0.0
    for j in range(12):
        delta += v_scratch[j] * u[j]
        delta_rate += v_scratch[j] * w[j]
        lin += v0[j] * u[j]
    k_m = mp[P_K_MEAN] + mp[P_K_AMP] * tvms_shape(table, mesh_phase)
    # Eq. 7, 12, 14-15: dead zone, contact-only damping, separation.
    f = dead_zone(delta, half_backlash)
    if f > 0.0:
        state = 1.0
        force = k_m * f + mp[P_C_MESH] * delta_rate
    elif f < 0.0:
        state = -1.0
        force = k_m * f + mp[P_C_MESH] * delta_rate
    else:
        state = 0.0
        force = 0.0
    k_lin = mp[P_K_MEAN] * lin
    for j in range(12):
        out[j] = -v_scratch[j] * force + v0[j] * k_lin
    # Eq. 20-21: bearing clearances (zero in the tooth-only case), damping while in contact.
    for j in range(12):
        x = u[12 + j]
        fx = dead_zone(x, bcl[j])
        if fx != 0.0:
            out[12 + j] = -bk[j] * fx - bc[j] * w[12 + j] + bk[j] * x
        else:
            out[12 + j] = bk[j] * x
    diag[D_DELTA] = delta
    diag[D_DELTA_RATE] = delta_rate
    diag[D_FORCE] = force
    diag[D_STIFFNESS] = k_m
    diag[D_BACKLASH] = 2.0 * half_backlash
    diag[D_CENTRE] = centre
    diag[D_STATE] = state
    # Eq. 9 (with the drive sign): force of the pinion on the wheel is -V2 F_d = +F_d n.
    diag[D_FX] = -v_scratch[6] * force
    diag[D_FY] = -v_scratch[7] * force
    diag[D_FZ] = -v_scratch[8] * force
    diag[D_PHI] = phi


@njit(cache=True)
def write_channels(u, diag, speed_rpm, mesh_phase, row):
    """Fill one output row (``signals.CHANNELS`` order) from the nonlinear DOFs and the mesh diagnostics."""
    row[sg.COL_PINION_TORSION] = u[5]
    row[sg.COL_WHEEL_TORSION] = u[11]
    row[sg.COL_DTE] = diag[D_DELTA]
    row[sg.COL_DTE_RATE] = diag[D_DELTA_RATE]
    for j in range(12):
        row[sg.COL_BEARING0 + j] = u[12 + j]
    row[sg.COL_MESH_FORCE] = diag[D_FORCE]
    row[sg.COL_MESH_FORCE + 1] = diag[D_FX]
    row[sg.COL_MESH_FORCE + 2] = diag[D_FY]
    row[sg.COL_MESH_FORCE + 3] = diag[D_FZ]
    row[sg.COL_MESH_STIFFNESS] = diag[D_STIFFNESS]
    row[sg.COL_BACKLASH] = diag[D_BACKLASH]
    row[sg.COL_CENTRE_DISTANCE] = diag[D_CENTRE]
    row[sg.COL_CONTACT_STATE] = diag[D_STATE]
    row[sg.COL_SPEED] = speed_rpm
    row[sg.COL_MESH_PHASE] = mesh_phase


class ForceLaw:
    """Python-side bundle of the force-law arrays for a model (used by the reference path and tests)."""

    def __init__(self, model):
        self.mp = pack_mesh_parameters(model)
        self.v0 = model.mesh.nominal_direction.copy()
        self.table = np.ascontiguousarray(model.mesh.tvms_table, dtype=np.float64)
        self.bk, self.bc, self.bcl = pack_bearing_parameters(model)
        self.scratch = np.empty(12)
        self.diag = np.empty(N_DIAG)

    def __call__(self, u, w, mesh_phase, mesh_omega, out=None):
        out = np.empty(N_NL) if out is None else out
        nonlinear_forces(u, w, mesh_phase, mesh_omega, self.mp, self.v0, self.table, self.bk, self.bc, self.bcl,
                         self.scratch, out, self.diag)
        return out
