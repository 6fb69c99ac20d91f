"""One BLAS thread for the command line's small matrix products.

The products the commands run (the rotation k-NN's distances, the HMMs'
forward products, the Location Areas' moments) are small: a few hundred rows
against a few thousand. A multi-threaded BLAS (numpy's OpenBLAS starts one
thread per core) spends more CPU waking and spinning its threads than the
product takes: on this project's loaded 2-core machine the dense one-object
log's classification cost 16 ms of CPU for 1 ms of work
(``bench/bench_pipeline.py``, ``bench/RESULTS.md``). Every output element is
one thread's dot product either way, so the results do not change
(``tests/test_blas_threads.py``).

:func:`limit_blas_threads` sets the limit for the process, through
``threadpoolctl`` (scikit-learn's own thread-pool control) when numpy's BLAS
is loaded already and through ``OPENBLAS_NUM_THREADS`` (and its MKL and
generic siblings) for a BLAS loaded later. An explicit setting in the
environment wins: a user who sets ``OPENBLAS_NUM_THREADS`` keeps it.
"""

from __future__ import annotations

import logging
import os
import sys

logger = logging.getLogger(__name__)

#: The environment variables the BLAS builds numpy ships with (or links) read at load time.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def limit_blas_threads(n: int = 1) -> int | None:
    """Run BLAS on ``n`` threads in this process, unless the environment says otherwise.

    Parameters
    ----------
    n : int
        Threads (>= 1).

    Returns
    -------
    int or None
        The limit set; ``None`` when the environment names one of
        :data:`BLAS_THREAD_VARIABLES` (left as the user set it).
    """
    if n < 1:
        raise ValueError(f"limit_blas_threads: expected n >= 1, got {n}")
    if any(v in os.environ for v in BLAS_THREAD_VARIABLES):
        return None
    for v in BLAS_THREAD_VARIABLES:
        os.environ[v] = str(n)
    if "numpy" in sys.modules:  # loaded already: its BLAS read the variables before
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # pragma: no cover - scikit-learn brings it
            logger.debug("threadpoolctl missing: BLAS threads left as they are")
            return n
        threadpool_limits(limits=n, user_api="blas")
    return n
