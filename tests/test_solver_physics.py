"""The fast kernel against independent references: the harmonic steady state of the linear limit, energy
conservation without damping, the scipy reference on the full unreduced matrices, and step refinement."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from gearbox_sim_node.model.assembly import GearboxModel
from gearbox_sim_node.model.config import load_config
from gearbox_sim_node.model.mesh import dead_zone
from gearbox_sim_node.solver.forces import P_COS_PHI0, P_SIN_PHI0, Y_A, Y_B, Y_BEARING, Y_C
from gearbox_sim_node.solver.reference import ReferenceIntegrator
from gearbox_sim_node.solver.stream import Simulator
from presets import PAPER_100NM

LINEAR = ["model.case=tooth_only", "mesh.half_backlash=0", "mesh.stiffness_amplitude=0"]
UNDAMPED = ["shafts.rayleigh_damping_ratio=0", "mesh.damping_ratio=0", "bearings.damping=0"]


@pytest.fixture(scope="module")
def linear_model():
    return GearboxModel(load_config(PAPER_100NM, overrides=LINEAR))


def _harmonic_dte(model, speed_rpm, shapes=None):
    """Complex DTE amplitude (phasor of sin) of the linear limit under the transmission error, from
    (K - w^2 M + i w C_total) q = V0 (k + i w c) e_m on the full matrices, or on the given modes."""
    w = 2 * math.pi * model.geometry.mesh_frequency_hz(speed_rpm)
    v0, g = model.mesh.nominal_direction, model.gear_dofs
    k, c, em = model.mesh.stiffness_mean, model.mesh.damping, model.mesh.te_amplitude
    F = np.zeros(model.n_dof, complex)
    F[g] = v0 * (k + 1j * w * c) * em
    H = model.K - w * w * model.M + 1j * w * (model.C + model.C_dampers)
    if shapes is None:
        q = np.linalg.solve(H, F)
    else:
        q = shapes @ np.linalg.solve(shapes.T @ H @ shapes, shapes.T @ F)
    return v0 @ q[g] - em * np.exp(1j * model.mesh.te_phase), w


def _fitted_dte(sim, w, mesh_periods=20):
    n = int(round(mesh_periods * sim.sample_rate_hz * 2 * math.pi / w))
    chunk = sim.run(n)
    t, d = chunk.time, chunk.channel("dte")
    A = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    coef, *_ = np.linalg.lstsq(A, d, rcond=None)
    residual = np.std(d - A @ coef)
    return coef[1] + 1j * coef[2], coef[0], residual


@pytest.mark.parametrize("speed_rpm", [2000.0, 6000.0, 9000.0])
def test_linear_limit_matches_harmonic_steady_state(linear_model, speed_rpm):
    model = linear_model
    te = model.mesh.te_amplitude
    step_errors = []
    for substeps in (10, 40):  # the plain modes: the static correction's are checked below
        sim = Simulator(model, speed_rpm=speed_rpm, cutoff_hz=20000.0, substeps=substeps, static_correction=False)
        exact_modal, w = _harmonic_dte(model, speed_rpm, sim.basis.shapes)
        sim.run_for(0.3)  # transients decay (2 % damping at the lowest modes)
        fitted, mean, residual = _fitted_dte(sim, w)
        step_errors.append(abs(fitted - exact_modal))
    exact_full, _ = _harmonic_dte(model, speed_rpm)
    # Same retained modes: only the time discretisation differs, third order in the step (measured ratio 64.0
    # for the fourfold refinement; second order would give 16).
    assert step_errors[1] < 3e-5 * te
    assert step_errors[0] / step_errors[1] > 40.0
    # Full matrices: the modal truncation at 20 kHz costs under 1.5 % of the DTE amplitude...
    assert abs(fitted - exact_full) < 0.015 * abs(exact_full)
    # ...and with the static correction less still, under 0.1 % (measured 0.75 % -> 0.078 % at 2000 r/min,
    # 0.16 % -> 0.020 % at 6000, 0.051 % -> 0.029 % at 9000, where the modes above the cutoff respond dynamically).
    corrected = Simulator(model, speed_rpm=speed_rpm, cutoff_hz=20000.0, substeps=40, static_correction=True)
    corrected.run_for(0.3)
    corrected_error = abs(_fitted_dte(corrected, w)[0] - exact_full)
    assert corrected_error < min(1e-3 * abs(exact_full), abs(fitted - exact_full))
    # A pure harmonic about the static deflection F / k.
    assert residual < 1e-6 * abs(exact_full)
    assert mean == pytest.approx(model.static_mesh_force / model.mesh.stiffness_mean, rel=2e-4)


def test_mesh_force_over_a_step_is_third_order_in_the_linear_limit(linear_model):
    """Over each step the kernel forms the mesh force from the exact mesh stiffness and transmission error of
    time and the gap extrapolated from the step's start (docs/solver.md). At 8000 r/min (26 steps of 12.5 us per
    mesh period) its error in the linear limit's harmonic DTE is then 0.17 % of the amplitude; with the whole mesh
    force extrapolated (exponential Adams-Bashforth 3) it was 0.92 %, measured on the same plain modes. The error
    falls at third order: measured ratios 2.34 for 16.7 -> 12.5 us ((4/3)^3 = 2.37) and 7.95 per halving."""
    speed_rpm = 8000.0
    errors = []
    for substeps in (3, 4, 8):
        sim = Simulator(linear_model, speed_rpm=speed_rpm, substeps=substeps, static_correction=False)
        exact_modal, w = _harmonic_dte(linear_model, speed_rpm, sim.basis.shapes)
        sim.run_for(0.3)
        fitted, _, _ = _fitted_dte(sim, w)
        errors.append(abs(fitted - exact_modal) / abs(exact_modal))
    assert errors[1] < 3e-3, errors
    assert 2.0 < errors[0] / errors[1] < 2.8, errors  # (4/3)^3; second order would give 1.78
    assert 6.0 < errors[1] / errors[2] < 10.0, errors  # 2^3; second order would give 4


def test_linear_limit_truncation_error_shrinks_with_cutoff(linear_model):
    speed = 6000.0
    errors = []
    for cutoff in (6000.0, 20000.0, 80000.0):
        sim = Simulator(linear_model, speed_rpm=speed, cutoff_hz=cutoff, substeps=40)
        exact_full, w = _harmonic_dte(linear_model, speed)
        sim.run_for(0.3)
        fitted, _, _ = _fitted_dte(sim, w)
        errors.append(abs(fitted - exact_full) / abs(exact_full))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3


def _energy(sim, model, clearance):
    """Total mechanical energy of the undamped, unforced reduced model (J): modal kinetic and linear strain
    energy, with the mesh and bearing springs replaced by their dead-zone versions."""
    w2 = (2 * math.pi * sim.basis.frequencies_hz) ** 2
    y = sim.rows @ sim.eta
    k_mesh, b0 = model.mesh.stiffness_mean, model.mesh.half_backlash
    w_mesh = np.array([sim.law.mp[P_COS_PHI0], sim.law.mp[P_SIN_PHI0], 1.0])
    z_mesh = w_mesh @ y[[Y_A, Y_B, Y_C]]
    kb = np.tile(model.bearing.translational_stiffness, 4)
    xb = y[Y_BEARING:Y_BEARING + 12]
    energy = 0.5 * sim.eta_dot @ sim.eta_dot + 0.5 * np.sum(w2 * sim.eta ** 2)
    energy += 0.5 * k_mesh * (dead_zone(z_mesh, b0) ** 2 - z_mesh ** 2)
    energy += 0.5 * np.sum(kb * (np.array([dead_zone(x, c) for x, c in zip(xb, clearance)]) ** 2 - xb ** 2))
    return energy


def _kicked(model, substeps, seed=7):
    sim = Simulator(model, speed_rpm=0.0, substeps=substeps)
    sim.reset(initial="zero")
    rng = np.random.default_rng(seed)
    # Kick the modes a mesh excitation reaches (below 6 kHz), the way the transmission error does.
    sim.eta_dot[:] = rng.normal(size=sim.basis.n_modes) * (sim.basis.frequencies_hz < 6000.0)
    sim.eta_dot *= 0.5 / np.linalg.norm(sim.rows[[Y_A, Y_B, Y_C]] @ sim.eta_dot)  # ~0.5 m/s at the mesh
    return sim


def test_linear_undamped_energy_is_conserved_to_round_off():
    model = GearboxModel(load_config(PAPER_100NM, overrides=LINEAR + UNDAMPED + ["mesh.te_amplitude=0",
                                                                             "load.input_torque=0"]))
    sim = _kicked(model, substeps=5)
    e0 = _energy(sim, model, np.zeros(12))
    for _ in range(50):
        sim.run(40)
        assert _energy(sim, model, np.zeros(12)) == pytest.approx(e0, rel=1e-10)


@pytest.mark.parametrize("case", ["tooth_only", "uncoupled"])
def test_undamped_impacting_energy_is_conserved(case):
    """With backlash and clearances active (violent impacts: ~0.5 m/s at the mesh), no damping and no forcing,
    the energy error is at most a few per cent at a 5 us step and shrinks fast under step refinement, with the
    bearings' springs implicit in their clearance (``solver.implicit_bearings``, the setting for fine steps;
    explicit, the uncoupled case's error falls only about 4-fold under this refinement).

    The motion is chaotic, so one kick's largest energy error moves by a factor of 2-4 with a change of its
    start at rounding level (or of the rounding order of the compiled kernel): the test takes the median over
    seven kicks."""
    model = GearboxModel(load_config(PAPER_100NM, overrides=[f"model.case={case}"] + UNDAMPED
                                     + ["mesh.te_amplitude=0", "load.input_torque=0", "mesh.stiffness_amplitude=0",
                                        "solver.implicit_bearings=true"]))
    clearance = np.zeros(12) if case == "tooth_only" else np.tile(model.bearing.translational_clearance, 4)
    drifts = []
    for substeps in (10, 40):
        worst_by_kick = []
        for seed in range(7, 14):
            sim = _kicked(model, substeps, seed)
            e0 = _energy(sim, model, clearance)
            worst, separated = 0.0, 0
            for _ in range(100):
                chunk = sim.run(20)
                separated += int(np.sum(chunk.channel("contact_state") == 0))
                worst = max(worst, abs(_energy(sim, model, clearance) / e0 - 1.0))
            assert separated > 100  # the backlash is really crossed
            worst_by_kick.append(worst)
        drifts.append(float(np.median(worst_by_kick)))
    # Measured (medians over the seven kicks): tooth_only 0.25 % / 0.006 %, uncoupled 2.0 % / 0.068 % (impacts
    # at the bearings too; explicit bearings 15 % / 0.84 %). The error is made at the contact transitions inside a
    # step; with the events corrected it falls 30-40 fold per fourfold refinement (before the correction: 4-30
    # fold).
    assert drifts[0] < 5e-2, drifts
    assert drifts[1] < 1e-3, drifts
    assert drifts[1] < drifts[0] / 16, drifts


@pytest.mark.slow
@pytest.mark.parametrize("case", ["tooth_only", "uncoupled", "coupled"])
def test_fast_kernel_converges_to_scipy_reference(case):
    """Poincare points of the fast kernel approach those of solve_ivp on the full unreduced matrices as the
    modal cutoff rises (3000 r/min, 30 N m: a periodic regime with tooth or bearing separation)."""
    model = GearboxModel(load_config(PAPER_100NM, overrides=[f"model.case={case}", "load.input_torque=30"]))
    speed, periods = 3000.0, 10
    ref = ReferenceIntegrator(model).run(speed, periods, rtol=1e-7, atol=1e-13)
    truth = ref.strobe("dte")
    errors, scale = [], None
    for cutoff in (4000.0, 8000.0, 12000.0, 40000.0):
        sim = Simulator(model, speed_rpm=speed, cutoff_hz=cutoff, substeps=20, static_correction=False)
        chunk = sim.run_mesh_periods(periods + 0.5)
        assert np.allclose(chunk.strobe_time[:periods], ref.strobe_time, rtol=1e-9)
        errors.append(np.max(np.abs(chunk.strobe("dte")[:periods] - truth)))
        scale = np.ptp(chunk.channel("dte"))
    assert errors[0] > errors[1] > errors[2] > errors[3], errors
    # At 40 kHz the difference is at the level of the two integrators' own errors (a few nm).
    assert errors[3] < 2e-3 * scale, (errors, scale)


def test_static_correction_holds_the_full_models_static_deflection():
    """The basis with the static-correction modes gives the full model's static deflection (sum over every
    flexible mode of phi phi^T f / w^2) for a unit force on each row the force law acts on and for the load; the
    modes below the cutoff alone miss a share of it at the mesh and the bearings."""
    from gearbox_sim_node.solver.forces import N_FORCE_ROWS, ForceLaw
    from gearbox_sim_node.solver.modal import ModalBasis

    model = GearboxModel(load_config(None))
    P = ForceLaw(model).P[:N_FORCE_ROWS]
    forces = np.hstack([P.T, model.P0[:, None]])
    w2 = (2 * np.pi * model.natural_frequencies()) ** 2
    phi = model.mode_shapes()
    full = P @ (phi @ ((phi.T @ forces) / w2[:, None]))

    def static(basis):
        w2b = (2 * np.pi * basis.frequencies_hz) ** 2
        return P @ (basis.shapes @ ((basis.shapes.T @ forces) / w2b[:, None]))

    corrected = ModalBasis.from_model(model, 20000.0, static_rows=P)
    plain = ModalBasis.from_model(model, 20000.0)
    assert corrected.static_modes == corrected.n_modes - plain.n_modes > 0
    assert np.all(corrected.frequencies_hz[plain.n_modes:] > 20000.0)
    scale = np.abs(full).max(axis=0)  # per force
    assert np.max(np.abs(static(corrected) - full) / scale) < 1e-9
    # the modes below 20 kHz miss the shafts' local flexibility at the bearings: 1.6 % of a bearing's deflection
    assert np.max(np.abs(static(plain) - full) / scale) > 1e-2
    # and the added modes are orthogonal to the retained ones in M and K (so Rayleigh damping stays diagonal)
    s = corrected.shapes
    np.testing.assert_allclose(s.T @ model.M @ s, np.eye(corrected.n_modes), atol=1e-9)
    kk = s.T @ model.K @ s
    np.testing.assert_allclose(kk, np.diag((2 * np.pi * corrected.frequencies_hz) ** 2), atol=1e-9 * kk.max())


@pytest.mark.slow
def test_static_correction_brings_the_kernel_to_the_full_model():
    """At the default cutoff (15 kHz) the kernel's Poincare points at 1000 r/min, the calibrated default,
    differ from solve_ivp's on the full matrices by over 2 % of the DTE's peak-to-peak without the static
    correction and by under 0.1 % with it (measured 5.31 % and 0.015 %; 3.07 % and 0.014 % at 20 kHz)."""
    model = GearboxModel(load_config(None))
    speed, periods = 1000.0, 4
    truth = ReferenceIntegrator(model).run(speed, periods, rtol=1e-8, atol=1e-14).strobe("dte")
    err = {}
    for corrected in (False, True):
        chunk = Simulator(model, speed_rpm=speed, static_correction=corrected).run_mesh_periods(periods + 0.5)
        err[corrected] = np.max(np.abs(chunk.strobe("dte")[:periods] - truth)) / np.ptp(chunk.channel("dte"))
    assert err[False] > 0.02, err
    assert err[True] < 1e-3, err


def _periodic_impacting_strobes(substeps, implicit="mesh", events=True, static_correction=False):
    """The last 46 DTE strobes of a period-1 orbit with tooth separation every mesh period (uncoupled case,
    30 N m, 3000 r/min: the teeth are apart ~19 % of the time), after 300 mesh periods from the equilibrium.
    The scheme's order is a property of the modal equations, so the plain modes by default."""
    model = GearboxModel(load_config(PAPER_100NM, overrides=["model.case=uncoupled", "load.input_torque=30"]))
    sim = Simulator(model, speed_rpm=3000.0, substeps=substeps, implicit_contacts=implicit, contact_events=events,
                    static_correction=static_correction)
    chunk = sim.run_mesh_periods(300)
    assert np.mean(chunk.channel("contact_state")[-2000:] == 0) > 0.1  # the teeth do separate
    return chunk.strobe("dte")[-46:]


def test_implicit_contact_springs_converge_to_the_explicit_scheme_and_are_more_accurate():
    """Treating the springs that the force law cancels (separated mesh, bearing in clearance) implicitly gives
    the same solution as keeping them explicit, and is more accurate at the default step in an impacting
    regime (measured: 6.2 nm against 8.3 nm; before the contact events were corrected the gap was threefold)."""
    fine = _periodic_impacting_strobes(64)
    assert np.max(np.abs(_periodic_impacting_strobes(64, implicit="none") - fine)) < 2e-11
    err_implicit = np.max(np.abs(_periodic_impacting_strobes(4) - fine))
    err_explicit = np.max(np.abs(_periodic_impacting_strobes(4, implicit="none") - fine))
    assert err_implicit < err_explicit, (err_implicit, err_explicit)


def test_poincare_points_converge_at_third_order_through_contact_events():
    """With the steps in which the teeth meet or part corrected for the force after the crossing, the strobes
    of an impacting period-1 orbit converge at third order in the step (error ratio ~9 per halving, measured
    9.7 and 9.0); left uncorrected, at first to second order (2.7 and 2.6), five times worse at the default
    step."""
    fine = _periodic_impacting_strobes(128)
    corrected = [np.max(np.abs(_periodic_impacting_strobes(s) - fine)) for s in (4, 8, 16)]
    plain = [np.max(np.abs(_periodic_impacting_strobes(s, events=False) - fine)) for s in (4, 8, 16)]
    assert corrected[0] / corrected[1] > 6 and corrected[1] / corrected[2] > 6, corrected
    assert plain[0] / plain[1] < 3.5 and plain[1] / plain[2] < 3.5, plain
    assert corrected[0] < plain[0] / 3, (corrected, plain)


def test_poincare_points_converge_with_the_static_correction_through_contact_events():
    """With the static-correction modes (light, 29-70 kHz, their bearing rates not fed to the dampers) the order
    falls to about 2.4 on the second halving (measured ratios 10.5 and 5.2), at errors of 0.1-6 nm."""
    strobes = functools.partial(_periodic_impacting_strobes, static_correction=True)
    fine = strobes(128)
    errors = [np.max(np.abs(strobes(s) - fine)) for s in (4, 8, 16)]
    assert errors[0] / errors[1] > 6 and errors[1] / errors[2] > 4, errors


def test_poincare_points_converge_at_third_order_in_a_smooth_regime():
    """Coupled case at 4000 r/min, where the teeth hardly part (1 % of the time): the exponential Adams-Bashforth
    3 remainder and the exact modal propagation give an error ratio of ~8 per halving of the step (measured 7.8
    and 7.5)."""
    model = GearboxModel(load_config(PAPER_100NM))

    def strobes(substeps):
        return Simulator(model, speed_rpm=4000.0, substeps=substeps).run_mesh_periods(20.5).strobe("dte")[:20]

    fine = strobes(128)
    errors = [np.max(np.abs(strobes(s) - fine)) for s in (4, 8, 16)]
    assert errors[0] / errors[1] > 6 and errors[1] / errors[2] > 6, errors


def test_stiff_bearing_damping_stays_stable_with_the_static_correction():
    """The bearings' dampers read the dynamic modes' rate only: fed back from the light static-correction modes'
    own velocity, an explicit damping force of 2.5 kN s/m or more diverged at the default step (1000 r/min)."""
    model = GearboxModel(load_config(None, ["bearings.damping=4000"]))
    sim = Simulator(model, speed_rpm=1000.0)
    assert sim.basis.static_modes > 0
    bearings = slice(Y_BEARING, Y_BEARING + 12)
    assert not sim.rate_rows[bearings, -sim.basis.static_modes:].any()  # the cut
    assert np.array_equal(sim.rate_rows[:Y_BEARING], sim.rows[:Y_BEARING])  # the mesh reads every mode
    chunk = sim.run_for(0.1)
    assert np.isfinite(chunk.data).all()


@pytest.mark.parametrize("speed_rpm", [2000.0, 3000.0, 4000.0, 8000.0])
def test_the_default_step_keeps_the_poincare_error_under_0_3_percent_in_the_impacting_default(speed_rpm):
    """At the calibrated default the teeth part in every mesh period; the default step's strobes stay within 0.3 %
    of the DTE's peak-to-peak of the same basis at 80 substeps over the bench's horizon (0.0066 s of mesh
    periods from the static equilibrium). The default 12.5 us leaves 0.20, 0.25, 0.21 and 0.08 % at 2000, 3000,
    4000 and 8000 r/min (measured against 96 substeps); 16.7 us (3 substeps) 0.44 and 0.36 % at 2000 and
    3000 r/min, so a coarser default fails this."""
    model = GearboxModel(load_config())
    n = max(4, int(round(0.0066 * model.geometry.mesh_frequency_hz(speed_rpm))))
    fine = Simulator(model, speed_rpm=speed_rpm, substeps=80).run_mesh_periods(n + 0.5)
    default = Simulator(model, speed_rpm=speed_rpm).run_mesh_periods(n + 0.5)
    error = np.max(np.abs(default.strobe("dte")[:n] - fine.strobe("dte")[:n]))
    assert error <= 0.003 * np.ptp(fine.channel("dte")), error / np.ptp(fine.channel("dte"))
    assert np.any(fine.channel("contact_state") == 0.0)  # the teeth part: the impacting regime this is about
