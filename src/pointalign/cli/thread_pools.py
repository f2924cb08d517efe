"""How ``align``'s thread pools and numpy's big buffers behave, said before numpy and the k-d tree load."""

from __future__ import annotations

import os
import sys


def settle_thread_pools() -> None:
    """``align`` runs BLAS on one thread (pipeline/align.py's threadpool_limits: the same bytes whatever the
    thread count). Told so before numpy is imported, OpenBLAS does not start the pool of threads it would
    never use: about 30 ms less CPU per process on this 2-core machine.

    The k-d tree's OpenMP threads (pykdtree, core/registration/nearest.py) wait for the next batch of queries asleep,
    not spinning (``OMP_WAIT_POLICY=PASSIVE``): between the many short parallel queries of a registration
    the spinning threads burnt CPU that did no work (a 30-neighbour search of 5,600 points: 22.5 ms of CPU
    spinning, 16.6 asleep; 30 ms per bunny pair). The answers do not depend on either setting.

    numpy does not ask the kernel for transparent huge pages for its big arrays
    (``NUMPY_MADVISE_HUGEPAGE=0``). Where the kernel's THP defrag setting is ``madvise`` (Debian's and
    Ubuntu's default), each such request may stall in direct memory compaction: on this 2-core VM the system
    time of one ``align`` of 10M pairs from CSV varied 0.9-3.3 s from run to run with them and stayed at
    0.9-1.0 s without; 3M points per cloud 1.6 -> 0.4 s (docs/performance.md, "Huge pages").

    A value the user set is kept, and once the libraries are loaded (a caller in the same process)
    nothing changes."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
    if "pykdtree.kdtree" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
