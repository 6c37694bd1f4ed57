"""One BLAS thread per node process (threadpoolctl).

NumPy's and SciPy's OpenBLAS start a pool of one thread per core.  Mode
receding's figure depends on the rounding of its matrix products, and the
pool's size changes that rounding (OpenBLAS splits a product differently):
the same batch run gave 55.25 % of off with 2 threads and 52.01 % with 1
(reverse, 4 ms lead; docs/control.md, "How much rounding moves the
figure").  So a node must compute with the pool the batch runs use: the
sweep's workers run one thread (``experiments.sweep.WORKER_BLAS_THREADS``),
and so do the nodes and the test process, so that a lockstep graph equals
its batch run bit for bit.  One thread also costs less CPU here: the batch
law took 0.40-0.52 s of CPU per simulated second with one thread against
0.76-0.79 s with two (2026-12-25, one process, nothing else running); in
the realtime graph the controller's CPU per state did not change
measurably (0.84-0.91 against 0.87-0.90 ms; docs/performance.md,
"Realtime receding on the eighth stop's machine").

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
