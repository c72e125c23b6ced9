"""The fast stepping kernel: exact modal propagation with the nonlinear forces at their physical DOFs.

One call advances ``n_samples`` output samples of ``substeps`` steps each, over preallocated arrays, with the
pinion speed ramping linearly across the call. Each step evaluates the nonlinear force law once, at its end,
which serves its contact events, its strobe and the next step's start (again at a step's start while the speed
ramps); an output row is the state at the start of its sample interval. Poincare strobe rows are written at
every instant the mesh phase crosses a multiple of 2 pi, with the modal state interpolated inside the step by
cubic Hermite interpolation.

The scheme, per step h: every retained mode is propagated exactly under a force that is a polynomial in time.
The explicit remainder of the force law is the exponential Adams-Bashforth 3 extrapolation of its last three
values, but for the mesh force while the teeth touch: its stiffness k(t) and transmission error e(t) are known
functions of time, with corners, so the gap it acts on (smooth) is extrapolated instead, and the force is formed
from it with the exact k, e and e' at the step's start, middle and end (the parabola through the three). The
springs the force law cancels (a separated mesh, a bearing inside its clearance) are implicit, as the parabola
through their values at t_k-1, t_k and t_k+1. A step in which a contact began or ended is corrected for the force
it left out after the crossing (see the contact events in run_chunk). Measured on the paper's model, the Poincare
points then converge at third order in h, in impacting regimes too; without the correction, at first order.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.tvms import tvms_shape
from ..numerics import CACHE_LINE_BYTES, drop_stale_cache, hermite_slope_weights, hermite_weights
from .forces import (
    D_BACKLASH,
    D_COS_PHI,
    D_DELTA,
    D_DELTA_RATE,
    D_FORCE,
    D_SIN_PHI,
    D_STATE,
    D_STIFFNESS,
    N_DIAG,
    N_FORCE_ROWS,
    N_PROJ,
    P_C_MESH,
    P_COS_PHI0,
    P_K_AMP,
    P_K_MEAN,
    P_SIN_PHI0,
    P_TE_AMP,
    P_TE_PHASE,
    Y_A,
    Y_B,
    Y_BEARING,
    Y_C,
    Y_DX,
    Y_DY,
    faulty_forces,
    faulty_forces_at,
    nominal_mesh_deflection,
    nonlinear_forces,
    write_channels,
)
from ..model.faults import (
    F_HUNTING,
    N_FAULT_STATE,
    S_CENTRE_DX,
    S_CENTRE_DY,
    S_STIFFNESS_FACTOR,
    S_TE,
    S_TE_RATE,
    fault_state,
    gear_angles,
)

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_BOUND = 2
STATUS_STROBE_OVERFLOW = 3
# Which of the springs that the force law cancels run implicitly (run_chunk's ``implicit``). The mesh's is stiff
# (its mean stiffness is in the linear part); the bearings' are as accurate explicit at the default step and
# cheaper (docs/solver.md has the measurements).
IMPLICIT_NONE = 0
IMPLICIT_MESH = 1
IMPLICIT_ALL = 2
TWO_PI = 2.0 * math.pi
# Columns of the per-step capture for the sensors: x, y of each bearing's journal (4 x 2, signals.BEARING_NAMES
# order), then their velocities, then the rotation (mesh periods, modulo the hunting period).
N_CAPTURE_BEARINGS = 8
C_ROTATION = 2 * N_CAPTURE_BEARINGS
N_CAPTURE = C_ROTATION + 1
# Columns of the mesh's history (run_chunk's ``mesh_history``: the last step's and the one before, at their
# starts): the deflection along the line of action with the transmission error added back (m), its rate (m/s),
# half the backlash (m), and the mesh force's share of that step's explicit modal force along the nominal line of
# action (N; zero where the teeth were apart).
M_DEFLECTION, M_RATE, M_HALF_BACKLASH, M_FORCE = range(4)
N_MESH_HISTORY = 4


# The projections are computed four rows at a time so that each pass over the modal vectors feeds eight
# independent sums (one load of eta and eta' serves four rows); rows 0..15 hold every force-carrying row.
N_BLOCKED_ROWS = 16
assert N_FORCE_ROWS <= N_BLOCKED_ROWS and Y_DX < N_BLOCKED_ROWS and Y_DY == N_BLOCKED_ROWS == N_PROJ - 1


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _project(rows, vrows, eta, eta_dot, y, yd):
    """y = R eta over all rows and y' = V eta' over the blocked rows (the rate of row Y_DY is never read); V is R
    but for the bearings' rates, which read the dynamic modes only (see Simulator: the static-correction modes)."""
    nm = eta.shape[0]
    for b in range(N_BLOCKED_ROWS // 4):
        r = 4 * b
        s0 = s1 = s2 = s3 = 0.0
        w0 = w1 = w2 = w3 = 0.0
        for i in range(nm):
            e = eta[i]
            d = eta_dot[i]
            s0 += rows[r, i] * e
            s1 += rows[r + 1, i] * e
            s2 += rows[r + 2, i] * e
            s3 += rows[r + 3, i] * e
            w0 += vrows[r, i] * d
            w1 += vrows[r + 1, i] * d
            w2 += vrows[r + 2, i] * d
            w3 += vrows[r + 3, i] * d
        y[r], y[r + 1], y[r + 2], y[r + 3] = s0, s1, s2, s3
        yd[r], yd[r + 1], yd[r + 2], yd[r + 3] = w0, w1, w2, w3
    s = 0.0
    for i in range(nm):
        s += rows[Y_DY, i] * eta[i]
    y[Y_DY] = s
    yd[Y_DY] = 0.0


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _modal_force(rows, Q, g_static, ring, k):
    """ring[k] = g_static + R^T Q over the blocked rows (Q is zero on the others), four rows per pass."""
    nm = g_static.shape[0]
    for i in range(nm):
        ring[k, i] = g_static[i]
    for b in range(N_BLOCKED_ROWS // 4):
        r = 4 * b
        q0, q1, q2, q3 = Q[r], Q[r + 1], Q[r + 2], Q[r + 3]
        for i in range(nm):
            ring[k, i] += rows[r, i] * q0 + rows[r + 1, i] * q1 + rows[r + 2, i] * q2 + rows[r + 3, i] * q3


@njit(cache=True, error_model="numpy", inline="always")
def _check(y, yd, bound):
    """Index of the first projection that is non-finite or beyond its ``bound[r]`` (-1: all fine); status."""
    fine = True
    for r in range(y.shape[0]):  # branch-free first pass (a NaN fails both comparisons)
        fine &= (abs(y[r]) <= bound[r]) & (abs(yd[r]) < math.inf)
    if fine:
        return -1, STATUS_OK
    for r in range(y.shape[0]):
        if not (math.isfinite(y[r]) and math.isfinite(yd[r])):
            return r, STATUS_NONFINITE
        if abs(y[r]) > bound[r]:
            return r, STATUS_BOUND
    return -1, STATUS_OK


@njit(cache=True, error_model="numpy", inline="always")
def _torsion(trows, eta, out):
    for r in range(2):
        s = 0.0
        for i in range(eta.shape[0]):
            s += trows[r, i] * eta[i]
        out[r] = s


@njit(cache=True, error_model="numpy")
def _solve_small(A, b, n):
    """Solve the leading n x n block of A x = b in place (Gaussian elimination, partial pivoting); x -> b."""
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for k in range(n):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for k in range(c, n):
                A[r, k] -= f * A[c, k]
            b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        s = b[c]
        for k in range(c + 1, n):
            s -= A[c, k] * b[k]
        b[c] = s / A[c, c]


@njit(cache=True, error_model="numpy", inline="always")
def _implicit_force(act, n_act, kappa, z, irows, out):
    """Modal force of the implicit springs: out = sum over the active c of kappa_c z_c rho_c."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    for a in range(n_act):
        c = act[a]
        kz = kappa[c] * z[c]
        for i in range(out.shape[0]):
            out[i] += kz * irows[c, i]


# Adams-Bashforth weights of the explicit force's polynomial g(s) = g_k + b1 s + b2 s^2 over a step (s = t/h):
# b1 = B1[n, 0] g_k + B1[n, 1] g_k-1 + B1[n, 2] g_k-2 and b2 likewise, with n = 0, 1, 2 earlier forces at hand
# (order n + 1).
AB_B1 = np.array([[0.0, 0.0, 0.0], [1.0, -1.0, 0.0], [1.5, -2.0, 0.5]])
AB_B2 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, -1.0, 0.5]])


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _advance(eta, eta_dot, ring, cur, prev, prev2, history, irows, c, a, b, E, G, u1, u2):
    """One exponential Adams-Bashforth step of every mode, in place, and rho . eta at its end.

    The explicit modal force (ring[cur]; ring[prev], ring[prev2] at the two steps before) is extrapolated from its
    history (``history`` earlier forces: order history + 1); u1 and u2 are added to its s and s^2 coefficients
    along the nominal line of action's modal vector irows[0] (the mesh force's polynomial less its extrapolated
    share: _mesh_force_polynomial). The implicit springs' force is the parabola through
    kappa z at t_k-1, t_k and t_k+1; its known part, with one active spring along the modal vector rho =
    irows[c] (a = kappa z_k, b = kappa z_k-1; zero with none), enters as
    rho (a (1 - s^2) + b (s^2 - s) / 2), and the caller adds the part of z_k+1."""
    p0, p1, p2 = AB_B1[history, 0], AB_B1[history, 1], AB_B1[history, 2]
    r0, r1, r2 = AB_B2[history, 0], AB_B2[history, 1], AB_B2[history, 2]
    i1 = -0.5 * b
    i2 = 0.5 * b - a
    s = 0.0
    for i in range(eta.shape[0]):
        q = eta[i]
        v = eta_dot[i]
        w = irows[c, i]
        m0 = irows[0, i]
        ge = ring[cur, i]
        gp = ring[prev, i]
        gp2 = ring[prev2, i]
        g0 = ge + a * w
        g1 = p0 * ge + p1 * gp + p2 * gp2 + i1 * w + u1 * m0
        g2 = r0 * ge + r1 * gp + r2 * gp2 + i2 * w + u2 * m0
        x = E[0, i] * q + E[1, i] * v + G[0, i] * g0 + G[1, i] * g1 + G[4, i] * g2
        eta[i] = x
        eta_dot[i] = E[2, i] * q + E[3, i] * v + G[2, i] * g0 + G[3, i] * g1 + G[5, i] * g2
        s += w * x
    return s


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _add_implicit(eta, eta_dot, gi, gim, G):
    """The known part of several implicit springs' force (modal vectors gi = sum kappa z_k rho and gim = sum
    kappa z_k-1 rho): the response to gi (1 - s^2) + gim (s^2 - s) / 2."""
    for i in range(eta.shape[0]):
        g2 = 0.5 * gim[i] - gi[i]
        eta[i] += G[0, i] * gi[i] - 0.5 * G[1, i] * gim[i] + G[4, i] * g2
        eta_dot[i] += G[2, i] * gi[i] - 0.5 * G[3, i] * gim[i] + G[5, i] * g2


@njit(cache=True, error_model="numpy", inline="always")
def _crossing_fraction(g_start, g_end):
    """The fraction of a step at which a gap that changed sign over it, g_start -> g_end, is zero (linear)."""
    return min(max(g_start / (g_start - g_end), 0.0), 1.0)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _event_place(table, theta, step):
    """Where an event at the step fraction ``theta`` falls in the event table ``table`` (J intervals): the interval
    j, the weight w of its end point, and the time left in the step after the event, tau (s)."""
    n = table.shape[0] - 1
    x = (1.0 - theta) * n
    j = min(int(x), n - 1)
    return j, x - j, (1.0 - theta) * step


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _event_correction(table, theta, step, jump, slope, curvature, rows, r0, r1, c0, c1, c2, eta, eta_dot, ring,
                      k, kp, move_last):
    """A contact event inside a step, at its fraction ``theta``: the generalised force that the step left out,
    dQ(t') = -(jump + slope t' + curvature t'^2) d on the direction d = c0 row r0 + c1 row r0+1 + c2 row r1 (t':
    time since the event), acted over the last (1 - theta) h. Its response at the step's end is added to the
    state, and the explicit modal forces that the next steps extrapolate are moved onto the new law: the step's
    own (ring[k]) by dQ(-theta h) and, with ``move_last``, the last step's (ring[kp]) by dQ(-(theta + 1) h), so
    that the extrapolation stays third order after the event. table[j] = (G0x, G1x, G0v, G1v, G2x, G2v)(j h / J):
    propagator columns of a force g0 + g1 s + g2 s^2 over that length, interpolated linearly in between."""
    j, w, tau = _event_place(table, theta, step)
    ramp = slope * tau
    bend = curvature * tau * tau
    back = _event_force(jump, slope, curvature, -theta * step)
    back_last = _event_force(jump, slope, curvature, -(theta + 1.0) * step)
    for i in range(eta.shape[0]):
        dg = -(c0 * rows[r0, i] + c1 * rows[r0 + 1, i] + c2 * rows[r1, i])
        g0x = (1.0 - w) * table[j, 0, i] + w * table[j + 1, 0, i]
        g1x = (1.0 - w) * table[j, 1, i] + w * table[j + 1, 1, i]
        g0v = (1.0 - w) * table[j, 2, i] + w * table[j + 1, 2, i]
        g1v = (1.0 - w) * table[j, 3, i] + w * table[j + 1, 3, i]
        g2x = (1.0 - w) * table[j, 4, i] + w * table[j + 1, 4, i]
        g2v = (1.0 - w) * table[j, 5, i] + w * table[j + 1, 5, i]
        eta[i] += (g0x * jump + g1x * ramp + g2x * bend) * dg
        eta_dot[i] += (g0v * jump + g1v * ramp + g2v * bend) * dg
        ring[k, i] += back * dg
        if move_last:
            ring[kp, i] += back_last * dg


@njit(cache=True, error_model="numpy")  # not inlined: rounded the same wherever the step loop needs it
def _phase_terms(phase, omega, mp, table):
    """The mesh phase's terms at mesh phase ``phase`` (rad) and speed ``omega`` (rad/s of the mesh angle): the sine
    and cosine of the transmission error's phase, the transmission error (m) and its rate (m/s), and the unit TVMS
    shape. Why one compiled function: inlined into the fast-math step loop, each site may round its products
    differently, and a chunk's first step (which evaluates the law afresh) would then not be an unbroken run's."""
    te_arg = phase + mp[P_TE_PHASE]
    sin_te = math.sin(te_arg)
    cos_te = math.cos(te_arg)
    return sin_te, cos_te, mp[P_TE_AMP] * sin_te, mp[P_TE_AMP] * omega * cos_te, tvms_shape(table, phase)


@njit(cache=True, error_model="numpy", inline="always")
def _law_at(faulty, y, yd, te, te_rate, shape, mp, bk, bc, bcl, Q, diag, fs):
    """The force law at the step loop's phase terms (:func:`_phase_terms`): with the gear faults of the fault state
    ``fs`` where ``faulty``, else the healthy law, whose fault terms are constants that the compiler folds."""
    if faulty:
        faulty_forces_at(y, yd, te, te_rate, shape, mp, bk, bc, bcl, Q, diag, fs[S_STIFFNESS_FACTOR], fs[S_TE],
                         fs[S_TE_RATE], fs[S_CENTRE_DX], fs[S_CENTRE_DY])
    else:
        faulty_forces_at(y, yd, te, te_rate, shape, mp, bk, bc, bcl, Q, diag, 1.0, 0.0, 0.0, 0.0, 0.0)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _bearing_event_correction(table, theta, step, jump, slope, rows, r, eta, eta_dot, ring, k, kp, move_last):
    """:func:`_event_correction` for a bearing's contact event: the direction is its row ``r`` alone and the force
    model has no curvature, so four of the table's six columns serve (the bearings' events are the common ones)."""
    j, w, tau = _event_place(table, theta, step)
    ramp = slope * tau
    back = -(jump - slope * theta * step)
    back_last = -(jump - slope * (theta + 1.0) * step)
    for i in range(eta.shape[0]):
        d = rows[r, i]
        g0x = (1.0 - w) * table[j, 0, i] + w * table[j + 1, 0, i]
        g1x = (1.0 - w) * table[j, 1, i] + w * table[j + 1, 1, i]
        g0v = (1.0 - w) * table[j, 2, i] + w * table[j + 1, 2, i]
        g1v = (1.0 - w) * table[j, 3, i] + w * table[j + 1, 3, i]
        eta[i] -= (g0x * jump + g1x * ramp) * d
        eta_dot[i] -= (g0v * jump + g1v * ramp) * d
        ring[k, i] += back * d
        if move_last:
            ring[kp, i] += back_last * d


@njit(cache=True, error_model="numpy", inline="always")
def _event_force(jump, slope, curvature, t_since):
    """A contact event's force model (_event_correction) at ``t_since`` the event (s; negative: before it), N."""
    return jump + (slope + curvature * t_since) * t_since


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _mesh_force_polynomial(mh, cur, prev, prev2, history, side, force, k_mid, k_end, te_mid, te_end, te_rate_mid,
                           te_rate_end, c_mesh):
    """The mesh force's share of a step's modal force polynomial, along the nominal line of action: its s and s^2
    coefficients less those that the extrapolation of its history (mh's force column, the share of each ring row;
    mh[cur] must hold this step's start) puts there.

    In contact on flank ``side`` (+1 drive, -1 back; 0: apart, no force) the gap (mh's deflection less side times
    half the backlash) and its rate are extrapolated from their history with the Adams-Bashforth weights that the
    modal forces use, the force at the step's middle and end is formed from them with the exact stiffness (k_mid,
    k_end; N/m) and transmission error (te_*: m; te_rate_*: m/s), and the share is minus the parabola through
    ``force`` (N, at the start) and those two."""
    p0, p1, p2 = AB_B1[history, 0], AB_B1[history, 1], AB_B1[history, 2]
    r0, r1, r2 = AB_B2[history, 0], AB_B2[history, 1], AB_B2[history, 2]
    q0, q1, q2 = mh[cur, M_FORCE], mh[prev, M_FORCE], mh[prev2, M_FORCE]
    u1 = -(p0 * q0 + p1 * q1 + p2 * q2)
    u2 = -(r0 * q0 + r1 * q1 + r2 * q2)
    if side == 0.0:
        return u1, u2
    g0 = mh[cur, M_DEFLECTION] - side * mh[cur, M_HALF_BACKLASH]
    g1 = mh[prev, M_DEFLECTION] - side * mh[prev, M_HALF_BACKLASH]
    g2 = mh[prev2, M_DEFLECTION] - side * mh[prev2, M_HALF_BACKLASH]
    gap_b1 = p0 * g0 + p1 * g1 + p2 * g2
    gap_b2 = r0 * g0 + r1 * g1 + r2 * g2
    v0 = mh[cur, M_RATE]
    rate_b1 = p0 * v0 + p1 * mh[prev, M_RATE] + p2 * mh[prev2, M_RATE]
    rate_b2 = r0 * v0 + r1 * mh[prev, M_RATE] + r2 * mh[prev2, M_RATE]
    f_mid = (k_mid * (g0 + 0.5 * gap_b1 + 0.25 * gap_b2 - te_mid)
             + c_mesh * (v0 + 0.5 * rate_b1 + 0.25 * rate_b2 - te_rate_mid))
    f_end = k_end * (g0 + gap_b1 + gap_b2 - te_end) + c_mesh * (v0 + rate_b1 + rate_b2 - te_rate_end)
    return u1 + 3.0 * force - 4.0 * f_mid + f_end, u2 - 2.0 * force + 4.0 * f_mid - 2.0 * f_end


# The step loop is one function: its helpers are inlined (numba IR) so that nothing is passed through a call per
# step, and it is compiled with the fast-math flags that let LLVM reassociate and contract the sums (both matter
# for the time per step; see docs/performance.md for how to measure it). "nnan" and "ninf" stay off, so the
# blow-up check still sees non-finite values; outputs move by ~1e-11 of their range (rounding order).
STEP_FASTMATH = {"reassoc", "contract", "nsz", "arcp"}
# The step loop is compiled without numba's reference counting (``_nrt=False``): it allocates nothing, and with
# the counting on, each inlined helper's array arguments cost an atomic increment and decrement per call, which
# the compiler's pruning leaves in wherever the helper has a loop. run_chunk allocates the scratch and calls it.


CACHE_LINE_DOUBLES = CACHE_LINE_BYTES // 8


@njit(cache=True, error_model="numpy", inline="always")
def _aligned_empty(rows, n):
    """An uninitialised (rows, n) float64 scratch array starting on a cache line (numba aligns to 32 bytes only,
    and a row of the mode axis off a cache line slows the step loop by about 15 %: docs/performance.md)."""
    buffer = np.empty(rows * n + CACHE_LINE_DOUBLES)
    offset = (-(buffer.ctypes.data // 8)) % CACHE_LINE_DOUBLES
    return buffer[offset:offset + rows * n].reshape((rows, n))


@njit(cache=True, nogil=True, error_model="numpy")  # nogil: the node records meanwhile
def run_chunk(n_samples, substeps, step, pinion_teeth, speed_start_rpm, speed_end_rpm,
              rows, vrows, trows, irows, W, implicit, events, eta, eta_dot, ge_prev, ge_prev2, y_prev, kappa_prev,
              mesh_history, clock, E, G, event_table, g_static,
              mp, table, bk, bc, bcl, bound, faulty, fp,
              out, strobe_out, capture, captured):
    """Advance the modal state in place.

    rows: R = P Phi (N_PROJ x modes); vrows: the rows the rates are read through (R, with the static-correction
    modes' columns zero on the bearing rows); trows: torsion rows (2 x modes); irows: modal vectors rho (13 x
    modes) of the implicit coordinates; W[i, j] = sum_m rho_i,m Gz_m rho_j,m (Gz: the propagator column of z_k+1
    in the implicit springs' parabola, G row 6); implicit: which springs that the force law cancels are treated
    implicitly: IMPLICIT_MESH (the default) a separated mesh, IMPLICIT_ALL a bearing inside its clearance too,
    IMPLICIT_NONE none (every remainder explicit: plain exponential Adams-Bashforth 3); events: 1 corrects the
    steps in which a contact began or ended (below), 0 leaves them first order. E: (4 x modes) step
    propagators, rows (00, 01, 10, 11); G: (8 x modes) the responses of eta and eta' to the force polynomial's
    coefficients (see ModalBasis.propagators), then those to z_k+1 (rows 6, 7).
    The mode axis may carry zero padding (zero rows, propagators and state), which stays zero.
    State kept between calls: eta, eta_dot, ge_prev and ge_prev2 (explicit modal forces of the last two steps),
    y_prev (the projections at the last step's start), kappa_prev, mesh_history ((2, N_MESH_HISTORY): the mesh's
    at the last two steps' starts, columns M_*).
    event_table: (J + 1, 6, modes) propagator columns (G0x, G1x, G0v, G1v, G2x, G2v) over j h / J, j = 0..J, for
    the contact events.
    clock: float64[5] = [time (s), mesh phase in [0, 2 pi) (rad), consistent force history (0-2 steps), strobe
    count, mesh periods completed modulo the hunting period (the teeth in contact)].
    faulty: 1 evaluates the force law with the gear faults of ``fp`` (``model.faults.pack_fault_parameters``),
    0 with healthy gears (the faults' terms left out altogether); fp also gives the truth channels.
    out: (n_samples, N_CHANNELS), or no rows, which leaves the samples unwritten (a settling run: the state is
    still checked at each); strobe_out: (capacity, 1 + N_CHANNELS) rows of [time, channels...].
    capture: 1 writes the state at every step's start into ``captured`` (n_samples * substeps, N_CAPTURE), the
    input of the sensor channels (``solver/sensors.py``): the x and y displacements of the four bearings' journals,
    their velocities, and the mesh periods completed (modulo the hunting period) plus the mesh phase over 2 pi; 0
    leaves ``captured`` (then any array) alone.
    The state is checked (finite, within ``bound``) at every output sample and at the end of the call.
    Returns (status, projection row or -1, time of failure)."""
    nm = eta.shape[0]
    n_imp = irows.shape[0]
    # Scratch: allocated here, so that LLVM (which inlines the step loop here) knows that nothing else aliases it
    # (arrays passed in, even slices of one workspace, are slower per step). The state written at every step is
    # kept in such local copies too and handed back at the end.
    y = np.empty(N_PROJ)
    yd = np.empty(N_PROJ)
    Q = np.zeros(N_PROJ)
    diag = np.empty(N_DIAG)
    ys = np.empty(N_PROJ)  # the strobe's
    yds = np.empty(N_PROJ)
    Qs = np.empty(N_PROJ)
    diags = np.empty(N_DIAG)
    tors = np.empty(2)
    fs = np.zeros(N_FAULT_STATE)  # the fault state at the step's start (truth channels) and the strobe's
    fss = np.zeros(N_FAULT_STATE)
    fs[S_STIFFNESS_FACTOR] = 1.0
    fss[S_STIFFNESS_FACTOR] = 1.0
    gi = _aligned_empty(1, nm)[0]
    gi[:] = 0.0
    gim = _aligned_empty(1, nm)[0]
    gim[:] = 0.0
    ring = _aligned_empty(3, nm)  # explicit modal forces of the last three steps (rows rotate: cur, prev, prev2)
    corr = _aligned_empty(1, nm)[0]
    eta0 = _aligned_empty(1, nm)[0]
    eta_dot0 = _aligned_empty(1, nm)[0]
    ei = _aligned_empty(1, nm)[0]
    edi = _aligned_empty(1, nm)[0]
    zm = np.empty(n_imp)
    z = np.empty(n_imp)
    zend = np.empty(n_imp)
    kappa = np.zeros(n_imp)
    rhs = np.empty(n_imp)
    A = np.empty((n_imp, n_imp))
    act = np.empty(n_imp, dtype=np.int64)
    yp = np.empty(N_PROJ)  # local copy of y_prev
    cp = np.empty(5)  # [contact state, delta, delta', b/2, stiffness] of the mesh at the step's start
    mh = np.zeros((3, N_MESH_HISTORY))  # the mesh's history, rows as the ring's
    eta_state = eta  # the modal state is advanced in local copies too
    eta_dot_state = eta_dot
    eta = _aligned_empty(1, nm)[0]
    eta_dot = _aligned_empty(1, nm)[0]
    for i in range(nm):
        eta[i] = eta_state[i]
        eta_dot[i] = eta_dot_state[i]
    for r in range(N_PROJ):
        yp[r] = y_prev[r]
    for i in range(nm):
        ring[1, i] = ge_prev2[i]
        ring[2, i] = ge_prev[i]
    for m in range(N_MESH_HISTORY):
        mh[1, m] = mesh_history[1, m]
        mh[2, m] = mesh_history[0, m]
    bearings_implicit = False
    for c in range(n_imp):
        kappa[c] = kappa_prev[c]
        bearings_implicit |= c > 0 and kappa_prev[c] != 0.0
    return _step_loop(n_samples, substeps, step, pinion_teeth, speed_start_rpm, speed_end_rpm,
                      rows, vrows, trows, irows, W, implicit, events, eta, eta_dot, ge_prev, ge_prev2, y_prev,
                      kappa_prev, mesh_history, clock, E, G, event_table, g_static, mp, table, bk, bc, bcl, bound,
                      faulty, fp, out, strobe_out, capture, captured,
                      y, yd, Q, diag, ys, yds, Qs, diags, tors, fs, fss, gi, gim, ring, corr, eta0, eta_dot0, ei,
                      edi, zm, z, zend, kappa, rhs, A, act, yp, cp, mh, eta_state, eta_dot_state, bearings_implicit)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=STEP_FASTMATH, _nrt=False)
def _step_loop(n_samples, substeps, step, pinion_teeth, speed_start_rpm, speed_end_rpm,
               rows, vrows, trows, irows, W, implicit, events, eta, eta_dot, ge_prev, ge_prev2, y_prev, kappa_prev,
               mesh_history, clock, E, G, event_table, g_static, mp, table, bk, bc, bcl, bound, faulty, fp,
               out, strobe_out, capture, captured,
               y, yd, Q, diag, ys, yds, Qs, diags, tors, fs, fss, gi, gim, ring, corr, eta0, eta_dot0, ei, edi, zm,
               z, zend, kappa, rhs, A, act, yp, cp, mh, eta_state, eta_dot_state, bearings_implicit):
    """run_chunk's step loop, over the scratch it allocated (the local copies eta, eta_dot, yp, the ring of modal
    forces and the mesh's history mh hold the state; eta_state and eta_dot_state are the caller's arrays, written
    at the end)."""
    nm = eta.shape[0]
    n_imp = irows.shape[0]
    hunting = fp[F_HUNTING]
    periods = clock[4]
    cphi0 = mp[P_COS_PHI0]
    sphi0 = mp[P_SIN_PHI0]
    n_steps = n_samples * substeps
    t_start = clock[0]
    t = t_start
    phase = clock[1]
    history = int(clock[2])  # explicit modal forces of earlier steps that are consistent with the current law
    n_strobe = 0
    keep_samples = out.shape[0] > 0
    capacity = strobe_out.shape[0]
    sample = 0
    until_sample = 0  # steps left before the next output sample
    cur, prev, prev2 = 0, 2, 1  # rows of ring: this step's force, the last one's, the one before
    # The projections and the force law at the first step's start; each step then evaluates them at its end,
    # where they serve its contact events, its strobe and the next step.
    omega_m = TWO_PI * pinion_teeth * (speed_start_rpm + (speed_end_rpm - speed_start_rpm) * 0.5 / n_steps) / 60.0
    _project(rows, vrows, eta, eta_dot, y, yd)
    # The mesh phase's terms at the step's start (each step evaluates them once, at its end, for the law there and
    # the next step).
    sin_now, cos_now, te_now, te_rate_now, shape_now = _phase_terms(phase, omega_m, mp, table)
    if faulty:
        fault_state(periods, phase, omega_m, fp, fs)
    _law_at(faulty, y, yd, te_now, te_rate_now, shape_now, mp, bk, bc, bcl, Q, diag, fs)
    omega_law = omega_m
    omega_half = -1.0  # the speed that cos_half and sin_half (of half a step's mesh angle) were computed at
    cos_half = sin_half = 0.0
    te_amp = mp[P_TE_AMP]
    n_inside = 0
    for j in range(12):
        n_inside += abs(y[Y_BEARING + j]) < bcl[j]
    for k in range(n_steps):
        t = t_start + k * step
        speed = speed_start_rpm + (speed_end_rpm - speed_start_rpm) * (k + 0.5) / n_steps
        omega_m = TWO_PI * pinion_teeth * speed / 60.0
        if omega_m != omega_law:  # a speed ramp: the law's transmission-error rate moved
            sin_now, cos_now, te_now, te_rate_now, shape_now = _phase_terms(phase, omega_m, mp, table)
            if faulty:
                fault_state(periods, phase, omega_m, fp, fs)
            _law_at(faulty, y, yd, te_now, te_rate_now, shape_now, mp, bk, bc, bcl, Q, diag, fs)
            omega_law = omega_m
        if capture:  # the sensors' input: the journals' motion and the gears' rotation at the step's start
            for j in range(N_CAPTURE_BEARINGS):
                r = Y_BEARING + 3 * (j >> 1) + (j & 1)
                captured[k, j] = y[r]
                rate = 0.0  # the journal's whole rate (yd reads the dynamic modes only)
                for i in range(nm):
                    rate += rows[r, i] * eta_dot[i]
                captured[k, N_CAPTURE_BEARINGS + j] = rate
            captured[k, C_ROTATION] = periods + phase / TWO_PI
        if until_sample == 0:
            bad, status = _check(y, yd, bound)
            if bad >= 0:
                clock[0] = t
                clock[1] = phase
                clock[3] = n_strobe
                clock[4] = periods
                return status, bad, t
            if keep_samples:
                _torsion(trows, eta, tors)
                if not faulty:  # the faulty law's state is already that of the step's start
                    gear_angles(periods, phase, fp, fs)
                write_channels(y, tors, diag, speed, phase, fs, out, sample, 0)
            sample += 1
            until_sample = substeps
        until_sample -= 1
        # The mesh's contact at the step's start, for its contact events.
        cp[0] = diag[D_STATE]
        cp[1] = diag[D_DELTA]
        cp[2] = diag[D_DELTA_RATE]
        cp[3] = 0.5 * diag[D_BACKLASH]
        cp[4] = diag[D_STIFFNESS]
        # Split the remainder: the springs it cancels (kappa z rho) go implicit, the rest stays explicit. One
        # pass over the implicit coordinates sets kappa, the active list and Q; where a spring moved between the
        # explicit and implicit parts (rare: kappa changed), the explicit history is made consistent with it.
        n_act = 0
        changed = False
        if implicit:
            z[0] = nominal_mesh_deflection(y, cphi0, sphi0)
            zm[0] = nominal_mesh_deflection(yp, cphi0, sphi0) if history > 0 else z[0]
            k0 = mp[P_K_MEAN] if abs(diag[D_DELTA]) < 0.5 * diag[D_BACKLASH] else 0.0  # strictly inside
            kappa[0] = k0
            changed = k0 != kappa_prev[0]
            if k0 != 0.0:
                act[0] = 0
                n_act = 1
                kz = k0 * z[0]
                Q[Y_A] -= kz * cphi0
                Q[Y_B] -= kz * sphi0
                Q[Y_C] -= kz
            # The bearings' pass is skipped while every bearing is outside its clearance and was so at the last
            # step (the usual loaded state): their kappa stays zero.
            if implicit == IMPLICIT_ALL and (n_inside > 0 or bearings_implicit):
                for j in range(12):
                    x = y[Y_BEARING + j]
                    z[1 + j] = x
                    zm[1 + j] = yp[Y_BEARING + j] if history > 0 else x
                    if abs(x) < bcl[j]:
                        kappa[1 + j] = bk[j]
                        act[n_act] = 1 + j
                        n_act += 1
                        Q[Y_BEARING + j] -= bk[j] * x
                    else:
                        kappa[1 + j] = 0.0
                    changed |= kappa[1 + j] != kappa_prev[1 + j]
            bearings_implicit = n_inside > 0
            if changed:
                for c in range(n_imp):
                    dk = kappa[c] - kappa_prev[c]
                    if dk != 0.0 and history > 0:
                        zpc = nominal_mesh_deflection(yp, cphi0, sphi0) if c == 0 else yp[Y_BEARING + c - 1]
                        dkz = dk * zpc
                        for i in range(nm):
                            ring[prev, i] -= dkz * irows[c, i]
                    kappa_prev[c] = kappa[c]
                history = min(history, 1)  # only the last step's force was moved onto the new split
        _modal_force(rows, Q, g_static, ring, cur)
        # The mesh force's polynomial over the step (_mesh_force_polynomial): the mesh's state at the step's start
        # joins its history, and in contact the stiffness and transmission error are evaluated at the middle and
        # the end (the law of the start: its flank and stiffness factor).
        side = diag[D_STATE]
        mh[cur, M_DEFLECTION] = diag[D_DELTA] + te_now
        mh[cur, M_RATE] = diag[D_DELTA_RATE] + te_rate_now
        mh[cur, M_HALF_BACKLASH] = 0.5 * diag[D_BACKLASH]
        mh[cur, M_FORCE] = -diag[D_FORCE]
        # The step's end phase and its functions, which the force law at the end reads too.
        new_phase = phase + omega_m * step
        strobe_here = new_phase >= TWO_PI
        phase_end = new_phase - TWO_PI if strobe_here else new_phase
        sin_end, cos_end, te_end, te_rate_end, shape_end = _phase_terms(phase_end, omega_m, mp, table)
        k_mid = k_end = sin_mid = cos_mid = 0.0
        if side != 0.0:
            if omega_m != omega_half:
                cos_half = math.cos(0.5 * omega_m * step)
                sin_half = math.sin(0.5 * omega_m * step)
                omega_half = omega_m
            sin_mid = sin_now * cos_half + cos_now * sin_half
            cos_mid = cos_now * cos_half - sin_now * sin_half
            k_factor = fs[S_STIFFNESS_FACTOR] if faulty else 1.0
            k_mid = (mp[P_K_MEAN] + mp[P_K_AMP] * tvms_shape(table, phase + 0.5 * omega_m * step)) * k_factor
            k_end = (mp[P_K_MEAN] + mp[P_K_AMP] * shape_end) * k_factor
        u1, u2 = _mesh_force_polynomial(mh, cur, prev, prev2, history, side, diag[D_FORCE], k_mid, k_end,
                                        te_amp * sin_mid, te_end, te_amp * omega_m * cos_mid, te_rate_end,
                                        mp[P_C_MESH])
        if strobe_here:  # the strobe interpolates between the step's start and end states: keep the start
            for i in range(nm):
                eta0[i] = eta[i]
                eta_dot0[i] = eta_dot[i]
        c = act[0] if n_act == 1 else 0
        if n_act == 1:
            s = _advance(eta, eta_dot, ring, cur, prev, prev2, history, irows, c, kappa[c] * z[c], kappa[c] * zm[c],
                         E, G, u1, u2)
        else:  # no spring active, or several (added below)
            _advance(eta, eta_dot, ring, cur, prev, prev2, history, irows, 0, 0.0, 0.0, E, G, u1, u2)
        if n_act > 1:
            _implicit_force(act, n_act, kappa, z, irows, gi)
            _implicit_force(act, n_act, kappa, zm, irows, gim)
            _add_implicit(eta, eta_dot, gi, gim, G)
        if n_act == 1:
            # One active spring (the usual case: a separated mesh): the system below is a scalar.
            kz = kappa[c] * s / (1.0 - W[c, c] * kappa[c])
            for i in range(nm):
                eta[i] += G[6, i] * kz * irows[c, i]
                eta_dot[i] += G[7, i] * kz * irows[c, i]
        elif n_act > 1:
            # (I - W kappa) z_{k+1} = rho^T a  on the active implicit coordinates.
            for a in range(n_act):
                ca = act[a]
                s = 0.0
                for i in range(nm):
                    s += irows[ca, i] * eta[i]
                rhs[a] = s
                for b in range(n_act):
                    cb = act[b]
                    A[a, b] = (1.0 if a == b else 0.0) - W[ca, cb] * kappa[cb]
            _solve_small(A, rhs, n_act)
            for a in range(n_act):
                zend[act[a]] = rhs[a]
            _implicit_force(act, n_act, kappa, zend, irows, corr)
            for i in range(nm):
                eta[i] += G[6, i] * corr[i]
                eta_dot[i] += G[7, i] * corr[i]
        # The step's end: projections and force law (at this step's speed) for its contact events.
        for r in range(N_PROJ):
            yp[r] = y[r]
        prev_inside = n_inside
        periods_end = periods
        if strobe_here:  # a new tooth pair entered contact
            periods_end = periods + 1.0
            if periods_end >= hunting:
                periods_end = 0.0
        event = False
        if faulty:  # the fault state depends on the time alone: once per step, not per pass below
            fault_state(periods_end, phase_end, omega_m, fp, fs)
        while True:  # twice where a contact event corrected the state
            _project(rows, vrows, eta, eta_dot, y, yd)
            _law_at(faulty, y, yd, te_end, te_rate_end, shape_end, mp, bk, bc, bcl, Q, diag, fs)
            n_inside = 0
            for j in range(12):
                n_inside += abs(y[Y_BEARING + j]) < bcl[j]
            if event or not events:
                break
            # Contact events: a contact that began or ended inside this step. The step ran with the law of its start
            # throughout. The contact's elastic force is continuous at the event and its damping force jumps there; the
            # force that the step left out (or put in wrongly) is taken as that jump plus the force's slope and, for
            # the mesh, its curvature (from the gap's acceleration over the step and the stiffness's rate), from the
            # crossing fraction theta (where the gap, interpolated along the step, is zero) to the step's end.
            # Its response is added to the state, and this step's force and the last one's are moved onto the new law,
            # so that the next steps extrapolate the right history at third order (with only this step's moved, the step
            # after an event is second order, and where contacts change every few steps, as the bearings' in their
            # clearances do, so is the scheme). Left alone, each event costs O(h) and the Poincare points converge at
            # first order in h. Done here, before this step's strobe, so that the strobe interpolates to the corrected
            # end. A jump across the whole backlash within one step is left alone, and with no backlash the separated
            # state is the single point delta = 0: no event.
            if diag[D_STATE] != cp[0] and diag[D_STATE] * cp[0] == 0.0 and cp[3] > 0.0:
                s_new = diag[D_STATE]
                s_old = cp[0]
                side = s_new + s_old  # the flank: +1 drive side, -1 back side
                g_old = side * cp[1] - cp[3]
                g_new = side * diag[D_DELTA] - 0.5 * diag[D_BACKLASH]
                theta = _crossing_fraction(g_old, g_new)
                rate = cp[2] + theta * (diag[D_DELTA_RATE] - cp[2])
                accel = (diag[D_DELTA_RATE] - cp[2]) / step
                k_cross = cp[4] + theta * (diag[D_STIFFNESS] - cp[4])
                k_rate = (diag[D_STIFFNESS] - cp[4]) / step
                came = abs(s_new) - abs(s_old)  # +1: contact began, -1: it ended
                jump = came * mp[P_C_MESH] * rate
                slope = came * (k_cross * rate + mp[P_C_MESH] * accel)
                curvature = came * (0.5 * k_cross * accel + k_rate * rate)
                _event_correction(event_table, theta, step, jump, slope, curvature, rows, Y_A, Y_C, diag[D_COS_PHI],
                                  diag[D_SIN_PHI], 1.0, eta, eta_dot, ring, cur, prev, history > 0)
                # The moved forces' mesh share is the new law's too: the event's force model in contact, else none.
                in_contact = 1.0 if came > 0.0 else 0.0
                mh[cur, M_FORCE] = -in_contact * _event_force(jump, slope, curvature, -theta * step)
                mh[prev, M_FORCE] = -in_contact * _event_force(jump, slope, curvature, -(theta + 1.0) * step)
                event = True
            if n_inside > 0 or prev_inside > 0:
                for j in range(12):
                    r = Y_BEARING + j
                    g_old = abs(yp[r]) - bcl[j]
                    g_new = abs(y[r]) - bcl[j]
                    if (g_old < 0.0) != (g_new < 0.0):
                        theta = _crossing_fraction(g_old, g_new)
                        came = 1.0 if g_new >= 0.0 else -1.0
                        rate = 0.0  # the journal's whole rate (yd reads the dynamic modes only)
                        for i in range(nm):
                            rate += rows[r, i] * eta_dot[i]
                        _bearing_event_correction(event_table, theta, step, came * bc[j] * rate, came * bk[j] * rate,
                                                  rows, r, eta, eta_dot, ring, cur, prev, history > 0)
                        event = True
            if not event:
                break
        omega_law = omega_m
        history = min(history + 1, 2)  # an event moved this step's and the last one's forces onto the new law
        cur, prev, prev2 = prev2, cur, prev
        if strobe_here:
            # Poincare strobe inside the step: cubic Hermite on (eta, eta') in the step fraction theta.
            theta = (TWO_PI - phase) / (new_phase - phase)
            h00, h10, h01, h11 = hermite_weights(theta)
            d00, d10, d01, d11 = hermite_slope_weights(theta)
            for i in range(nm):
                ei[i] = h00 * eta0[i] + h10 * step * eta_dot0[i] + h01 * eta[i] + h11 * step * eta_dot[i]
                edi[i] = (d00 * eta0[i] + d01 * eta[i]) / step + d10 * eta_dot0[i] + d11 * eta_dot[i]
            _project(rows, vrows, ei, edi, ys, yds)
            if faulty:
                fault_state(periods_end, 0.0, omega_m, fp, fss)
                faulty_forces(ys, yds, 0.0, omega_m, mp, table, bk, bc, bcl, Qs, diags, fss[S_STIFFNESS_FACTOR],
                              fss[S_TE], fss[S_TE_RATE], fss[S_CENTRE_DX], fss[S_CENTRE_DY])
            else:
                nonlinear_forces(ys, yds, 0.0, omega_m, mp, table, bk, bc, bcl, Qs, diags)
                gear_angles(periods_end, 0.0, fp, fss)
            if n_strobe < capacity:
                strobe_out[n_strobe, 0] = t + theta * step
                _torsion(trows, ei, tors)
                write_channels(ys, tors, diags, speed, 0.0, fss, strobe_out, n_strobe, 1)
                n_strobe += 1
            else:
                clock[3] = n_strobe
                return STATUS_STROBE_OVERFLOW, -1, t
        phase = phase_end
        periods = periods_end
        sin_now, cos_now, te_now, te_rate_now, shape_now = sin_end, cos_end, te_end, te_rate_end, shape_end
    t = t_start + n_steps * step
    clock[1] = phase
    clock[4] = periods
    clock[2] = history
    for i in range(nm):
        eta_state[i] = eta[i]
        eta_dot_state[i] = eta_dot[i]
    for r in range(N_PROJ):
        y_prev[r] = yp[r]
    for i in range(nm):  # hand the force history back in its fixed places
        ge_prev[i] = ring[prev, i]
        ge_prev2[i] = ring[prev2, i]
    for m in range(N_MESH_HISTORY):
        mesh_history[0, m] = mh[prev, m]
        mesh_history[1, m] = mh[prev2, m]
    clock[3] = n_strobe
    # The state handed to the next call must be sane too (a strobe row of the last step came from it).
    bad, status = _check(y, yd, bound)
    if bad >= 0:
        return status, bad, t
    clock[0] = t
    return STATUS_OK, -1, t


def _kernel_sources() -> list[str]:
    """The files whose code or constants run_chunk compiles in."""
    from .. import numerics, signals
    from ..model import config, faults, mesh, tvms
    from . import forces
    return [__file__, forces.__file__, mesh.__file__, tvms.__file__, config.__file__, numerics.__file__,
            signals.__file__, faults.__file__]


drop_stale_cache(run_chunk, _kernel_sources())
drop_stale_cache(_step_loop, _kernel_sources())
