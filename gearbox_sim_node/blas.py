"""BLAS threading. The matrices here are small (a few hundred DOF), where one BLAS thread is fastest, and idle
OpenBLAS worker threads spin on the second core of a small machine and slow the numba kernel down (measured
here: 14.7 against 9-10 times real time at 8000 r/min). Every BLAS-heavy step runs inside ``one_blas_thread()``."""

from threadpoolctl import threadpool_limits


def one_blas_thread():
    """Context manager holding BLAS (OpenBLAS, MKL, ...) to one thread."""
    return threadpool_limits(limits=1, user_api="blas")
