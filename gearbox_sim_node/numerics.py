"""Small numerical helpers shared by the FE kernel and the lumped model."""

import numpy as np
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


CACHE_LINE_BYTES = 64  # x86-64


def aligned_zeros(shape, alignment: int = CACHE_LINE_BYTES) -> np.ndarray:
    """A float64 array of zeros whose data start on an ``alignment``-byte boundary (a cache line). Why: numpy
    aligns to 16 bytes only, and the kernel's loops read four modes per AVX2 load; a row that starts off a 32-byte
    boundary splits loads across cache lines, which moved the kernel's speed by 10-20 % from one Simulator to the
    next (docs/performance.md)."""
    n = int(np.prod(shape))
    buffer = np.zeros(n + alignment // 8)
    offset = (-buffer.ctypes.data % alignment) // 8
    return buffer[offset:offset + n].reshape(shape)


def drop_stale_cache(dispatcher, dependencies) -> bool:
    """Delete the on-disk numba cache of ``dispatcher`` when any of the source files ``dependencies`` (paths) has
    changed since the cache was written; True if it did.

    Why: numba keys a cached function on its own file's timestamp only, but a compiled function also holds copies
    of everything it inlines or calls (and of module constants such as the channel layout). An edit to one of
    those files alone would otherwise leave the old machine code in use."""
    import hashlib
    from pathlib import Path

    digest = hashlib.sha256()
    for path in sorted(str(p) for p in dependencies):
        digest.update(Path(path).read_bytes())
    try:
        cache_dir = Path(dispatcher._cache._cache_path)  # numba's FunctionCache (internal, hence the fallback)
        stem = dispatcher.py_func.__module__.rsplit(".", 1)[-1] + "." + dispatcher.py_func.__name__
    except AttributeError:
        return False
    stamp = cache_dir / f"{stem}.sources.sha256"
    try:
        if stamp.read_text() == digest.hexdigest():
            return False
    except OSError:
        pass
    dropped = False
    for old in list(cache_dir.glob(f"{stem}-*.nbi")) + list(cache_dir.glob(f"{stem}-*.nbc")):
        try:
            old.unlink()
            dropped = True
        except OSError:
            pass
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        pass  # a read-only install: numba then caches elsewhere or not at all
    return dropped
