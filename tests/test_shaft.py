"""Tests of gearbox_sim_node.model.shaft against independent analytic references.

All references are closed-form beam/rod theory, not values printed by the code:
Timoshenko simply-supported dispersion relation, Euler-Bernoulli free-free
roots, rod wave speeds, the Timoshenko three-point-bending deflection and the
rigid-body kinematics of the small-rotation vector.
"""

import numpy as np
import pytest
import scipy.linalg as sla

from gearbox_sim_node.model.shaft import (
    ShaftSection,
    assemble_uniform_shaft,
    cowper_shear_coefficient,
    timoshenko_element_matrices,
)

E = 2.09e11  # Pa
RHO = 7850.0  # kg/m^3
NU = 0.3

# The project's hollow shaft: D = 50 mm, d = 40 mm, L = 100 mm.
D_OUT = 0.050
D_IN = 0.040
L_PROJECT = 0.100
# Stubby beam (L/D = 6) on which shear and rotary inertia matter.
L_STUBBY = 0.300


@pytest.fixture(scope="module")
def section():
    return ShaftSection(
        outer_diameter=D_OUT, inner_diameter=D_IN, young_modulus=E, density=RHO, poisson_ratio=NU
    )


def plane_dofs(n_nodes, plane):
    """Global DOF indices [u_0, rot_0, u_1, rot_1, ...] of one bending plane."""
    if plane == "xz":
        t, r = 0, 4  # x, theta_y
    else:
        t, r = 1, 3  # y, theta_x
    return np.ravel([[6 * i + t, 6 * i + r] for i in range(n_nodes)])


def sub(A, idx):
    return A[np.ix_(idx, idx)]


def timoshenko_ss_omega(sec, length, n):
    """Lower-branch natural frequency (rad/s) of mode n of a simply supported
    uniform Timoshenko beam.

    Timoshenko's equations (w: deflection, psi: section rotation)
        rho A w_tt = kGA (w'' - psi')
        rho I psi_tt = EI psi'' + kGA (w' - psi)
    with w = W sin(q z), psi = Psi cos(q z), q = n pi / L (exact for SS) give
        (kGA q^2 - rho A w^2) W - kGA q Psi = 0
        -kGA q W + (EI q^2 + kGA - rho I w^2) Psi = 0
    and the determinant is a quadratic in w^2:
        (rho A)(rho I) w^4 - [rho A (EI q^2 + kGA) + rho I kGA q^2] w^2 + kGA EI q^4 = 0.
    """
    EI = sec.young_modulus * sec.second_moment
    kGA = sec.kappa * sec.shear_modulus * sec.area
    rA = sec.density * sec.area
    rI = sec.density * sec.second_moment
    q = n * np.pi / length
    a = rA * rI
    b = -(rA * (EI * q**2 + kGA) + rI * kGA * q**2)
    c = kGA * EI * q**4
    lower = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
    return np.sqrt(lower)


def euler_bernoulli_ss_omega(sec, length, n):
    q = n * np.pi / length
    return q**2 * np.sqrt(sec.young_modulus * sec.second_moment / (sec.density * sec.area))


def rayleigh_ss_omega(sec, length, n):
    """Rotary inertia but no shear deformation (kGA -> infinity)."""
    q = n * np.pi / length
    EI = sec.young_modulus * sec.second_moment
    return np.sqrt(EI * q**4 / (sec.density * sec.area + sec.density * sec.second_moment * q**2))


# ---------------------------------------------------------------------------
# 1. Simply supported Timoshenko beam
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("plane", ["xz", "yz"])
def test_simply_supported_timoshenko_frequencies(section, plane):
    n_el = 32
    M, K = assemble_uniform_shaft(section, L_STUBBY, n_el)
    idx = plane_dofs(n_el + 1, plane)
    keep = np.delete(idx, [0, 2 * n_el])  # pin: remove lateral translation at both ends
    lam = sla.eigh(sub(K, keep), sub(M, keep), eigvals_only=True)
    omega_fe = np.sqrt(lam[:4])

    modes = np.arange(1, 5)
    omega_t = np.array([timoshenko_ss_omega(section, L_STUBBY, n) for n in modes])
    omega_eb = np.array([euler_bernoulli_ss_omega(section, L_STUBBY, n) for n in modes])
    omega_r = np.array([rayleigh_ss_omega(section, L_STUBBY, n) for n in modes])

    # The first four modes lie below the thickness-shear cut-off sqrt(kGA/(rho I)),
    # so the sorted FE spectrum is the lower Timoshenko branch.
    cutoff = np.sqrt(
        section.kappa * section.shear_modulus * section.area / (section.density * section.second_moment)
    )
    assert np.all(omega_t < cutoff)

    np.testing.assert_allclose(omega_fe, omega_t, rtol=5e-3)  # measured max 0.40 % (mode 4); O(h^2), 64 el -> 0.10 %
    # Sensitivity: neither Euler-Bernoulli nor a shear-free (Rayleigh) beam would pass.
    assert abs(omega_eb[3] / omega_t[3] - 1.0) > 5e-3
    assert abs(omega_r[3] / omega_t[3] - 1.0) > 5e-3


# ---------------------------------------------------------------------------
# 2. Slender free-free shaft vs Euler-Bernoulli
# ---------------------------------------------------------------------------
BETA_L_FREE_FREE = np.array([4.7300, 7.8532, 10.9956])


def test_free_free_slender_vs_euler_bernoulli(section):
    length = 150 * D_OUT  # L/D = 150: shear and rotary inertia below 0.2 % for mode 3
    n_el = 40
    M, K = assemble_uniform_shaft(section, length, n_el)
    omega_eb = (BETA_L_FREE_FREE / length) ** 2 * np.sqrt(
        section.young_modulus * section.second_moment / (section.density * section.area)
    )

    # Full 6-DOF free-free shaft: exactly 6 rigid-body modes.
    lam = sla.eigh(K, M, eigvals_only=True)
    lam_flex1 = omega_eb[0] ** 2
    n_rigid = int(np.sum(np.abs(lam) < 1e-4 * lam_flex1))
    assert n_rigid == 6
    assert lam[6] > 0.5 * lam_flex1
    # Each bending frequency appears twice (x-z and y-z planes).
    omega_all = np.sqrt(np.clip(lam, 0.0, None))
    for w in omega_eb:
        assert np.sum(np.abs(omega_all / w - 1.0) < 5e-3) >= 2

    for plane in ("xz", "yz"):
        idx = plane_dofs(n_el + 1, plane)
        lam_p = sla.eigh(sub(K, idx), sub(M, idx), eigvals_only=True)
        assert np.all(np.abs(lam_p[:2]) < 1e-4 * lam_flex1)  # translation + tilt
        omega_fe = np.sqrt(lam_p[2:5])
        np.testing.assert_allclose(omega_fe, omega_eb, rtol=5e-3)  # measured max 0.15 % (mode 3, FE below EB)


# ---------------------------------------------------------------------------
# 3. Axial and torsional rod modes, free-free
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["axial", "torsion"])
def test_free_free_rod_modes(section, kind):
    n_el = 60
    M, K = assemble_uniform_shaft(section, L_PROJECT, n_el)
    offset, modulus = (2, section.young_modulus) if kind == "axial" else (5, section.shear_modulus)
    idx = np.arange(n_el + 1) * 6 + offset
    lam = sla.eigh(sub(K, idx), sub(M, idx), eigvals_only=True)
    c = np.sqrt(modulus / section.density)
    f_exact = np.arange(1, 4) * c / (2 * L_PROJECT)
    assert abs(lam[0]) < 1e-8 * (2 * np.pi * f_exact[0]) ** 2  # rigid mode
    f_fe = np.sqrt(lam[1:4]) / (2 * np.pi)
    np.testing.assert_allclose(f_fe, f_exact, rtol=5e-3)  # measured max 0.10 %


# ---------------------------------------------------------------------------
# 4. Static three-point bending with shear
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("plane", ["xz", "yz"])
def test_simply_supported_central_load_deflection(section, plane):
    n_el = 32
    P = 1.0e4  # N
    M, K = assemble_uniform_shaft(section, L_STUBBY, n_el)
    idx = plane_dofs(n_el + 1, plane)
    keep = np.delete(idx, [0, 2 * n_el])
    f = np.zeros(K.shape[0])
    mid = n_el // 2
    trans = 0 if plane == "xz" else 1
    f[6 * mid + trans] = P
    q = np.zeros(K.shape[0])
    q[keep] = np.linalg.solve(sub(K, keep), f[keep])

    EI = section.young_modulus * section.second_moment
    kGA = section.kappa * section.shear_modulus * section.area
    delta_eb = P * L_STUBBY**3 / (48 * EI)
    delta_t = delta_eb + P * L_STUBBY / (4 * kGA)

    delta_fe = q[6 * mid + trans]
    assert delta_fe > 0.0  # deflects along the load in both planes
    assert delta_fe == pytest.approx(delta_t, rel=5e-3)  # measured 2.5e-14 (nodally exact)
    assert abs(delta_eb / delta_t - 1.0) > 1e-2  # EB alone is 14 % low here

    # End section rotation (bending only): psi(0) = P L^2 / (16 EI), with
    # theta_y = +dx/dz in x-z but theta_x = -dy/dz in y-z.
    psi0 = P * L_STUBBY**2 / (16 * EI)
    theta0 = q[4] if plane == "xz" else q[3]
    expected = psi0 if plane == "xz" else -psi0
    assert theta0 == pytest.approx(expected, rel=5e-3)


# ---------------------------------------------------------------------------
# 5. Rigid-body modes and the rotation sign convention
# ---------------------------------------------------------------------------
def rigid_vector(z, kind, a=1.0e-3):
    q = np.zeros((len(z), 6))
    if kind == "tx":
        q[:, 0] = a
    elif kind == "ty":
        q[:, 1] = a
    elif kind == "tz":
        q[:, 2] = a
    elif kind == "torsion":
        q[:, 5] = a
    elif kind == "rot_x":  # small rotation a about +x: dy = -z a
        q[:, 1] = -z * a
        q[:, 3] = a
    elif kind == "rot_y":  # small rotation a about +y: dx = +z a
        q[:, 0] = z * a
        q[:, 4] = a
    elif kind == "rot_x_wrong":
        q[:, 1] = +z * a
        q[:, 3] = a
    elif kind == "rot_y_wrong":
        q[:, 0] = -z * a
        q[:, 4] = a
    return q.ravel()


@pytest.mark.parametrize("kind", ["tx", "ty", "tz", "torsion", "rot_x", "rot_y"])
def test_rigid_body_in_null_space(section, kind):
    n_el = 10
    M, K = assemble_uniform_shaft(section, L_PROJECT, n_el)
    z = np.linspace(0.0, L_PROJECT, n_el + 1)
    q = rigid_vector(z, kind)
    residual = np.linalg.norm(K @ q) / (np.linalg.norm(K, 2) * np.linalg.norm(q))
    assert residual < 1e-13  # measured <= 1e-18


@pytest.mark.parametrize("kind", ["rot_x_wrong", "rot_y_wrong"])
def test_wrong_rotation_sign_not_in_null_space(section, kind):
    n_el = 10
    M, K = assemble_uniform_shaft(section, L_PROJECT, n_el)
    z = np.linspace(0.0, L_PROJECT, n_el + 1)
    q = rigid_vector(z, kind)
    residual = np.linalg.norm(K @ q) / (np.linalg.norm(K, 2) * np.linalg.norm(q))
    # ||K|| is dominated by the axial/shear stiffness; measured 4.5e-4, i.e.
    # ~15 orders of magnitude above the correct-sign residual.
    assert residual > 1e-6


# ---------------------------------------------------------------------------
# 6. Cowper shear coefficient and input validation
# ---------------------------------------------------------------------------
def test_cowper_solid_circle():
    assert cowper_shear_coefficient(0.3, 0.0, 0.05) == pytest.approx(6 * 1.3 / 8.8, rel=1e-12)
    assert cowper_shear_coefficient(0.3, 0.0, 0.05) == pytest.approx(0.8864, abs=1e-4)


def test_cowper_thin_walled_limit():
    nu = 0.3
    kappa = cowper_shear_coefficient(nu, 0.05 * (1 - 1e-7), 0.05)
    assert kappa == pytest.approx(2 * (1 + nu) / (4 + 3 * nu), rel=1e-6)


def test_cowper_hollow_hand_value():
    # m = 0.8, nu = 0.3: 6*1.3*1.64^2 / (8.8*1.64^2 + 23.6*0.64)
    expected = 6 * 1.3 * 1.64**2 / (8.8 * 1.64**2 + 23.6 * 0.64)
    assert cowper_shear_coefficient(0.3, 0.04, 0.05) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "nu, di, do",
    [
        (0.3, -0.01, 0.05),  # negative inner diameter
        (0.3, 0.05, 0.05),  # no wall
        (0.3, 0.06, 0.05),  # inner > outer
        (0.3, 0.0, 0.0),  # zero outer
        (0.3, 0.0, -0.05),  # negative outer
        (0.6, 0.0, 0.05),  # nu > 0.5
        (-1.0, 0.0, 0.05),  # nu <= -1
        (float("nan"), 0.0, 0.05),
    ],
)
def test_cowper_bad_inputs(nu, di, do):
    with pytest.raises(ValueError):
        cowper_shear_coefficient(nu, di, do)


def test_section_properties_and_validation(section):
    assert section.area == pytest.approx(np.pi * (D_OUT**2 - D_IN**2) / 4)
    assert section.second_moment == pytest.approx(np.pi * (D_OUT**4 - D_IN**4) / 64)
    assert section.polar_moment == pytest.approx(2 * section.second_moment)
    assert section.shear_modulus == pytest.approx(E / 2.6)
    assert section.kappa == pytest.approx(cowper_shear_coefficient(NU, D_IN, D_OUT))
    override = ShaftSection(D_OUT, D_IN, E, RHO, NU, shear_coefficient=0.5)
    assert override.kappa == 0.5
    for kwargs in (
        dict(young_modulus=0.0),
        dict(density=-1.0),
        dict(inner_diameter=D_OUT),
        dict(poisson_ratio=0.7),
        dict(shear_coefficient=0.0),
    ):
        args = dict(
            outer_diameter=D_OUT, inner_diameter=D_IN, young_modulus=E, density=RHO, poisson_ratio=NU
        )
        args.update(kwargs)
        with pytest.raises(ValueError):
            ShaftSection(**args)


@pytest.mark.parametrize("length, n_el", [(0.1, 0), (0.1, -3), (0.1, 2.5), (0.0, 4), (-0.1, 4)])
def test_assemble_bad_inputs(section, length, n_el):
    with pytest.raises(ValueError):
        assemble_uniform_shaft(section, length, n_el)


def test_element_bad_length(section):
    with pytest.raises(ValueError):
        timoshenko_element_matrices(section, 0.0)


# ---------------------------------------------------------------------------
# 7. Matrix properties and mass
# ---------------------------------------------------------------------------
def test_element_matrices_shape_and_symmetry(section):
    M, K = timoshenko_element_matrices(section, 0.0125)
    assert M.shape == K.shape == (12, 12)
    np.testing.assert_array_equal(M, M.T)
    np.testing.assert_array_equal(K, K.T)


def test_assembled_matrix_properties_and_mass(section):
    n_el = 8
    M, K = assemble_uniform_shaft(section, L_PROJECT, n_el)
    assert M.shape == K.shape == (6 * (n_el + 1),) * 2
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-14 * np.abs(K).max())
    assert np.linalg.eigvalsh(M).min() > 0.0  # positive definite
    np.linalg.cholesky(M)
    eig_k = np.linalg.eigvalsh(K)
    assert eig_k.min() > -1e-12 * eig_k.max()  # positive semi-definite

    z = np.linspace(0.0, L_PROJECT, n_el + 1)
    mass = RHO * section.area * L_PROJECT
    for kind in ("tx", "ty", "tz"):
        u = rigid_vector(z, kind, a=1.0)
        assert u @ M @ u == pytest.approx(mass, rel=1e-12)
    # Polar mass moment of inertia rho J L.
    u = rigid_vector(z, "torsion", a=1.0)
    assert u @ M @ u == pytest.approx(RHO * section.polar_moment * L_PROJECT, rel=1e-12)
    # Diametral mass moment about the axis through node 0: rho A L^3/3 + rho I L
    # (translational + rotary inertia; consistent mass is exact for a linear field).
    j_d = RHO * section.area * L_PROJECT**3 / 3 + RHO * section.second_moment * L_PROJECT
    for kind in ("rot_x", "rot_y"):
        u = rigid_vector(z, kind, a=1.0)
        assert u @ M @ u == pytest.approx(j_d, rel=1e-12)


def test_single_element_assembly_equals_element(section):
    Me, Ke = timoshenko_element_matrices(section, L_PROJECT)
    M, K = assemble_uniform_shaft(section, L_PROJECT, 1)
    np.testing.assert_array_equal(M, Me)
    np.testing.assert_array_equal(K, Ke)
