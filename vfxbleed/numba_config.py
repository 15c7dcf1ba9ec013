"""numba set-up shared by every compiled kernel.

The threading layer is GNU OpenMP (``omp``) where libgomp is installed, else
``workqueue``, unless NUMBA_THREADING_LAYER says otherwise. Measured here on the
10k-particle dam break at two threads: ``omp`` 4.4-4.8 ms per step, ``workqueue``
4.8-7.6 ms (its wake-up per parallel region varies with the machine's load), ``tbb``
5.1 ms; with OpenVDB writing grids through its own TBB pool in the same process, 4.2
against 6.4 ms. ``tbb`` also stalled interpreter shutdown (3 s after a short bake, over a
minute after a test session). GNU OpenMP is not fork-safe: processes that run kernels
in parallel must not fork and go on running kernels in the child (wedge workers are
spawned, with one numba thread). Kernels are compiled with ``cache=True``, so only the
first process after an install pays the 5-6 s compile.
"""
from __future__ import annotations

import functools
import os
import types

import numba



def _openmp() -> bool:
    """True if numba's OpenMP pool loads (it needs the system's libgomp)."""
    try:
        import numba.np.ufunc.omppool  # noqa: F401
    except (ImportError, OSError):
        return False
    return True


if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "omp" if _openmp() else "workqueue"

jit = numba.njit(cache=True, fastmath=False)
prange = numba.prange

# Below this many particles a kernel runs on the calling thread: waking the pool costs
# 10-50 us per launch on an idle machine and milliseconds on a loaded one, more than a
# second thread saves on a loop over a few thousand particles (measured on the report's
# scenes: 1k-2.5k particles ran 1.7x slower with the pool). Every kernel gathers per
# particle, so both variants give bit-identical results.
PARALLEL_MIN = 8192
# Kernels of a few arithmetic operations per particle (integration, contact, boundary
# terms: 10-20 ns each) start this many times later: at 10k particles two threads took
# 0.12 ms per contact pass against 0.015 ms on one, the pool's wake-up dominating.
LIGHT_FACTOR = 16


def pjit(fn=None, *, light: bool = False):
    """A kernel over the particles ``live`` (an argument of that name), compiled twice,
    parallel (``prange`` over threads) and serial, each cached; a call takes the parallel
    one when ``live`` holds at least PARALLEL_MIN particles (LIGHT_FACTOR times as many
    for a ``light`` kernel) and more than one thread is allowed."""
    if fn is None:
        return functools.partial(pjit, light=light)
    parallel = numba.njit(cache=True, parallel=True, fastmath=False)(fn)
    clone = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                               fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__ + "_serial"  # its own cache file
    clone.__module__ = fn.__module__
    serial = numba.njit(cache=True, fastmath=False)(clone)
    where = fn.__code__.co_varnames[:fn.__code__.co_argcount].index("live")

    factor = LIGHT_FACTOR if light else 1

    @functools.wraps(fn)
    def call(*args):
        if len(args[where]) >= factor * PARALLEL_MIN and numba.get_num_threads() > 1:
            return parallel(*args)
        return serial(*args)

    call.parallel, call.serial = parallel, serial
    return call
