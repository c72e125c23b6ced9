"""The nonlinear force law, written on a few physical projections of the state, and the output channels.

The mesh direction of Eq. 3 is linear in cos(phi) and sin(phi): V(phi) = cos(phi) A + sin(phi) B + C with
fixed 12-vectors A, B, C. So the force law needs only these projections of the displacement q:

    y = [A.q12, B.q12, C.q12, x, y, z of bearing 1..4, x2 - x1, y2 - y1]        (17 rows, ``N_PROJ``)

and returns generalised forces Q on the same rows; by virtual work the nodal forces are P^T Q and the modal
forces Phi^T P^T Q, where P (17 x n_dof) is :func:`projection_matrix`. The fast kernel holds R = P Phi (17 x
retained modes); the scipy reference applies P to the full state. Both call the one :func:`nonlinear_forces`.

The linear part (shafts, linear bearings, mean mesh stiffness along the nominal direction V0, Rayleigh damping)
is integrated by the caller, so Q is the remainder

    Q = Q_true(y, y', t) + (the linear springs the linear part already applied),

i.e. M q'' + C q' + K q = P0 + P^T Q reproduces Eq. 22 exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import signals as sg
from ..model import config as _config
from ..model import faults as _faults
from ..model import mesh as _mesh
from ..model import tvms as _tvms
from ..model.mesh import coupled_mesh_geometry, dead_zone, pressure_angle_terms
from ..model.tvms import tvms_shape
from ..numerics import drop_stale_cache

# Rows of the projection y (and of the generalised force Q). The rows that carry a force, and whose rates the
# law reads, come first (``N_FORCE_ROWS``); the centre-line offsets only move the mesh geometry.
Y_A, Y_B, Y_C, Y_BEARING, Y_DX, Y_DY = 0, 1, 2, 3, 15, 16
N_PROJ = 17
N_FORCE_ROWS = 15
PROJECTION_LABELS = ("mesh deflection (cos part)", "mesh deflection (sin part)", "mesh deflection (constant part)",
                     *(f"bearing {b} {a}" for b in sg.BEARING_NAMES for a in ("x", "y", "z")),
                     "centre-line offset x", "centre-line offset y")
# Layout of the float parameter vector ``mp`` (built by :func:`pack_mesh_parameters`).
(P_RB_SUM, P_L0_COS, P_L0_SIN, P_ALPHA0, P_INV_ALPHA0, P_DRIVE, P_COS_PHI0, P_SIN_PHI0, P_K_MEAN, P_K_AMP,
 P_C_MESH, P_B0, P_TE_AMP, P_TE_PHASE, P_CASE, P_COS_BB, P_SIN_BB, P_INV_L0, P_INV_L0_SQ) = range(19)
# The operating geometry near the nominal centre distance l0 as polynomials in s = u / U_MAX, u = l^2/l0^2 - 1
# (see :func:`geometry_polynomials`): l0/l, sin(alpha) and the involute change tan(alpha) - alpha - inv(alpha0).
GEOMETRY_U_MAX = 2.0e-3  # |u| covered by the polynomials: |l - l0| up to 1e-3 l0 (0.16 mm on the paper's gears,
                         # four times the static offset under the paper's load)
GEOMETRY_DEGREE = 7  # fixed: the polynomials are evaluated by the unrolled Estrin scheme of _poly7
P_POLY_L0_OVER_L = 19
P_POLY_SIN_ALPHA = P_POLY_L0_OVER_L + GEOMETRY_DEGREE + 1
P_POLY_INVOLUTE = P_POLY_SIN_ALPHA + GEOMETRY_DEGREE + 1
N_MESH_PARAMS = P_POLY_INVOLUTE + GEOMETRY_DEGREE + 1
# Layout of the diagnostics vector ``diag`` written by :func:`nonlinear_forces`.
(D_DELTA, D_DELTA_RATE, D_FORCE, D_STIFFNESS, D_BACKLASH, D_CENTRE, D_STATE, D_FX, D_FY, D_FZ, D_COS_PHI,
 D_SIN_PHI) = range(12)
N_DIAG = 12
CASE_COUPLED = _config.CASE_CODES["coupled"]


def mesh_direction_parts(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) with V(phi) = cos(phi) A + sin(phi) B + C, taken from the one definition of Eq. 3."""
    v0, v90, v180 = (model.mesh_direction_at(p) for p in (0.0, 0.5 * math.pi, math.pi))
    c = 0.5 * (v0 + v180)
    return v0 - c, v90 - c, c


def projection_matrix(model) -> np.ndarray:
    """P (N_PROJ x n_dof): y = P q."""
    a, b, c = mesh_direction_parts(model)
    P = np.zeros((N_PROJ, model.n_dof))
    g = model.gear_dofs
    P[Y_A, g], P[Y_B, g], P[Y_C, g] = a, b, c
    P[Y_DX, g[6]], P[Y_DX, g[0]] = 1.0, -1.0
    P[Y_DY, g[7]], P[Y_DY, g[1]] = 1.0, -1.0
    for j, dof in enumerate(model.bearing_dofs):
        P[Y_BEARING + j, dof] = 1.0
    return P


def torsion_matrix(model) -> np.ndarray:
    """(2 x n_dof) rows giving the pinion and wheel torsion (output channels only)."""
    T = np.zeros((2, model.n_dof))
    T[0, model.gear_dofs[5]] = 1.0
    T[1, model.gear_dofs[11]] = 1.0
    return T


def pack_mesh_parameters(model) -> np.ndarray:
    """Float parameter vector of the force law for a :class:`~gearbox_sim_node.model.assembly.GearboxModel`."""
    mesh = model.mesh
    mp = np.zeros(N_MESH_PARAMS)
    mp[P_RB_SUM] = mesh.rb1 + mesh.rb2
    mp[P_L0_COS] = mesh.centre_distance * math.cos(mesh.position_angle)
    mp[P_L0_SIN] = mesh.centre_distance * math.sin(mesh.position_angle)
    mp[P_ALPHA0] = mesh.pressure_angle
    mp[P_INV_ALPHA0] = _mesh.involute(mesh.pressure_angle)
    mp[P_DRIVE] = mesh.drive_sign
    phi0 = mesh.nominal_line_of_action_angle
    mp[P_COS_PHI0], mp[P_SIN_PHI0] = math.cos(phi0), math.sin(phi0)
    mp[P_K_MEAN], mp[P_K_AMP], mp[P_C_MESH] = mesh.stiffness_mean, mesh.stiffness_amplitude, mesh.damping
    mp[P_B0], mp[P_TE_AMP], mp[P_TE_PHASE] = mesh.half_backlash, mesh.te_amplitude, mesh.te_phase
    mp[P_CASE] = model.case_code
    mp[P_COS_BB], mp[P_SIN_BB] = math.cos(mesh.base_helix_angle), math.sin(mesh.base_helix_angle)
    l0 = mesh.centre_distance
    mp[P_INV_L0], mp[P_INV_L0_SQ] = 1.0 / l0, 1.0 / (l0 * l0)
    polys = geometry_polynomials(mp[P_RB_SUM] / l0, mp[P_INV_ALPHA0])
    for start, coefficients in zip((P_POLY_L0_OVER_L, P_POLY_SIN_ALPHA, P_POLY_INVOLUTE), polys):
        mp[start:start + GEOMETRY_DEGREE + 1] = coefficients
    return mp


def exact_geometry(u, cos_alpha0, inv_alpha0):
    """(l0/l, sin(alpha), tan(alpha) - alpha - inv(alpha0)) at u = l^2/l0^2 - 1 (arrays), from Eq. 2 and 10-11
    with cos(alpha) = (rb1 + rb2)/l, cos_alpha0 = (rb1 + rb2)/l0."""
    l0_over_l = 1.0 / np.sqrt(1.0 + u)
    cos_alpha = np.minimum(cos_alpha0 * l0_over_l, 1.0)
    sin_alpha = np.sqrt(1.0 - cos_alpha * cos_alpha)
    return l0_over_l, sin_alpha, sin_alpha / cos_alpha - np.arccos(cos_alpha) - inv_alpha0


def geometry_polynomials(cos_alpha0, inv_alpha0) -> list[np.ndarray]:
    """Power-series coefficients (lowest first, GEOMETRY_DEGREE + 1 each) in s = u / GEOMETRY_U_MAX of the three
    functions of :func:`exact_geometry`, by Chebyshev interpolation on |u| <= GEOMETRY_U_MAX. Why: near l0 they
    replace a square root, a division and an arccos on every step by three short polynomials; all three are
    analytic out to u = cos(alpha0)^2 - 1 (alpha = 0), far beyond the interval, so degree 7 reaches rounding
    level (tested against the exact formulas)."""
    polys = []
    for i in range(3):
        cheb = np.polynomial.chebyshev.chebinterpolate(
            lambda s: exact_geometry(s * GEOMETRY_U_MAX, cos_alpha0, inv_alpha0)[i], GEOMETRY_DEGREE)
        polys.append(np.polynomial.chebyshev.cheb2poly(cheb))
    return polys


@njit(cache=True, error_model="numpy", inline="always")
def _poly7(mp, start, s):
    """sum of mp[start + i] s^i, i = 0..7, by Estrin's scheme (three multiply-add levels instead of Horner's
    seven: the geometry is on the step's critical path)."""
    s2 = s * s
    low = (mp[start] + mp[start + 1] * s) + s2 * (mp[start + 2] + mp[start + 3] * s)
    high = (mp[start + 4] + mp[start + 5] * s) + s2 * (mp[start + 6] + mp[start + 7] * s)
    return low + (s2 * s2) * high


def pack_bearing_parameters(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stiffness, damping, clearance) of the 12 bearing translations; clearance 0 in the tooth-only case."""
    return model.bearing_translations()


@njit(cache=True, error_model="numpy", inline="always")
def nominal_mesh_deflection(y, cos_phi0, sin_phi0):
    """V0 . q12: the mesh deflection along the nominal line of action (where the linear part's mean mesh spring
    acts; also the kernel's implicit mesh coordinate), m."""
    return cos_phi0 * y[Y_A] + sin_phi0 * y[Y_B] + y[Y_C]


@njit(cache=True, error_model="numpy", inline="always")  # inlined into the kernel's step loop
def nonlinear_forces(y, yd, mesh_phase, mesh_omega, mp, table, bk, bc, bcl, Q, diag):
    """Remainder generalised forces ``Q`` (N_PROJ) for projections ``y`` and their rates ``yd``, healthy gears.

    mesh_phase: rad (2 pi per tooth pass); mesh_omega: rad/s. ``diag`` receives the mesh diagnostics.
    Rows Y_DX and Y_DY of ``yd`` are not read. (The fault terms are constants here, which the compiler folds:
    the healthy law is exactly the one without them.)"""
    faulty_forces(y, yd, mesh_phase, mesh_omega, mp, table, bk, bc, bcl, Q, diag, 1.0, 0.0, 0.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy", inline="always")  # inlined into the kernel's step loop
def faulty_forces(y, yd, mesh_phase, mesh_omega, mp, table, bk, bc, bcl, Q, diag, stiffness_factor, te_extra,
                  te_extra_rate, centre_dx, centre_dy):
    """:func:`nonlinear_forces` with the gear faults' terms (``model.faults.fault_state``): a factor on the mesh
    stiffness, an added transmission error (m) and its rate (m/s), and an offset of the centre line (m)."""
    te_arg = mesh_phase + mp[P_TE_PHASE]
    faulty_forces_at(y, yd, mp[P_TE_AMP] * math.sin(te_arg), mp[P_TE_AMP] * mesh_omega * math.cos(te_arg),
                     tvms_shape(table, mesh_phase), mp, bk, bc, bcl, Q, diag, stiffness_factor, te_extra,
                     te_extra_rate, centre_dx, centre_dy)


@njit(cache=True, error_model="numpy", inline="always")  # inlined into the kernel's step loop
def faulty_forces_at(y, yd, te, te_rate, stiffness_shape, mp, bk, bc, bcl, Q, diag, stiffness_factor, te_extra,
                     te_extra_rate, centre_dx, centre_dy):
    """:func:`faulty_forces` given the mesh phase's terms: the healthy transmission error (m) and its rate (m/s),
    and the unit TVMS shape (the kernel evaluates them once per step, at its end, for the law there, an event's
    second evaluation and the next step's mesh force)."""
    drive = mp[P_DRIVE]
    b0 = mp[P_B0]
    # Eq. 2: centre distance; Eq. 2, 6 and 10-11 in the coupled case: line of action and backlash follow it.
    dx = y[Y_DX] + centre_dx
    dy = y[Y_DY] + centre_dy
    cx = mp[P_L0_COS] + dx
    cy = mp[P_L0_SIN] + dy
    u = (dx * (2.0 * mp[P_L0_COS] + dx) + dy * (2.0 * mp[P_L0_SIN] + dy)) * mp[P_INV_L0_SQ]  # l^2/l0^2 - 1
    near = abs(u) <= GEOMETRY_U_MAX  # near l0: the polynomials of geometry_polynomials; farther: the formulas
    if near:
        s = u * (1.0 / GEOMETRY_U_MAX)
        inv_centre = _poly7(mp, P_POLY_L0_OVER_L, s) * mp[P_INV_L0]
        centre = (cx * cx + cy * cy) * inv_centre
    else:
        centre = math.sqrt(cx * cx + cy * cy)
        inv_centre = 1.0 / centre
    if int(mp[P_CASE]) == CASE_COUPLED:
        ca = mp[P_RB_SUM] * inv_centre  # cos(alpha(t))
        if near:
            sa = _poly7(mp, P_POLY_SIN_ALPHA, s)
            involute_change = _poly7(mp, P_POLY_INVOLUTE, s)
        else:
            ca, sa, inv_alpha = pressure_angle_terms(ca)
            involute_change = inv_alpha - mp[P_INV_ALPHA0]
        half_backlash, cphi, sphi = coupled_mesh_geometry(ca, sa, involute_change, cx * inv_centre,
                                                          cy * inv_centre, b0, mp[P_RB_SUM], drive)
    else:
        half_backlash = b0
        cphi = mp[P_COS_PHI0]
        sphi = mp[P_SIN_PHI0]
    # Eq. 4-5: deflection along the line of action, less the transmission error.
    delta = cphi * y[Y_A] + sphi * y[Y_B] + y[Y_C] - te - te_extra
    delta_rate = cphi * yd[Y_A] + sphi * yd[Y_B] + yd[Y_C] - te_rate - te_extra_rate
    k_m = (mp[P_K_MEAN] + mp[P_K_AMP] * stiffness_shape) * stiffness_factor
    # Eq. 7, 12, 14-15: dead zone, separation; damping acts while the teeth are in contact.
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
    k_lin = mp[P_K_MEAN] * nominal_mesh_deflection(y, mp[P_COS_PHI0], mp[P_SIN_PHI0])
    Q[Y_A] = -cphi * force + mp[P_COS_PHI0] * k_lin
    Q[Y_B] = -sphi * force + mp[P_SIN_PHI0] * k_lin
    Q[Y_C] = -force + k_lin
    Q[Y_DX] = 0.0
    Q[Y_DY] = 0.0
    # Eq. 20-21: bearing clearances (zero in the tooth-only case), damping while in contact.
    # The remainder is -k f(x) - c x' [contact] + k x = k clip(x, -b, b) - c x' [contact], written branch-free.
    for j in range(12):
        x = y[Y_BEARING + j]
        cl = bcl[j]
        inside = min(max(x, -cl), cl)
        contact = 1.0 if abs(x) > cl else 0.0
        Q[Y_BEARING + j] = bk[j] * inside - contact * bc[j] * yd[Y_BEARING + j]
    diag[D_DELTA] = delta
    diag[D_DELTA_RATE] = delta_rate
    diag[D_FORCE] = force
    diag[D_STIFFNESS] = k_m
    diag[D_BACKLASH] = 2.0 * half_backlash
    diag[D_CENTRE] = centre
    diag[D_STATE] = state
    diag[D_COS_PHI] = cphi
    diag[D_SIN_PHI] = sphi
    # Eq. 9 with the drive sign: the force of the pinion on the wheel is F_d n.
    diag[D_FX] = force * mp[P_COS_BB] * sphi
    diag[D_FY] = force * drive * mp[P_COS_BB] * cphi
    diag[D_FZ] = force * mp[P_SIN_BB]


@njit(cache=True, error_model="numpy")
def write_channels(y, torsion, diag, speed_rpm, mesh_phase, truth, table, i, c0):
    """Fill row ``i`` of ``table`` from column ``c0`` on with the channels (``signals.CHANNELS`` order); ``truth``
    is the fault state of ``model.faults.fault_state``. The row is addressed by index, not passed as a view: a
    view made per sample in the kernel's loop costs two atomic reference-count updates."""
    table[i, c0 + sg.COL_PINION_TORSION] = torsion[0]
    table[i, c0 + sg.COL_WHEEL_TORSION] = torsion[1]
    table[i, c0 + sg.COL_DTE] = diag[D_DELTA]
    table[i, c0 + sg.COL_DTE_RATE] = diag[D_DELTA_RATE]
    for j in range(12):
        table[i, c0 + sg.COL_BEARING0 + j] = y[Y_BEARING + j]
    table[i, c0 + sg.COL_MESH_FORCE] = diag[D_FORCE]
    table[i, c0 + sg.COL_MESH_FORCE + 1] = diag[D_FX]
    table[i, c0 + sg.COL_MESH_FORCE + 2] = diag[D_FY]
    table[i, c0 + sg.COL_MESH_FORCE + 3] = diag[D_FZ]
    table[i, c0 + sg.COL_MESH_STIFFNESS] = diag[D_STIFFNESS]
    table[i, c0 + sg.COL_BACKLASH] = diag[D_BACKLASH]
    table[i, c0 + sg.COL_CENTRE_DISTANCE] = diag[D_CENTRE]
    table[i, c0 + sg.COL_CONTACT_STATE] = diag[D_STATE]
    table[i, c0 + sg.COL_SPEED] = speed_rpm
    table[i, c0 + sg.COL_MESH_PHASE] = mesh_phase
    table[i, c0 + sg.COL_PINION_ANGLE] = truth[_faults.S_PINION_ANGLE]
    table[i, c0 + sg.COL_WHEEL_ANGLE] = truth[_faults.S_WHEEL_ANGLE]
    table[i, c0 + sg.COL_PINION_TOOTH] = truth[_faults.S_PINION_TOOTH]
    table[i, c0 + sg.COL_WHEEL_TOOTH] = truth[_faults.S_WHEEL_TOOTH]
    table[i, c0 + sg.COL_TOOTH_STIFFNESS_FACTOR] = truth[_faults.S_STIFFNESS_FACTOR]


# The force law compiles in the dead zone (model/mesh.py), the TVMS interpolation (model/tvms.py) and the case
# codes (model/config.py); the channel writer the layout of signals.py.
drop_stale_cache(nonlinear_forces, [__file__, _mesh.__file__, _tvms.__file__, _config.__file__])
drop_stale_cache(faulty_forces, [__file__, _mesh.__file__, _tvms.__file__, _config.__file__])
drop_stale_cache(faulty_forces_at, [__file__, _mesh.__file__, _tvms.__file__, _config.__file__])
drop_stale_cache(write_channels, [__file__, sg.__file__, _faults.__file__])


class ForceLaw:
    """Python-side bundle of the force-law arrays for a model (used by the reference path and tests)."""

    def __init__(self, model):
        self.mp = pack_mesh_parameters(model)
        self.table = np.ascontiguousarray(model.mesh.tvms_table, dtype=np.float64)
        self.bk, self.bc, self.bcl = pack_bearing_parameters(model)
        self.P = projection_matrix(model)
        self.T = torsion_matrix(model)
        self.diag = np.empty(N_DIAG)

    def generalised(self, y, yd, mesh_phase, mesh_omega):
        """Q for projections y, y' (and fills ``self.diag``)."""
        Q = np.empty(N_PROJ)
        nonlinear_forces(y, yd, mesh_phase, mesh_omega, self.mp, self.table, self.bk, self.bc, self.bcl, Q,
                         self.diag)
        return Q
