"""Small numerical helpers shared by the FE kernel and the lumped model."""

from numba import njit


@njit(cache=True, error_model="numpy")
def hermite_weights(theta):
    """Cubic Hermite basis at the fraction theta of an interval of length h:
    f(theta) = h00 f0 + h10 h f0' + h01 f1 + h11 h f1'."""
    t2 = theta * theta
    t3 = t2 * theta
    return 2.0 * t3 - 3.0 * t2 + 1.0, t3 - 2.0 * t2 + theta, -2.0 * t3 + 3.0 * t2, t3 - t2


@njit(cache=True, error_model="numpy")
def hermite_slope_weights(theta):
    """Derivative of the cubic Hermite interpolant, times h: h f'(theta) = d00 f0 + d10 h f0' + d01 f1 + d11 h f1'."""
    t2 = theta * theta
    return 6.0 * t2 - 6.0 * theta, 3.0 * t2 - 4.0 * theta + 1.0, -6.0 * t2 + 6.0 * theta, 3.0 * t2 - 2.0 * theta
