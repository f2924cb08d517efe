"""One BLAS thread for ``align``, said before numpy loads."""

from __future__ import annotations

import os
import sys


def single_blas_thread() -> None:
    """``align`` runs BLAS on one thread (pipeline/align.py's threadpool_limits: the same bytes whatever the
    thread count). Told so before numpy is imported, OpenBLAS does not start the pool of threads it would
    never use: about 30 ms less CPU per process on this 2-core machine. A value the user set is kept, and
    once numpy is loaded (a caller in the same process) nothing changes."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
