"""Tests of the assembled gear-shaft-bearing model (``model/assembly.py``) and of the mesh geometry it uses.

Every expected value comes from an independent reference, not from numbers the code prints:

* a two-disk torsional shaft, against omega^2 = k_t (J1 + J2) / (J1 J2) and against the exact frequency
  equation of a uniform rod carrying end inertias;
* a geared two-inertia system (stiff, light shafts and bearings), against
  omega^2 = k_m cos^2(beta_b) (rb1^2 / I1 + rb2^2 / I2);
* static equilibrium, against the free-body balance of each shaft (forces and moments) with the mesh force
  F = T / (rb1 cos(beta_b)) and the bearing dead-zone springs of Eq. 21 written out here;
* the free rolling mode, against the no-slip kinematics rb1 theta_z1 + rb2 theta_z2 = 0;
* the mesh direction of Eq. 3, against the involute geometry (base-circle tangent points, line of action at
  90 deg - alpha_t to the centre line, moments r x n) and a finite-rotation finite difference of the flank
  approach;
* the coupled backlash of Eq. 10 in the force law, against the formula with inv(a) = tan(a) - a;
* matrix sanity (symmetry, definiteness, one zero eigenvalue) and the Rayleigh damping ratios.

The gear geometry (base radii, base helix angle, transverse pressure angle, centre distance) is recomputed here
from the Table-1 inputs of the configuration, so a slip in ``gear.py`` would also show up.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from paper_geometry import inv, textbook_geometry
from scipy.optimize import brentq

from gearbox_sim_node.model.assembly import GearboxModel
from gearbox_sim_node.model.config import flatten, load_config
from gearbox_sim_node.model.shaft import ShaftSection, assemble_uniform_shaft
from gearbox_sim_node.signals import BEARING_NAMES
from gearbox_sim_node.solver import forces as fl

CASES = ("tooth_only", "uncoupled", "coupled")
# Shafts (x1e4 Young's modulus, density 1 kg/m^3) and bearings (1e13 N/m, 1e11 N m/rad) so stiff and light
# that the gear pair behaves as two rigid inertias coupled by the mesh spring.
STIFF_LIGHT = ("shafts.young_modulus=2.09e15", "shafts.density=1.0", "bearings.radial_stiffness=1e13",
               "bearings.axial_stiffness=1e13", "bearings.tilt_stiffness=1e11")

_MODELS: dict = {}


def model_for(*overrides: str) -> GearboxModel:
    """Build (once per effective configuration) a model from the paper configuration."""
    cfg = load_config(overrides=list(overrides))
    key = repr(flatten(cfg))
    if key not in _MODELS:
        _MODELS[key] = GearboxModel.from_config(cfg)
    return _MODELS[key]


def reference_geometry(cfg: dict) -> dict:
    """Table-1 geometry from first principles (no profile shift), with the mesh's placement."""
    g = cfg["gears"]
    return textbook_geometry(**g) | {"l0": textbook_geometry(**g)["a"], "phi0": math.radians(g["position_angle_deg"]),
                                     "s": g["drive_direction"]}


def rotation(theta: np.ndarray) -> np.ndarray:
    """Rodrigues: the finite rotation of rotation vector theta."""
    a = np.linalg.norm(theta)
    if a == 0.0:
        return np.eye(3)
    k = theta / a
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(a) * kx + (1.0 - math.cos(a)) * kx @ kx


def base_tangent_points(ref: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centres C1, C2, tangent points T1, T2 (z = 0) of the line of action, and the contact normal n.

    Built from the picture, not from Eq. 3: the line of action is the internal common tangent of the two base
    circles that the pinion, turning about s*z, pushes along; its transverse direction makes 90 deg - alpha_t
    with the centre line. The unit vector u normal to it points from C1 to T1 (T1 = C1 + rb1 u) and from T2 to
    C2 (T2 = C2 - rb2 u)."""
    s, a, bb = ref["s"], ref["alpha_t"], ref["beta_b"]
    psi = ref["phi0"]
    e_c = np.array([math.cos(psi), math.sin(psi), 0.0])  # centre line direction
    e_p = np.array([-math.sin(psi), math.cos(psi), 0.0])  # its left normal
    # transverse direction of the line of action: at 90 deg - alpha_t from the centre line, turned towards s
    t_hat = math.sin(a) * e_c + s * math.cos(a) * e_p
    u = math.cos(a) * e_c - s * math.sin(a) * e_p  # perpendicular to t_hat, pointing towards the wheel
    c1 = np.zeros(3)
    c2 = ref["l0"] * e_c
    t1 = c1 + ref["rb1"] * u
    t2 = c2 - ref["rb2"] * u
    n = math.cos(bb) * t_hat + np.array([0.0, 0.0, math.sin(bb)])
    return c1, c2, t1, t2, n


# ------------------------------------------------------------------------------------------------------------
# 1. two-disk torsional shaft
# ------------------------------------------------------------------------------------------------------------
def test_two_disk_torsional_shaft():
    cfg = load_config()
    s = cfg["shafts"]
    section = ShaftSection(outer_diameter=s["outer_diameter"], inner_diameter=s["inner_diameter"],
                           young_modulus=s["young_modulus"], density=s["density"], poisson_ratio=s["poisson_ratio"])
    length, n_el = s["length"], 20
    ms, ks = assemble_uniform_shaft(section, length, n_el)
    tor = np.arange(5, ms.shape[0], 6)  # theta_z of every node
    mt, kt = ms[np.ix_(tor, tor)].copy(), ks[np.ix_(tor, tor)].copy()

    jp = math.pi * (s["outer_diameter"] ** 4 - s["inner_diameter"] ** 4) / 32.0  # polar second moment
    g_mod = s["young_modulus"] / (2.0 * (1.0 + s["poisson_ratio"]))
    k_t = g_mod * jp / length
    j_shaft = s["density"] * jp * length
    j1, j2 = 300.0 * j_shaft, 700.0 * j_shaft  # the shaft's own inertia is < 0.5 % of either disk
    mt[0, 0] += j1
    mt[-1, -1] += j2
    w2 = sla.eigh(kt, mt, eigvals_only=True)
    assert abs(w2[0]) < 1e-6 * w2[1]  # the free rotation
    w_fe = math.sqrt(w2[1])

    # massless-shaft two-inertia formula
    w_two = math.sqrt(k_t * (j1 + j2) / (j1 * j2))
    assert w_fe == pytest.approx(w_two, rel=5e-3)

    # exact: rod theta(z) = A cos(kz) + B sin(kz), k = w sqrt(rho/G); J1 theta'' = G Jp theta'(0),
    # J2 theta'' = -G Jp theta'(L).
    def char(w):
        k = w * math.sqrt(s["density"] / g_mod)
        a = 1.0
        b = -w ** 2 * j1 * a / (g_mod * jp * k)
        th_l = a * math.cos(k * length) + b * math.sin(k * length)
        dth_l = -a * k * math.sin(k * length) + b * k * math.cos(k * length)
        return w ** 2 * j2 * th_l - g_mod * jp * dth_l

    w_exact = brentq(char, 0.9 * w_two, 1.01 * w_two)
    assert w_fe == pytest.approx(w_exact, rel=1e-4)
    assert w_exact < w_two  # the distributed shaft inertia lowers the frequency


# ------------------------------------------------------------------------------------------------------------
# 2. geared two-inertia frequency
# ------------------------------------------------------------------------------------------------------------
def mesh_torsion_mode(model: GearboxModel) -> tuple[float, np.ndarray]:
    """(frequency Hz, shape) of the mode carrying most of the gear-body torsional kinetic energy among the modes
    that deflect the mesh (so the free rolling mode is excluded whatever its numerical eigenvalue)."""
    f = model.natural_frequencies(include_rigid=True)
    phi = model.mode_shapes(include_rigid=True)
    g = model.gear_dofs
    v0 = model.mesh.nominal_direction
    ke = phi * (model.M @ phi)  # mass-normalised: columns sum to 1
    gear_torsion = ke[g[5]] + ke[g[11]]
    mesh_defl = np.abs(v0 @ phi[g]) / np.linalg.norm(v0) / np.linalg.norm(phi[g], axis=0)
    candidates = np.where(mesh_defl > 1e-3)[0]
    i = candidates[np.argmax(gear_torsion[candidates])]
    return f[i], phi[:, i]


@pytest.mark.parametrize("helix_deg", [0.0, 15.0])
def test_geared_two_inertia_frequency(helix_deg):
    model = model_for(f"gears.helix_angle_deg={helix_deg}", *STIFF_LIGHT)
    ref = reference_geometry(model.config)
    cbb = math.cos(ref["beta_b"])
    if helix_deg == 0.0:
        assert cbb == 1.0
    i1, i2 = model.pinion.polar_inertia, model.wheel.polar_inertia
    # solid steel disks of pitch radius and face width: I = rho pi r^4 b / 2
    g = model.config["gears"]
    for body, teeth in ((model.pinion, g["pinion_teeth"]), (model.wheel, g["wheel_teeth"])):
        r = g["normal_module"] / math.cos(math.radians(g["helix_angle_deg"])) * teeth / 2.0
        assert body.polar_inertia == pytest.approx(g["density"] * math.pi * r ** 4 * g["face_width"] / 2.0,
                                                   rel=1e-12)
    k_m = model.config["mesh"]["stiffness_mean"] * model.config["mesh"]["stiffness_scale"]
    f_ref = math.sqrt(k_m * cbb ** 2 * (ref["rb1"] ** 2 / i1 + ref["rb2"] ** 2 / i2)) / (2.0 * math.pi)

    f_mode, shape = mesh_torsion_mode(model)
    assert f_mode == pytest.approx(f_ref, rel=1e-2)
    assert "torsion" in model.describe_mode(shape)
    # it is also the lowest mode of this stiff, light system apart from the free rolling (whose numerical
    # eigenvalue is round-off of order eps * the largest eigenvalue here, so it is not tested)
    all_f = model.natural_frequencies(include_rigid=True)
    assert np.sum(all_f < 0.5 * f_ref) == 1
    assert all_f[1] == pytest.approx(f_ref, rel=1e-2)
    # two-inertia shape: the gears turn the same way (both raise the mesh deflection), I1 th1 / rb1 = I2 th2 / rb2
    th1, th2 = shape[model.gear_dofs[5]], shape[model.gear_dofs[11]]
    assert th1 * th2 > 0.0
    assert (i1 * th1 / ref["rb1"]) == pytest.approx(i2 * th2 / ref["rb2"], rel=1e-2)


# ------------------------------------------------------------------------------------------------------------
# 3. static equilibrium
# ------------------------------------------------------------------------------------------------------------
def dead(x: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.where(x > b, x - b, np.where(x < -b, x + b, 0.0))


@pytest.mark.parametrize("case", CASES)
def test_static_equilibrium_balances(case):
    model = model_for(f"model.case={case}")
    cfg = model.config
    ref = reference_geometry(cfg)
    cbb = math.cos(ref["beta_b"])
    torque = cfg["load"]["input_torque"]
    k_m = cfg["mesh"]["stiffness_mean"] * cfg["mesh"]["stiffness_scale"]
    b0 = cfg["mesh"]["half_backlash"]
    force = torque / (ref["rb1"] * cbb)
    assert model.static_mesh_force == pytest.approx(force, rel=1e-12)

    q = model.static_equilibrium()
    g = model.gear_dofs
    v0 = model.mesh.nominal_direction
    delta = v0 @ q[g]
    assert delta == pytest.approx(b0 + force / k_m, rel=1e-6)

    # bearing dead-zone springs (Eq. 21), written out from the configuration
    b = cfg["bearings"]
    kb = np.array([b["radial_stiffness"] * b["radial_stiffness_scale"]] * 2
                  + [b["axial_stiffness"] * b["axial_stiffness_scale"]])
    cl = np.zeros(3) if case == "tooth_only" else np.array([b["radial_clearance"]] * 2 + [b["axial_clearance"]])
    xb = q[model.bearing_dofs].reshape(4, 3)
    spring = kb * dead(xb, cl)  # force of each shaft on its bearing (the bearing load)
    n = v0[0:3]
    # The mesh force on the pinion is -F n (Eq. 9 decomposition), on the wheel +F n. Each shaft is a free body
    # loaded by the mesh and its two bearings only, so its bearings carry exactly the mesh force.
    np.testing.assert_allclose(spring[0] + spring[1], -force * n, rtol=0, atol=1e-6 * force)
    np.testing.assert_allclose(spring[2] + spring[3], -force * v0[6:9], rtol=0, atol=1e-6 * force)
    np.testing.assert_allclose(spring[2] + spring[3], force * n, rtol=0, atol=1e-6 * force)

    # moments about the pinion axis: the input torque is carried by the mesh force at rb1 cos(beta_b); with
    # the mesh force magnitude read off the bearing loads (|n| = 1)
    f_bearings = np.linalg.norm(spring[0] + spring[1])
    assert f_bearings * ref["rb1"] * cbb == pytest.approx(torque, rel=1e-6)
    # ... and the wheel's load torque T rb2 / rb1 by the same force at rb2 cos(beta_b)
    f_bearings_2 = np.linalg.norm(spring[2] + spring[3])
    assert f_bearings_2 * ref["rb2"] * cbb == pytest.approx(torque * ref["rb2"] / ref["rb1"], rel=1e-6)

    # tilting moments about the gear centre of each shaft (x, y): bearing reactions at z_b - z_g, bearing tilt
    # springs, mesh moment -F V0[theta_x, theta_y]
    length = cfg["shafts"]["length"]
    n_el = cfg["shafts"]["elements"]
    z_gear = model.gear_node * length / n_el
    k_tilt = b["tilt_stiffness"]
    for shaft, (j0, j1) in enumerate(((0, 1), (2, 3))):
        moment = -force * v0[6 * shaft + 3:6 * shaft + 5].copy()
        for j, node in zip((j0, j1), model.bearing_nodes):
            dz = node * length / n_el - z_gear
            reaction = -spring[j]  # force of the bearing on the shaft
            moment += np.cross([0.0, 0.0, dz], reaction)[0:2]
            moment -= k_tilt * np.array([q[model.dof(shaft, node, "theta_x")], q[model.dof(shaft, node, "theta_y")]])
        assert np.all(np.abs(moment) <= 1e-6 * force * ref["rb1"]), (shaft, moment)

    # full nodal residual with the force law assembled here
    k_lin = model.K_shaft + model.K_bearing
    k_lin[model.bearing_dofs, model.bearing_dofs] -= np.tile(kb, 4)  # those bearing springs are the dead zones
    resid = k_lin @ q - model.P0
    resid[g] += k_m * dead(np.array(delta), np.array(b0)) * v0
    resid[model.bearing_dofs] += spring.ravel()
    assert np.max(np.abs(resid)) <= 1e-6 * force


def test_static_equilibrium_rolling_mode_held_at_zero():
    model = model_for()
    q = model.static_equilibrium()
    rig = model.rigid_modes()
    assert abs(rig[:, 0] @ model.M @ q) <= 1e-9 * np.linalg.norm(q) * math.sqrt(np.trace(model.M))


# ------------------------------------------------------------------------------------------------------------
# 4. the free rolling mode
# ------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides", [(), ("gears.drive_direction=-1", "gears.position_angle_deg=40")])
def test_rolling_mode(overrides):
    model = model_for(*overrides)
    ref = reference_geometry(model.config)
    rig = model.rigid_modes()
    assert rig.shape == (model.n_dof, 1)
    phi = rig[:, 0]
    g = model.gear_dofs
    v0 = model.mesh.nominal_direction
    # (tolerances: an eigenvector of a zero eigenvalue carries round-off of ~1e-9 here)
    assert abs(model.P0 @ phi) <= 1e-7 * np.linalg.norm(model.P0) * np.linalg.norm(phi)
    assert abs(v0 @ phi[g]) <= 1e-7 * np.linalg.norm(v0) * np.linalg.norm(phi[g])
    # pure torsion, uniform along each shaft
    per_node = phi.reshape(2, model.nodes_per_shaft, 6)
    assert np.max(np.abs(per_node[:, :, 0:5])) <= 1e-7 * np.max(np.abs(phi))
    th = per_node[:, :, 5]
    np.testing.assert_allclose(th[0], th[0, 0], rtol=1e-7)
    np.testing.assert_allclose(th[1], th[1, 0], rtol=1e-7)
    # rolling without slip at the base circles
    assert abs(th[0, 0] * ref["rb1"] + th[1, 0] * ref["rb2"]) <= 1e-7 * abs(th[0, 0]) * ref["rb1"]
    assert th[0, 0] * th[1, 0] < 0.0
    # it is a zero-energy mode of K
    assert phi @ model.K @ phi <= 1e-9 * np.max(np.diag(model.K)) * (phi @ phi)


# ------------------------------------------------------------------------------------------------------------
# 5. mesh direction vs geometry
# ------------------------------------------------------------------------------------------------------------
def test_mesh_parameters_match_table1_geometry():
    model = model_for()
    ref = reference_geometry(model.config)
    m = model.mesh
    assert m.rb1 == pytest.approx(ref["rb1"], rel=1e-12)
    assert m.rb2 == pytest.approx(ref["rb2"], rel=1e-12)
    assert m.base_helix_angle == pytest.approx(ref["beta_b"], rel=1e-12)
    assert m.pressure_angle == pytest.approx(ref["alpha_t"], rel=1e-12)
    assert m.centre_distance == pytest.approx(ref["l0"], rel=1e-12)
    # docs/model.md (derived quantities): r1 ~ 45.84 mm, r2 ~ 113.60 mm, a ~ 159.43 mm
    assert ref["l0"] == pytest.approx(0.15943, abs=1e-5)
    # the base circles fit the centre distance at alpha_t: l0 cos(alpha_t) = rb1 + rb2
    assert m.centre_distance * math.cos(m.pressure_angle) == pytest.approx(m.rb1 + m.rb2, rel=1e-12)


@pytest.mark.parametrize("overrides", [(), ("gears.position_angle_deg=30",), ("gears.drive_direction=-1",),
                                       ("gears.drive_direction=-1", "gears.position_angle_deg=40")])
def test_mesh_direction_geometry(overrides):
    model = model_for(*overrides)
    ref = reference_geometry(model.config)
    v0 = model.mesh.nominal_direction
    cbb = math.cos(ref["beta_b"])
    # translational part: the unit contact normal
    assert np.linalg.norm(v0[0:3]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(v0[6:9], -v0[0:3], atol=1e-15)
    # transverse part at 90 deg - alpha_t from the centre line (turned by s)
    psi = ref["phi0"]
    ang = math.atan2(v0[1], v0[0]) - psi
    ang = math.atan2(math.sin(ang), math.cos(ang))
    assert ang == pytest.approx(ref["s"] * (math.pi / 2 - ref["alpha_t"]), abs=1e-9)
    # torsional arms
    assert v0[5] == pytest.approx(ref["s"] * ref["rb1"] * cbb, rel=1e-12)
    assert v0[11] == pytest.approx(ref["s"] * ref["rb2"] * cbb, rel=1e-12)
    # moment parts: r x n at the base tangent points of the line of action
    c1, c2, t1, t2, n = base_tangent_points(ref)
    np.testing.assert_allclose(v0[0:3], n, atol=1e-12)
    # the tangent points are on the base circles, their radii perpendicular to the transverse normal, and the
    # line joining them is the transverse line of action
    assert np.linalg.norm(t1 - c1) == pytest.approx(ref["rb1"], rel=1e-12)
    assert np.linalg.norm(t2 - c2) == pytest.approx(ref["rb2"], rel=1e-12)
    nt = n.copy()
    nt[2] = 0.0
    assert abs((t1 - c1) @ nt) < 1e-15 and abs((t2 - c2) @ nt) < 1e-15
    d = t2 - t1
    assert abs(d[0] * nt[1] - d[1] * nt[0]) < 1e-15
    assert d @ nt > 0.0  # from T1 to T2 along the push direction
    # the pinion, turning about s z, moves its tangent point along +n_t: it pushes the wheel along +n
    vel = np.cross([0.0, 0.0, ref["s"]], t1 - c1)
    assert vel @ nt == pytest.approx(np.linalg.norm(vel) * np.linalg.norm(nt), rel=1e-12)
    np.testing.assert_allclose(v0[3:6], np.cross(t1 - c1, n), atol=1e-14)
    np.testing.assert_allclose(v0[9:12], -np.cross(t2 - c2, n), atol=1e-14)


def flank_approach(q12: np.ndarray, c1, c2, p1, p2, n) -> float:
    """Approach along n of the pinion material point at p1 and the wheel material point at p2 under the finite
    rigid motions (translation, rotation vector) of each gear body."""
    u1 = q12[0:3] + rotation(q12[3:6]) @ (p1 - c1) - (p1 - c1)
    u2 = q12[6:9] + rotation(q12[9:12]) @ (p2 - c2) - (p2 - c2)
    return float(n @ (u1 - u2))


@pytest.mark.parametrize("helix_deg, drive, phi0_deg", [(0.0, 1, 30.0), (0.0, -1, 40.0), (15.0, 1, 30.0),
                                                      (15.0, -1, 40.0)])
def test_mesh_direction_finite_difference(helix_deg, drive, phi0_deg):
    model = model_for(f"gears.helix_angle_deg={helix_deg}", f"gears.drive_direction={drive}",
                      f"gears.position_angle_deg={phi0_deg}")
    ref = reference_geometry(model.config)
    v0 = model.mesh.nominal_direction
    c1, c2, t1, t2, n = base_tangent_points(ref)
    rng = np.random.default_rng(7)
    eps = 1e-7
    for _ in range(5):
        q = rng.standard_normal(12)
        q[0:3] *= 1e-3
        q[6:9] *= 1e-3  # mm-size translations against ~0.1 rad-size rotations * 0.1 m arms
        q[3:6] *= 1e-2
        q[9:12] *= 1e-2
        lin = v0 @ q
        if helix_deg == 0.0:
            # spur: one contact point anywhere on the transverse line of action, both bodies
            for frac in (0.0, 0.3, 0.5, 1.0):
                p = t1 + frac * (t2 - t1)
                fd = flank_approach(eps * q, c1, c2, p, p, n) / eps
                assert fd == pytest.approx(lin, rel=1e-5, abs=1e-12)
        else:
            # helical: Eq. 3 takes each gear's moments about its own base tangent point (mid-face)
            fd = flank_approach(eps * q, c1, c2, t1, t2, n) / eps
            assert fd == pytest.approx(lin, rel=1e-5, abs=1e-12)
            # translations and the torsion terms hold at any point of the plane of action
            qt = q.copy()
            qt[[3, 4, 9, 10]] = 0.0
            p = t1 + 0.4 * (t2 - t1) + np.array([0.0, 0.0, 0.01])
            fd = flank_approach(eps * qt, c1, c2, p, p, n) / eps
            assert fd == pytest.approx(v0 @ qt, rel=1e-5, abs=1e-12)


@pytest.mark.parametrize("helix_deg, drive, phi0_deg", [(0.0, 1, 30.0), (15.0, 1, 30.0), (15.0, -1, 40.0)])
def test_mesh_direction_rigid_motion_of_the_pair(helix_deg, drive, phi0_deg):
    """Moving both gears as one rigid body must not deflect the mesh: any common translation, and the common
    rotation about z (about the pinion axis: the wheel centre then moves by theta e_z x C2). For a spur pair the
    common tilts too; for a helical pair Eq. 3 takes the two gears' moments at different points (T1, T2), and
    a common tilt about n_t x e_z deflects it by -|T2 - T1| sin(beta_b) per rad (the paper's convention,
    checked here so that a change of it is noticed)."""
    model = model_for(f"gears.helix_angle_deg={helix_deg}", f"gears.drive_direction={drive}",
                      f"gears.position_angle_deg={phi0_deg}")
    ref = reference_geometry(model.config)
    v0 = model.mesh.nominal_direction
    c1, c2, t1, t2, n = base_tangent_points(ref)
    for k in range(3):
        q = np.zeros(12)
        q[k] = q[6 + k] = 1.0
        assert abs(v0 @ q) < 1e-15
    for k in range(3):
        omega = np.zeros(3)
        omega[k] = 1.0
        q = np.concatenate([np.zeros(3), omega, np.cross(omega, c2 - c1), omega])
        if k == 2 or helix_deg == 0.0:
            assert abs(v0 @ q) < 1e-15
        else:
            nt = n.copy()
            nt[2] = 0.0
            nt /= np.linalg.norm(nt)
            expected = -np.linalg.norm(t2 - t1) * math.sin(ref["beta_b"]) * omega @ np.cross(nt, [0.0, 0.0, 1.0])
            assert v0 @ q == pytest.approx(expected, rel=1e-12, abs=1e-16)


def test_mesh_direction_at_matches_nominal():
    model = model_for()
    np.testing.assert_array_equal(model.mesh_direction_at(model.mesh.nominal_line_of_action_angle),
                                  model.mesh.nominal_direction)


# ------------------------------------------------------------------------------------------------------------
# 6. drive direction
# ------------------------------------------------------------------------------------------------------------
def test_reverse_drive_mirrors_line_of_action_and_load():
    fwd = model_for()
    rev = model_for("gears.drive_direction=-1")
    v_f, v_r = fwd.mesh.nominal_direction, rev.mesh.nominal_direction
    assert v_r[0] == pytest.approx(v_f[0], rel=1e-14)
    assert v_r[1] == pytest.approx(-v_f[1], rel=1e-14)
    assert v_r[5] == pytest.approx(-v_f[5], rel=1e-14)
    assert v_r[11] == pytest.approx(-v_f[11], rel=1e-14)
    # the full mirror y -> -y about the centre line: translations (x, -y, z), rotation vector (-tx, ty, -tz)
    mirror = np.tile([1.0, -1.0, 1.0, -1.0, 1.0, -1.0], 2)
    np.testing.assert_allclose(v_r, mirror * v_f, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rev.P0, -fwd.P0)
    assert np.count_nonzero(fwd.P0) == 2
    assert fwd.P0[fwd.gear_dofs[5]] == pytest.approx(fwd.config["load"]["input_torque"])
    # the mirrored system has the same spectrum
    np.testing.assert_allclose(rev.natural_frequencies()[:20], fwd.natural_frequencies()[:20], rtol=1e-9)
    # ... and the mirrored static deflection (theta_z too, since the torques flip with the flank)
    q_f, q_r = fwd.static_equilibrium(), rev.static_equilibrium()
    node_mirror = np.tile([1.0, -1.0, 1.0, -1.0, 1.0, -1.0], fwd.n_dof // 6)
    np.testing.assert_allclose(q_r, node_mirror * q_f, rtol=0, atol=1e-6 * np.max(np.abs(q_f)))


# ------------------------------------------------------------------------------------------------------------
# 7. coupled-case geometry in the force law
# ------------------------------------------------------------------------------------------------------------
def run_force_law(law: fl.ForceLaw, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = law.generalised(y, np.zeros(fl.N_PROJ), 0.0, 0.0)
    return q, law.diag.copy()


@pytest.mark.parametrize("case, phi0_deg", [("tooth_only", 0.0), ("uncoupled", 0.0), ("coupled", 0.0),
                                           ("coupled", 30.0)])
def test_force_law_backlash_and_centre_distance(case, phi0_deg):
    model = model_for(f"model.case={case}", f"gears.position_angle_deg={phi0_deg}")
    ref = reference_geometry(model.config)
    law = fl.ForceLaw(model)
    b0 = model.config["mesh"]["half_backlash"]
    rb_sum, l0, a0 = ref["rb1"] + ref["rb2"], ref["l0"], ref["alpha_t"]
    psi = ref["phi0"]
    _, diag0 = run_force_law(law, np.zeros(fl.N_PROJ))
    assert diag0[fl.D_BACKLASH] == pytest.approx(2.0 * b0, rel=1e-9)
    assert diag0[fl.D_CENTRE] == pytest.approx(l0, rel=1e-14)
    for d in (-5e-6, 1e-6, 1e-5, 5e-5):
        y = np.zeros(fl.N_PROJ)
        y[fl.Y_DX], y[fl.Y_DY] = d * math.cos(psi), d * math.sin(psi)  # the wheel centre moves radially out
        _, diag = run_force_law(law, y)
        assert diag[fl.D_CENTRE] == pytest.approx(l0 + d, rel=1e-13)
        change = diag[fl.D_BACKLASH] - diag0[fl.D_BACKLASH]
        if case == "coupled":
            expected = 2.0 * rb_sum * (inv(math.acos(rb_sum / (l0 + d))) - inv(a0))
            # small-offset slope 2 sin(alpha0) (test_backlash_geometry.py) as a sanity check of the reference
            assert expected == pytest.approx(2.0 * math.sin(a0) * d, rel=2e-3)
            assert change == pytest.approx(expected, rel=1e-6, abs=1e-15)
        else:
            assert change == 0.0


@pytest.mark.parametrize("drive", [1, -1])
def test_force_law_coupled_line_of_action(drive):
    """In the coupled case the mesh force direction of Eq. 9 follows phi = alpha(t) - s psi(t) (Eq. 2, 6). (At
    phase 0 of the mesh with phi_1 = 0 the transmission error is zero.)"""
    model = model_for("model.case=coupled", f"gears.drive_direction={drive}", "mesh.te_phase=0")
    ref = reference_geometry(model.config)
    law = fl.ForceLaw(model)
    rb_sum, l0, bb = ref["rb1"] + ref["rb2"], ref["l0"], ref["beta_b"]
    k_mean = model.config["mesh"]["stiffness_mean"] * model.config["mesh"]["stiffness_scale"]
    b0 = model.config["mesh"]["half_backlash"]
    dx, dy = 4e-5, -3e-5
    y = np.zeros(fl.N_PROJ)
    y[fl.Y_DX], y[fl.Y_DY] = dx, dy
    y[fl.Y_C] = 1e-4  # a deflection well beyond the backlash (C does not depend on phi)
    _, diag = run_force_law(law, y)
    centre = math.hypot(l0 + dx, dy)
    alpha = math.acos(rb_sum / centre)
    psi = math.atan2(dy, l0 + dx)
    phi = alpha - drive * psi
    half_b = b0 + rb_sum * (inv(alpha) - inv(ref["alpha_t"]))
    k_m = k_mean + model.mesh.stiffness_amplitude * fl.tvms_shape(law.table, 0.0)
    force = k_m * (1e-4 - half_b)
    assert diag[fl.D_FORCE] == pytest.approx(force, rel=1e-9)
    assert diag[fl.D_FX] == pytest.approx(force * math.cos(bb) * math.sin(phi), rel=1e-9)
    assert diag[fl.D_FY] == pytest.approx(force * drive * math.cos(bb) * math.cos(phi), rel=1e-9)
    assert diag[fl.D_FZ] == pytest.approx(force * math.sin(bb), rel=1e-9)


# ------------------------------------------------------------------------------------------------------------
# 8. matrix sanity
# ------------------------------------------------------------------------------------------------------------
def test_matrix_sanity():
    model = model_for()
    n = model.n_dof
    cfg = model.config
    assert n == 2 * 6 * (cfg["shafts"]["elements"] + 1) == 252
    for mat in (model.M, model.K, model.C):
        assert mat.shape == (n, n)
        np.testing.assert_array_equal(mat, mat.T)
    np.linalg.cholesky(model.M)  # positive definite
    w = np.linalg.eigvalsh(model.K)
    scale = w[-1]
    assert w[0] >= -1e-12 * scale
    assert np.sum(np.abs(w) < 1e-12 * scale) == 1
    assert w[1] > 1e-9 * scale  # a clear gap to the next eigenvalue
    # generalised problem: exactly one mode below 1 Hz
    f = model.natural_frequencies(include_rigid=True)
    assert np.sum(f < 1.0) == 1 and f[1] > 10.0
    # the mean mesh stiffness sits on the gear DOFs only, along V0
    v0 = model.mesh.nominal_direction
    g = model.gear_dofs
    k_m = cfg["mesh"]["stiffness_mean"] * cfg["mesh"]["stiffness_scale"]
    np.testing.assert_allclose(model.K_mesh[np.ix_(g, g)], k_m * np.outer(v0, v0), rtol=1e-14)
    assert np.count_nonzero(np.delete(np.delete(model.K_mesh, g, 0), g, 1)) == 0
    # the gear bodies' masses on their nodes
    for shaft, body in ((0, model.pinion), (1, model.wheel)):
        i = model.dof(shaft, model.gear_node, "theta_z")
        rho, jp, le = (cfg["shafts"]["density"],
                       math.pi * (cfg["shafts"]["outer_diameter"] ** 4 - cfg["shafts"]["inner_diameter"] ** 4) / 32,
                       cfg["shafts"]["length"] / cfg["shafts"]["elements"])
        # two shaft elements meet at the gear node: 2 * rho Jp Le / 3 of consistent torsional mass
        assert model.M[i, i] == pytest.approx(body.polar_inertia + 2.0 * rho * jp * le / 3.0, rel=1e-12)
    # total translational mass in x: shafts + gears
    ones_x = np.zeros(n)
    ones_x[0::6] = 1.0
    a = math.pi * (cfg["shafts"]["outer_diameter"] ** 2 - cfg["shafts"]["inner_diameter"] ** 2) / 4
    m_total = 2 * cfg["shafts"]["density"] * a * cfg["shafts"]["length"] + model.pinion.mass + model.wheel.mass
    assert ones_x @ model.M @ ones_x == pytest.approx(m_total, rel=1e-12)


def test_labels_and_indexing():
    model = model_for()
    labels = model.labels
    assert len(labels) == model.n_dof
    assert len(set(labels)) == model.n_dof
    g = model.gear_dofs
    assert len(g) == 12 and len(model.bearing_dofs) == 12
    names = ("x", "y", "z", "theta_x", "theta_y", "theta_z")
    for j, dof in enumerate(g[:6]):
        assert "pinion" in labels[dof] and labels[dof].startswith("shaft1.") and f".{names[j]} " in labels[dof]
    for j, dof in enumerate(g[6:]):
        assert "wheel" in labels[dof] and labels[dof].startswith("shaft2.") and f".{names[j]} " in labels[dof]
    for j, dof in enumerate(model.bearing_dofs):
        name = BEARING_NAMES[j // 3]
        assert name in labels[dof] and "bearing" in labels[dof]
        assert labels[dof].startswith("shaft1." if j < 6 else "shaft2.")
        assert f".{('x', 'y', 'z')[j % 3]} " in labels[dof]
    assert sum("pinion" in s and "bearing" not in s for s in labels) == 6
    assert sum("wheel" in s and "bearing" not in s for s in labels) == 6
    assert sum("bearing" in s for s in labels) == 24  # 4 nodes x 6 DOF
    # gear node at mid-span, bearings at the ends
    assert model.gear_node * 2 == model.config["shafts"]["elements"]
    assert model.bearing_nodes == (0, model.config["shafts"]["elements"])
    np.testing.assert_array_equal(model.nonlinear_dofs, np.concatenate([g, model.bearing_dofs]))


# ------------------------------------------------------------------------------------------------------------
# 9. modes and Rayleigh damping
# ------------------------------------------------------------------------------------------------------------
def test_modes_and_rayleigh_damping():
    model = model_for()
    f = model.natural_frequencies()
    assert f[0] > 1.0
    assert np.all(np.diff(f) >= 0.0)
    phi = model.mode_shapes()
    assert phi.shape == (model.n_dof, len(f))
    # mass-normalised and K-orthogonal
    np.testing.assert_allclose(phi.T @ model.M @ phi, np.eye(len(f)), atol=1e-8)
    np.testing.assert_allclose(np.diag(phi.T @ model.K @ phi), (2 * math.pi * f) ** 2, rtol=1e-8)

    zeta = model.config["shafts"]["rayleigh_damping_ratio"]
    alpha, beta = model.rayleigh_alpha, model.rayleigh_beta
    w = 2.0 * math.pi * f
    for i in (0, 1):
        assert alpha / (2.0 * w[i]) + beta * w[i] / 2.0 == pytest.approx(zeta, abs=1e-9)
        # the same ratio from the assembled C: phi^T C phi = 2 zeta w for a mass-normalised mode
        assert phi[:, i] @ model.C @ phi[:, i] / (2.0 * w[i]) == pytest.approx(zeta, rel=1e-8)
    # between the two anchor frequencies the Rayleigh ratio dips below zeta, above them it grows
    zr = alpha / (2.0 * w) + beta * w / 2.0
    assert np.all(zr[2:] >= zeta * (1 - 1e-12))
    np.testing.assert_allclose(model.C, alpha * model.M + beta * model.K, rtol=0, atol=1e-12 * np.abs(model.C).max())


def test_describe_mode_reports_kind():
    model = model_for()
    phi = model.mode_shapes()
    for i in range(6):
        text = model.describe_mode(phi[:, i])
        assert text.split()[0] in ("lateral", "axial", "tilt", "torsion")
    # a hand-made pure torsion of the wheel shaft
    shape = np.zeros(model.n_dof)
    shape[[model.dof(1, k, "theta_z") for k in range(model.nodes_per_shaft)]] = 1.0
    assert model.describe_mode(shape).startswith("torsion 100% (shaft1 0%, shaft2 100%)")


def test_rolling_mode_is_found_by_deflation_even_for_stiff_light_configs():
    """The rolling mode is built analytically and deflated, not picked by a frequency threshold: a very stiff,
    light configuration (which once pushed its round-off eigenvalue to 15-20 Hz) still has exactly one, with
    K r = 0, and every flexible mode M-orthogonal to it."""
    cfg = load_config(overrides=["shafts.young_modulus=2.09e15", "shafts.density=1.0",
                                 "bearings.radial_stiffness=1e13", "bearings.axial_stiffness=1e13"])
    model = GearboxModel(cfg)
    r = model.rigid_modes()
    assert r.shape == (model.n_dof, 1)
    assert np.linalg.norm(model.K @ r[:, 0]) <= 1e-9 * np.linalg.norm(model.K) * np.linalg.norm(r)
    shapes = model.mode_shapes()
    assert shapes.shape[1] == model.n_dof - 1
    assert np.max(np.abs(shapes.T @ model.M @ r[:, 0])) < 1e-9
    assert model.natural_frequencies()[0] > 1.0


def test_inside_clearance_checks_each_axis_against_its_dead_zone():
    from gearbox_sim_node.model.bearing import inside_clearance

    b = {"radial_stiffness": 5e7, "axial_stiffness": 1e7, "tilt_stiffness": 5e5, "damping": 1e3,
         "radial_clearance": 6e-6, "axial_clearance": 2e-6, "radial_stiffness_scale": 1.0,
         "axial_stiffness_scale": 1.0}
    rows = np.full((4, 12), 1e-5)  # every bearing beyond its clearance on every axis
    rows[1, 4] = -5e-6  # second bearing, y: inside the radial clearance
    rows[2, 11] = 3e-6  # fourth bearing, z: beyond the axial clearance (2 um), still outside
    rows[3, 8] = 1.5e-6  # third bearing, z: inside the axial clearance
    assert inside_clearance(rows, b).tolist() == [False, True, False, True]
    assert inside_clearance(rows, b, case="uncoupled").tolist() == [False, True, False, True]
    assert inside_clearance(rows, b, case="tooth_only").tolist() == [False] * 4  # bearings linear: no dead zone


@pytest.mark.parametrize("case", ["tooth_only", "uncoupled", "coupled"])
def test_the_kernel_clearances_follow_the_case(case):
    """The model hands the force law zero clearance exactly where the case has none."""
    from gearbox_sim_node.model.assembly import GearboxModel
    from gearbox_sim_node.model.config import load_config

    model = GearboxModel(load_config(overrides=[f"model.case={case}"]))
    clearance = model.bearing_translations()[2]
    expected = 0.0 if case == "tooth_only" else 6e-6
    assert clearance.shape == (12,) and np.all(clearance == expected)
