"""One BLAS thread per node process (threadpoolctl).

NumPy's and SciPy's OpenBLAS start a pool of one thread per core.  In a
node graph on a 2-core machine that pool is harmful: each node is one
executor thread; a BLAS call above OpenBLAS's size threshold wakes the
pool, whose threads then spin waiting for the next call, and under the
graph's SCHED_FIFO (mrdrive_common.scheduling, inherited by every thread
the process starts) a spinning thread of one node takes the core another
node's callback needs.  Mode receding's controller (matrix products of the
horizon model every state) burned about 1 ms of CPU per 1 ms state with the
default pool; docs/performance.md ("Realtime receding on the eighth stop's
machine") has the figures with one thread.

A second effect: the pool's size changes the floating-point rounding of
those products (OpenBLAS splits them differently), and mode receding's
figure depends on that rounding by up to a few points (docs/control.md
"How much rounding moves the figure").  The batch studies' workers run
with one thread as well (``experiments.sweep.WORKER_BLAS_THREADS``), so a
node with one thread computes as they do.

``MRDRIVE_NODE_BLAS_THREADS`` (default 1) sets the pool size; 0 leaves the
libraries' own default.
"""
from __future__ import annotations

import os

#: the environment variable of the pool size (0: the libraries' default)
ENV = "MRDRIVE_NODE_BLAS_THREADS"
DEFAULT_THREADS = 1

_LIMITS: list = []   # the threadpoolctl limiters, kept alive for the process


def node_blas_threads() -> int:
    """The pool size a node process runs with (``MRDRIVE_NODE_BLAS_THREADS``)."""
    text = os.environ.get(ENV, "").strip()
    if not text:
        return DEFAULT_THREADS
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"{ENV} must be a whole number of threads >= 0, not {text!r}") \
            from None
    if n < 0:
        raise ValueError(f"{ENV} must be a whole number of threads >= 0, not {text!r}")
    return n


def limit_blas_threads() -> int:
    """Limit every BLAS/OpenMP library loaded so far to ``node_blas_threads()``
    threads (NumPy's and SciPy's are loaded first); call it again after a
    node's start-up loaded more.  Returns the limit (0: left alone)."""
    n = node_blas_threads()
    if n == 0:
        return 0
    import numpy  # noqa: F401  (their BLAS libraries loaded, so that they are limited)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(limits=n))
    return n
