"""BLAS threading. The matrices here are small (a few hundred DOF), where one BLAS thread is fastest, and idle
OpenBLAS worker threads spin on the other cores of a small machine and take them from the numba kernel. Every
BLAS-heavy step runs inside ``one_blas_thread()``."""

import functools

import numpy  # noqa: F401  (both load their BLAS here, before the controller lists the loaded libraries)
import scipy.linalg  # noqa: F401
from threadpoolctl import ThreadpoolController


@functools.cache
def _controller() -> ThreadpoolController:
    # Listing the loaded libraries walks the process's shared objects (a few ms); a sweep enters this context
    # a dozen times per task, so the list is made once per process.
    return ThreadpoolController()


def one_blas_thread():
    """Context manager holding BLAS (OpenBLAS, MKL, ...) to one thread."""
    return _controller().limit(limits=1, user_api="blas")
