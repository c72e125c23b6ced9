"""Mean mesh stiffness estimate after ISO 6336-1 (method B).

Formulas (ISO 6336-1:2006 clause 9; the same in the 2019 edition for these terms):

* virtual numbers of teeth, ISO definition  ``zn = z / (cos^2(beta_b) * cos(beta))``
  (not the textbook approximation ``z / cos^3(beta)``), ``beta_b = atan(tan(beta) cos(alpha_t))``,
  ``alpha_t = atan(tan(alpha_n) / cos(beta))``;
* theoretical single stiffness ``c'_th = 1 / q'`` in N/(mm*um), with
  ``q' = 0.04723 + 0.15551/zn1 + 0.25791/zn2``.
  SIMPLIFICATION: this is ISO's polynomial with all profile-shift terms dropped (x1 = x2 = 0;
  the full form adds ``-0.00635 x1 - 0.11654 x1/zn1 - 0.00193 x2 - 0.24188 x2/zn2
  + 0.00529 x1^2 + 0.00182 x2^2``). External gears only (for internal gears ISO uses zn2 -> inf);
* basic rack factor ``C_B = [1 + 0.5 (1.2 - h_fP/m_n)] [1 - 0.02 (20 deg - alpha_n)]``
  (``alpha_n`` in degrees, ``h_fP/m_n`` = ``basic_rack_dedendum_factor``);
* single stiffness ``c' = c'_th C_M C_R C_B cos(beta)``; defaults ``C_M = 0.8`` (solid discs,
  theoretical-to-measured correction), ``C_R = 1`` (solid gear blanks);
* mesh stiffness (mean over the mesh cycle, transverse plane) ``c_gamma_alpha = c' (0.75 eps_alpha + 0.25)``.

Not included: the specific-load reduction ISO applies for ``F_t K_A / b < 100 N/mm``, the
material factor ``E / E_steel`` (steel pair assumed), and ``c_gamma_beta = 0.85 c_gamma_alpha``.
ISO states the ``c_gamma_alpha`` formula for ``eps_alpha >= 1.2``; below that it is returned anyway.

Units: ISO stiffnesses are per unit face width in N/(mm*um). Times the face width in mm this is
N/um = 1e6 N/m; so ``k [N/m] = c [N/(mm um)] * b [mm] * 1e6 = c * b[m] * 1e9``.
"""

from __future__ import annotations

import math


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive real number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def single_pair_stiffness_theoretical(zn1: float, zn2: float) -> float:
    """Theoretical single stiffness ``c'_th = 1/q'`` in N/(mm*um) for virtual numbers of teeth
    ``zn1`` (pinion), ``zn2`` (wheel); ``q' = 0.04723 + 0.15551/zn1 + 0.25791/zn2``
    (ISO 6336-1 with zero profile shift). ``math.inf`` is accepted for a rack / internal gear."""
    z1 = _positive("zn1", zn1) if zn1 != math.inf else math.inf
    z2 = _positive("zn2", zn2) if zn2 != math.inf else math.inf
    q = 0.04723 + 0.15551 / z1 + 0.25791 / z2
    return 1.0 / q


def mean_mesh_stiffness_iso6336(z1, z2, normal_module_m, normal_pressure_angle_rad, helix_angle_rad,
                                face_width_m, contact_ratio_profile,
                                basic_rack_dedendum_factor=1.25, C_M=0.8, C_R=1.0) -> dict:
    """ISO 6336-1 method B estimate of the single-pair and mean mesh stiffness.

    Inputs in SI (module and face width in metres, angles in radians). ``normal_module_m`` enters
    only through the ratio ``h_fP/m_n = basic_rack_dedendum_factor`` and is validated for consistency
    of the call. Returns a dict:

    ``zn1, zn2`` virtual numbers of teeth (ISO definition);
    ``c_prime_th``, ``c_prime``, ``c_gamma_alpha`` in N/(mm*um); ``C_B`` (dimensionless);
    ``single_pair_stiffness_N_per_m = c' * b``, ``mean_mesh_stiffness_N_per_m = c_gamma_alpha * b``.
    """
    for name, v in (("z1", z1), ("z2", z2)):
        if isinstance(v, bool) or _positive(name, v) < 1.0:
            raise ValueError(f"{name} must be a number of teeth >= 1, got {v!r}")
    _positive("normal_module_m", normal_module_m)
    b_m = _positive("face_width_m", face_width_m)
    alpha_n = _positive("normal_pressure_angle_rad", normal_pressure_angle_rad)
    if alpha_n >= math.pi / 2:
        raise ValueError(f"normal_pressure_angle_rad must be in (0, pi/2), got {normal_pressure_angle_rad!r}")
    try:
        beta = float(helix_angle_rad)
    except (TypeError, ValueError):
        raise ValueError(f"helix_angle_rad must be a real number in (-pi/2, pi/2), got {helix_angle_rad!r}") from None
    if not math.isfinite(beta) or not (0.0 <= abs(beta) < math.pi / 2):
        raise ValueError(f"helix_angle_rad must be in (-pi/2, pi/2), got {helix_angle_rad!r}")
    beta = abs(beta)
    eps_a = _positive("contact_ratio_profile", contact_ratio_profile)
    if eps_a < 1.0:
        raise ValueError(f"contact_ratio_profile must be >= 1 (accepted range: >= 1), got {contact_ratio_profile!r}")
    hfp = _positive("basic_rack_dedendum_factor", basic_rack_dedendum_factor)
    cm = _positive("C_M", C_M)
    cr = _positive("C_R", C_R)

    alpha_t = math.atan(math.tan(alpha_n) / math.cos(beta))
    beta_b = math.atan(math.tan(beta) * math.cos(alpha_t))
    denom = math.cos(beta_b) ** 2 * math.cos(beta)
    zn1 = float(z1) / denom
    zn2 = float(z2) / denom

    c_th = single_pair_stiffness_theoretical(zn1, zn2)
    alpha_n_deg = math.degrees(alpha_n)
    C_B = (1.0 + 0.5 * (1.2 - hfp)) * (1.0 - 0.02 * (20.0 - alpha_n_deg))
    c_prime = c_th * cm * cr * C_B * math.cos(beta)
    c_ga = c_prime * (0.75 * eps_a + 0.25)

    b_mm = b_m * 1e3
    to_N_per_m = b_mm * 1e6          # N/(mm um) * mm = N/um = 1e6 N/m
    return {
        "zn1": zn1,
        "zn2": zn2,
        "c_prime_th": c_th,
        "C_B": C_B,
        "c_prime": c_prime,
        "c_gamma_alpha": c_ga,
        "mean_mesh_stiffness_N_per_m": c_ga * to_N_per_m,
        "single_pair_stiffness_N_per_m": c_prime * to_N_per_m,
    }
