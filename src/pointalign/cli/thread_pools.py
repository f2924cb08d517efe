"""How ``align``'s thread pools behave, said before numpy and the k-d tree load them."""

from __future__ import annotations

import os
import sys


def settle_thread_pools() -> None:
    """``align`` runs BLAS on one thread (pipeline/align.py's threadpool_limits: the same bytes whatever the
    thread count). Told so before numpy is imported, OpenBLAS does not start the pool of threads it would
    never use: about 30 ms less CPU per process on this 2-core machine.

    The k-d tree's OpenMP threads (pykdtree, core/nearest.py) wait for the next batch of queries asleep,
    not spinning (``OMP_WAIT_POLICY=PASSIVE``): between the many short parallel queries of a registration
    the spinning threads burnt CPU that did no work (a 30-neighbour search of 5,600 points: 22.5 ms of CPU
    spinning, 16.6 asleep; 30 ms per bunny pair). The answers do not depend on either setting.

    A value the user set is kept, and once the libraries are loaded (a caller in the same process)
    nothing changes."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if "pykdtree.kdtree" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
