"""The fast stepping kernel: exact modal propagation with the nonlinear forces at their physical DOFs.

One call advances ``n_samples`` output samples of ``substeps`` steps each, over preallocated arrays, with the
pinion speed ramping linearly across the call. Each step evaluates the nonlinear force law once (at the step's
start), so an output row is the state at the start of its sample interval. Poincare strobe rows are written at
every instant the mesh phase crosses a multiple of 2 pi, with the modal state interpolated inside the step by
cubic Hermite interpolation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..numerics import drop_stale_cache, hermite_slope_weights, hermite_weights
from .forces import (D_BACKLASH, D_DELTA, N_DIAG, N_FORCE_ROWS, N_PROJ, P_COS_PHI0, P_K_MEAN, P_SIN_PHI0, Y_A, Y_B,
                     Y_BEARING, Y_C, Y_DX, Y_DY,
                     nominal_mesh_deflection, nonlinear_forces, write_channels)

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_BOUND = 2
STATUS_STROBE_OVERFLOW = 3
TWO_PI = 2.0 * math.pi


# The projections are computed four rows at a time so that each pass over the modal vectors feeds eight
# independent sums (one load of eta and eta' serves four rows); rows 0..15 hold every force-carrying row.
N_BLOCKED_ROWS = 16
assert N_FORCE_ROWS <= N_BLOCKED_ROWS and Y_DX < N_BLOCKED_ROWS and Y_DY == N_BLOCKED_ROWS == N_PROJ - 1


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _project(rows, eta, eta_dot, y, yd):
    """y = R eta over all rows and y' = R eta' over the blocked rows (the rate of row Y_DY is never read)."""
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
            w0 += rows[r, i] * d
            w1 += rows[r + 1, i] * d
            w2 += rows[r + 2, i] * d
            w3 += rows[r + 3, i] * d
        y[r], y[r + 1], y[r + 2], y[r + 3] = s0, s1, s2, s3
        yd[r], yd[r + 1], yd[r + 2], yd[r + 3] = w0, w1, w2, w3
    s = 0.0
    for i in range(nm):
        s += rows[Y_DY, i] * eta[i]
    y[Y_DY] = s
    yd[Y_DY] = 0.0


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _modal_force(rows, Q, g_static, g):
    """g = g_static + R^T Q over the blocked rows (Q is zero on the others), four rows per pass."""
    nm = g.shape[0]
    for i in range(nm):
        g[i] = g_static[i]
    for b in range(N_BLOCKED_ROWS // 4):
        r = 4 * b
        q0, q1, q2, q3 = Q[r], Q[r + 1], Q[r + 2], Q[r + 3]
        for i in range(nm):
            g[i] += rows[r, i] * q0 + rows[r + 1, i] * q1 + rows[r + 2, i] * q2 + rows[r + 3, i] * q3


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


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _advance(eta, eta_dot, ge, ge_prev, gi, E, G):
    """One exponential AB2 step of every mode, in place, with the implicit springs' force gi held over the step:
    force line g(s) = (ge + gi) + (ge - ge_prev - gi) s / h."""
    for i in range(eta.shape[0]):
        q = eta[i]
        v = eta_dot[i]
        g0 = ge[i] + gi[i]
        g1 = ge[i] - ge_prev[i] - gi[i]
        eta[i] = E[0, i] * q + E[1, i] * v + G[0, i] * g0 + G[1, i] * g1
        eta_dot[i] = E[2, i] * q + E[3, i] * v + G[2, i] * g0 + G[3, i] * g1
        ge_prev[i] = ge[i]


# The step loop is one function: its helpers are inlined (numba IR) so that nothing is passed through a call per
# step, and it is compiled with the fast-math flags that let LLVM reassociate and contract the sums (measured
# side by side: 0.68-0.70 of the time per step of the same code with calls). "nnan" and "ninf" stay off, so the
# blow-up check still sees non-finite values; outputs move by ~1e-11 of their range (rounding order).
STEP_FASTMATH = {"reassoc", "contract", "nsz", "arcp"}


@njit(cache=True, nogil=True, error_model="numpy", fastmath=STEP_FASTMATH)  # nogil: the node records meanwhile
def run_chunk(n_samples, substeps, step, pinion_teeth, speed_start_rpm, speed_end_rpm,
              rows, trows, irows, W, implicit, eta, eta_dot, ge_prev, y_prev, kappa_prev, clock, E, G, g_static,
              mp, table, bk, bc, bcl, bound,
              out, strobe_out):
    """Advance the modal state in place.

    rows: R = P Phi (N_PROJ x modes); trows: torsion rows (2 x modes); irows: modal vectors rho (13 x modes)
    of the implicit coordinates; W[i, j] = sum_m rho_i,m G1_m rho_j,m; implicit: 1 treats the springs that the
    force law cancels (a separated mesh, a bearing inside its clearance) implicitly, 0 keeps every remainder
    explicit (plain exponential Adams-Bashforth 2). E, G: (4 x modes) step propagators, rows (00, 01, 10, 11).
    The mode axis may carry zero padding (zero rows, propagators and state), which stays zero.
    State kept between calls: eta, eta_dot, ge_prev (explicit modal force of the last step), y_prev, kappa_prev.
    clock: float64[4] = [time (s), mesh phase in [0, 2 pi) (rad), has_previous_force (0/1), strobe count].
    out: (n_samples, N_CHANNELS); strobe_out: (capacity, 1 + N_CHANNELS) rows of [time, channels...].
    The state is checked (finite, within ``bound``) at every output sample and at the end of the call.
    Returns (status, projection row or -1, time of failure)."""
    nm = eta.shape[0]
    n_imp = irows.shape[0]
    y = np.empty(N_PROJ)
    yd = np.empty(N_PROJ)
    Q = np.zeros(N_PROJ)
    diag = np.empty(N_DIAG)
    tors = np.empty(2)
    ge = np.empty(nm)
    gi = np.zeros(nm)
    gi_live = False
    corr = np.empty(nm)
    eta0 = np.empty(nm)
    eta_dot0 = np.empty(nm)
    ei = np.empty(nm)
    edi = np.empty(nm)
    z = np.empty(n_imp)
    zend = np.empty(n_imp)
    kappa = np.zeros(n_imp)
    act = np.empty(n_imp, dtype=np.int64)
    bearings_implicit = False
    for c in range(n_imp):
        kappa[c] = kappa_prev[c]
        bearings_implicit |= c > 0 and kappa_prev[c] != 0.0
    A = np.empty((n_imp, n_imp))
    rhs = np.empty(n_imp)
    cphi0 = mp[P_COS_PHI0]
    sphi0 = mp[P_SIN_PHI0]
    n_steps = n_samples * substeps
    t_start = clock[0]
    t = t_start
    phase = clock[1]
    has_prev = clock[2] > 0.5
    n_strobe = 0
    capacity = strobe_out.shape[0]
    sample = 0
    until_sample = 0  # steps left before the next output sample
    for k in range(n_steps):
        t = t_start + k * step
        speed = speed_start_rpm + (speed_end_rpm - speed_start_rpm) * (k + 0.5) / n_steps
        omega_m = TWO_PI * pinion_teeth * speed / 60.0
        _project(rows, eta, eta_dot, y, yd)
        at_sample = until_sample == 0
        if at_sample:
            bad, status = _check(y, yd, bound)
            if bad >= 0:
                clock[0] = t
                clock[1] = phase
                clock[3] = n_strobe
                return status, bad, t
        nonlinear_forces(y, yd, phase, omega_m, mp, table, bk, bc, bcl, Q, diag)
        if at_sample:
            _torsion(trows, eta, tors)
            write_channels(y, tors, diag, speed, phase, out[sample])
            sample += 1
            until_sample = substeps
        until_sample -= 1
        # Split the remainder: the springs it cancels (kappa z rho) go implicit, the rest stays explicit. One
        # pass over the implicit coordinates sets kappa, the active list and Q; where a spring moved between the
        # explicit and implicit parts (rare: kappa changed), the explicit history is made consistent with it.
        n_act = 0
        if implicit:
            z[0] = nominal_mesh_deflection(y, cphi0, sphi0)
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
            n_inside = 0
            for j in range(12):
                n_inside += abs(y[Y_BEARING + j]) < bcl[j]
            if n_inside > 0 or bearings_implicit:
                for j in range(12):
                    x = y[Y_BEARING + j]
                    z[1 + j] = x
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
                    if dk != 0.0 and has_prev:
                        zpc = nominal_mesh_deflection(y_prev, cphi0, sphi0) if c == 0 else y_prev[Y_BEARING + c - 1]
                        dkz = dk * zpc
                        for i in range(nm):
                            ge_prev[i] -= dkz * irows[c, i]
                    kappa_prev[c] = kappa[c]
        _modal_force(rows, Q, g_static, ge)
        if n_act > 0 or gi_live:  # gi stays zero while no spring is active
            _implicit_force(act, n_act, kappa, z, irows, gi)
        gi_live = n_act > 0
        if not has_prev:
            for i in range(nm):  # no history yet: the first step holds its force constant
                ge_prev[i] = ge[i]
        new_phase = phase + omega_m * step
        strobe_here = new_phase >= TWO_PI
        if strobe_here:  # the strobe interpolates between the step's start and end states: keep the start
            for i in range(nm):
                eta0[i] = eta[i]
                eta_dot0[i] = eta_dot[i]
        _advance(eta, eta_dot, ge, ge_prev, gi, E, G)
        if n_act == 1:
            # One active spring (the usual case: a separated mesh): the system below is a scalar.
            c = act[0]
            s = 0.0
            for i in range(nm):
                s += irows[c, i] * eta[i]
            kz = kappa[c] * s / (1.0 - W[c, c] * kappa[c])
            for i in range(nm):
                eta[i] += G[1, i] * kz * irows[c, i]
                eta_dot[i] += G[3, i] * kz * irows[c, i]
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
                eta[i] += G[1, i] * corr[i]
                eta_dot[i] += G[3, i] * corr[i]
        for r in range(N_PROJ):
            y_prev[r] = y[r]
        has_prev = True
        if strobe_here:
            # Poincare strobe inside the step: cubic Hermite on (eta, eta') in the step fraction theta.
            theta = (TWO_PI - phase) / (new_phase - phase)
            h00, h10, h01, h11 = hermite_weights(theta)
            d00, d10, d01, d11 = hermite_slope_weights(theta)
            for i in range(nm):
                ei[i] = h00 * eta0[i] + h10 * step * eta_dot0[i] + h01 * eta[i] + h11 * step * eta_dot[i]
                edi[i] = (d00 * eta0[i] + d01 * eta[i]) / step + d10 * eta_dot0[i] + d11 * eta_dot[i]
            _project(rows, ei, edi, y, yd)
            nonlinear_forces(y, yd, 0.0, omega_m, mp, table, bk, bc, bcl, Q, diag)
            if n_strobe < capacity:
                strobe_out[n_strobe, 0] = t + theta * step
                _torsion(trows, ei, tors)
                write_channels(y, tors, diag, speed, 0.0, strobe_out[n_strobe, 1:])
                n_strobe += 1
            else:
                clock[3] = n_strobe
                return STATUS_STROBE_OVERFLOW, -1, t
            new_phase -= TWO_PI
        phase = new_phase
    t = t_start + n_steps * step
    clock[1] = phase
    clock[2] = 1.0
    clock[3] = n_strobe
    # The state handed to the next call must be sane too (a strobe row of the last step came from it).
    _project(rows, eta, eta_dot, y, yd)
    bad, status = _check(y, yd, bound)
    if bad >= 0:
        return status, bad, t
    clock[0] = t
    return STATUS_OK, -1, t


def _kernel_sources() -> list[str]:
    """The files whose code or constants run_chunk compiles in."""
    from .. import numerics, signals
    from ..model import mesh
    from . import forces
    return [__file__, forces.__file__, mesh.__file__, numerics.__file__, signals.__file__]


drop_stale_cache(run_chunk, _kernel_sources())
