"""Timoshenko shaft finite elements (uniform hollow circular section).

Conventions
-----------
* SI units throughout; z is the shaft axis.
* Each node carries 6 DOF, in this order::

      [x, y, z, theta_x, theta_y, theta_z]

  two lateral translations (m), the axial translation (m), two tilts (rad)
  and the torsion angle (rad).  Rotations are components of a right-handed
  small-rotation vector, so for a rigid rotation ``theta_y = +dx/dz`` and
  ``theta_x = -dy/dz``.
* An element DOF vector is node-major: ``[node a (6 DOF), node b (6 DOF)]``.

The bending matrices are those of the cylindrical Timoshenko element in
Friswell, Penny, Garvey & Lees, *Dynamics of Rotating Machines* (2010), ch. 5
(consistent translational and rotary-inertia mass with the shear parameter
``phi``).  The element reproduces the exact static nodal deflections of a
uniform Timoshenko beam.  No gyroscopic matrix is provided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DOF_PER_NODE",
    "cowper_shear_coefficient",
    "ShaftSection",
    "timoshenko_element_matrices",
    "assemble_uniform_shaft",
]

DOF_PER_NODE = 6

# Local element DOF indices (node-major, 6 DOF per node).
_XZ = np.array([0, 4, 6, 10])  # x_a, theta_y_a, x_b, theta_y_b   (theta_y = +dx/dz)
_YZ = np.array([1, 3, 7, 9])  # y_a, theta_x_a, y_b, theta_x_b   (theta_x = -dy/dz)
_AXIAL = np.array([2, 8])
_TORSION = np.array([5, 11])
# theta_x = -dy/dz: the y-z plane matrices are the x-z ones with the rotation
# DOFs negated, i.e. T @ B @ T with T = diag(1, -1, 1, -1).
_YZ_SIGN = np.array([1.0, -1.0, 1.0, -1.0])


def _check_diameters(inner_diameter: float, outer_diameter: float) -> None:
    if not np.isfinite(outer_diameter) or outer_diameter <= 0.0:
        raise ValueError(f"outer_diameter must be positive, got {outer_diameter!r}")
    if not np.isfinite(inner_diameter) or inner_diameter < 0.0:
        raise ValueError(f"inner_diameter must be >= 0, got {inner_diameter!r}")
    if inner_diameter >= outer_diameter:
        raise ValueError(
            f"inner_diameter ({inner_diameter!r}) must be smaller than "
            f"outer_diameter ({outer_diameter!r})"
        )


def _check_poisson(poisson_ratio: float) -> None:
    if not np.isfinite(poisson_ratio) or not -1.0 < poisson_ratio <= 0.5:
        raise ValueError(f"poisson_ratio must lie in (-1, 0.5], got {poisson_ratio!r}")


def cowper_shear_coefficient(
    poisson_ratio: float, inner_diameter: float, outer_diameter: float
) -> float:
    """Cowper (1966) shear coefficient of a hollow circular section (-).

    With ``m = inner_diameter / outer_diameter``::

        kappa = 6 (1+nu) (1+m^2)^2 / [(7+6 nu)(1+m^2)^2 + (20+12 nu) m^2]

    Parameters
    ----------
    poisson_ratio : float
        Poisson's ratio nu (-), in (-1, 0.5].
    inner_diameter, outer_diameter : float
        Diameters (m), ``0 <= inner_diameter < outer_diameter``.
    """
    _check_poisson(poisson_ratio)
    _check_diameters(inner_diameter, outer_diameter)
    nu = float(poisson_ratio)
    m2 = (inner_diameter / outer_diameter) ** 2
    r12 = (1.0 + m2) ** 2
    return 6.0 * (1.0 + nu) * r12 / ((7.0 + 6.0 * nu) * r12 + (20.0 + 12.0 * nu) * m2)


@dataclass(frozen=True)
class ShaftSection:
    """Uniform hollow circular shaft section and its material.

    Attributes
    ----------
    outer_diameter : float
        Outer diameter (m).
    inner_diameter : float
        Inner diameter (m); 0 for a solid shaft.
    young_modulus : float
        Young's modulus E (Pa).
    density : float
        Mass density rho (kg/m^3).
    poisson_ratio : float
        Poisson's ratio nu (-).
    shear_coefficient : float or None
        Timoshenko shear coefficient kappa (-); ``None`` uses Cowper's value.
    """

    outer_diameter: float
    inner_diameter: float
    young_modulus: float
    density: float
    poisson_ratio: float
    shear_coefficient: float | None = None

    def __post_init__(self) -> None:
        _check_diameters(self.inner_diameter, self.outer_diameter)
        _check_poisson(self.poisson_ratio)
        if not np.isfinite(self.young_modulus) or self.young_modulus <= 0.0:
            raise ValueError(f"young_modulus must be positive, got {self.young_modulus!r}")
        if not np.isfinite(self.density) or self.density <= 0.0:
            raise ValueError(f"density must be positive, got {self.density!r}")
        if self.shear_coefficient is not None and not (
            np.isfinite(self.shear_coefficient) and self.shear_coefficient > 0.0
        ):
            raise ValueError(
                f"shear_coefficient must be positive or None, got {self.shear_coefficient!r}"
            )

    @property
    def area(self) -> float:
        """Cross-section area A (m^2)."""
        return np.pi * (self.outer_diameter**2 - self.inner_diameter**2) / 4.0

    @property
    def second_moment(self) -> float:
        """Diametral second moment of area I (m^4)."""
        return np.pi * (self.outer_diameter**4 - self.inner_diameter**4) / 64.0

    @property
    def polar_moment(self) -> float:
        """Polar second moment of area J = 2 I (m^4)."""
        return 2.0 * self.second_moment

    @property
    def shear_modulus(self) -> float:
        """Shear modulus G = E / (2 (1 + nu)) (Pa)."""
        return self.young_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def kappa(self) -> float:
        """Shear coefficient (-): the given one, or Cowper's."""
        if self.shear_coefficient is not None:
            return float(self.shear_coefficient)
        return cowper_shear_coefficient(
            self.poisson_ratio, self.inner_diameter, self.outer_diameter
        )


def _bending_matrices(section: ShaftSection, length: float) -> tuple[np.ndarray, np.ndarray]:
    """(M, K) 4x4 of one bending plane, DOF [u_a, du/dz_a, u_b, du/dz_b]."""
    E, I, A, rho = section.young_modulus, section.second_moment, section.area, section.density
    L = length
    phi = 12.0 * E * I / (section.kappa * section.shear_modulus * A * L**2)

    k = E * I / (L**3 * (1.0 + phi))
    K = k * np.array(
        [
            [12.0, 6.0 * L, -12.0, 6.0 * L],
            [6.0 * L, (4.0 + phi) * L**2, -6.0 * L, (2.0 - phi) * L**2],
            [-12.0, -6.0 * L, 12.0, -6.0 * L],
            [6.0 * L, (2.0 - phi) * L**2, -6.0 * L, (4.0 + phi) * L**2],
        ]
    )

    # Consistent translational mass.
    m1 = 312.0 + 588.0 * phi + 280.0 * phi**2
    m2 = (44.0 + 77.0 * phi + 35.0 * phi**2) * L
    m3 = 108.0 + 252.0 * phi + 140.0 * phi**2
    m4 = -(26.0 + 63.0 * phi + 35.0 * phi**2) * L
    m5 = (8.0 + 14.0 * phi + 7.0 * phi**2) * L**2
    m6 = -(6.0 + 14.0 * phi + 7.0 * phi**2) * L**2
    Mt = (rho * A * L / (840.0 * (1.0 + phi) ** 2)) * np.array(
        [
            [m1, m2, m3, m4],
            [m2, m5, -m4, m6],
            [m3, -m4, m1, -m2],
            [m4, m6, -m2, m5],
        ]
    )

    # Consistent rotary-inertia mass.
    m7 = 36.0
    m8 = (3.0 - 15.0 * phi) * L
    m9 = (4.0 + 5.0 * phi + 10.0 * phi**2) * L**2
    m10 = (-1.0 - 5.0 * phi + 5.0 * phi**2) * L**2
    Mr = (rho * I / (30.0 * L * (1.0 + phi) ** 2)) * np.array(
        [
            [m7, m8, -m7, m8],
            [m8, m9, -m8, m10],
            [-m7, -m8, m7, -m8],
            [m8, m10, -m8, m9],
        ]
    )
    return Mt + Mr, K


def timoshenko_element_matrices(
    section: ShaftSection, length: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mass and stiffness matrices of a cylindrical Timoshenko shaft element.

    Parameters
    ----------
    section : ShaftSection
        Section and material.
    length : float
        Element length L (m), > 0.

    Returns
    -------
    (M, K) : tuple of ndarray, each (12, 12), symmetric
        M in kg (translations) / kg m (coupling) / kg m^2 (rotations);
        K in N/m, N, N m/rad accordingly.  DOF order per node
        ``[x, y, z, theta_x, theta_y, theta_z]``, node-major.
    """
    if not np.isfinite(length) or length <= 0.0:
        raise ValueError(f"element length must be positive, got {length!r}")
    L = float(length)
    M = np.zeros((12, 12))
    K = np.zeros((12, 12))

    Mb, Kb = _bending_matrices(section, L)
    # x-z plane: theta_y = +dx/dz, the 4x4 matrices apply directly.
    M[np.ix_(_XZ, _XZ)] = Mb
    K[np.ix_(_XZ, _XZ)] = Kb
    # y-z plane: theta_x = -dy/dz, flip the sign of the rotation DOFs.
    s = np.outer(_YZ_SIGN, _YZ_SIGN)
    M[np.ix_(_YZ, _YZ)] = s * Mb
    K[np.ix_(_YZ, _YZ)] = s * Kb

    bar_k = np.array([[1.0, -1.0], [-1.0, 1.0]])
    bar_m = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
    # Axial bar.
    K[np.ix_(_AXIAL, _AXIAL)] = section.young_modulus * section.area / L * bar_k
    M[np.ix_(_AXIAL, _AXIAL)] = section.density * section.area * L * bar_m
    # Torsion.
    J = section.polar_moment
    K[np.ix_(_TORSION, _TORSION)] = section.shear_modulus * J / L * bar_k
    M[np.ix_(_TORSION, _TORSION)] = section.density * J * L * bar_m
    return M, K


def assemble_uniform_shaft(
    section: ShaftSection, length: float, n_elements: int
) -> tuple[np.ndarray, np.ndarray]:
    """Assemble (M, K) of a uniform free-free shaft of equal elements.

    Parameters
    ----------
    section : ShaftSection
        Section and material.
    length : float
        Total shaft length (m), > 0.
    n_elements : int
        Number of equal elements, >= 1.

    Returns
    -------
    (M, K) : tuple of ndarray, each ``(6 (n_elements + 1), 6 (n_elements + 1))``
        Node i sits at ``z = i * length / n_elements`` (node 0 at z = 0); its DOF
        occupy rows ``6 i .. 6 i + 5``.  No boundary conditions are applied.
    """
    if isinstance(n_elements, bool) or int(n_elements) != n_elements or n_elements < 1:
        raise ValueError(f"n_elements must be an integer >= 1, got {n_elements!r}")
    if not np.isfinite(length) or length <= 0.0:
        raise ValueError(f"shaft length must be positive, got {length!r}")
    n_elements = int(n_elements)
    Me, Ke = timoshenko_element_matrices(section, length / n_elements)
    n_dof = DOF_PER_NODE * (n_elements + 1)
    M = np.zeros((n_dof, n_dof))
    K = np.zeros((n_dof, n_dof))
    for e in range(n_elements):
        sl = slice(DOF_PER_NODE * e, DOF_PER_NODE * e + 12)
        M[sl, sl] += Me
        K[sl, sl] += Ke
    return M, K
