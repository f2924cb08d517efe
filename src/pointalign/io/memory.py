"""Whether a parse fits in the address space left, asked before a native library allocates it.

polars' CSV reader (Rust) aborts the whole process (SIGABRT, no message) when an allocation fails, which no
``except`` can catch. Under an address-space limit (``ulimit -v``, a container's or a batch system's), the
need is estimated from the file's size and its first lines, and a file that cannot fit is bad input for
this machine: one line saying how much it needs, exit 2, before anything is allocated.
"""

from __future__ import annotations

import os
import resource

from ..errors import InputError

# Calibrated on 2 million points (60 MB of CSV): polars aborts under ulimit -v 1.3 GB and succeeds at 1.6 GB.
_BYTES_PER_VALUE = 8 * 2  # a float64 in polars' buffer, and the numpy copy
_MARGIN = 64 << 20  # the threads' parse buffers
_POLARS_START = 512 << 20  # polars' thread pool: stacks and allocator arenas, on its first parse


def address_space_left() -> int | None:
    """Bytes this process may still map under RLIMIT_AS; None without a limit (or where it is unknown)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/statm") as handle:
            used = int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None
    return max(0, soft - used)


def check_table_fits(path: str, size: int, line_bytes: float, width: int) -> None:
    """Refuse a text table of ``size`` bytes (``line_bytes`` a line, ``width`` values a line) that polars
    cannot parse in the address space left: twice ``size`` for the parser's copies of the text, the
    values, and a margin for its threads' buffers (measured after its thread pool has started)."""
    left = address_space_left()
    if left is None:
        return
    rows = int(size / max(line_bytes, 1.0))
    need = size + rows * max(width, 1) * _BYTES_PER_VALUE + _MARGIN
    if left >= _POLARS_START:
        _start_polars()  # its threads' stacks and allocator arenas are part of what is used
        left = address_space_left() or 0
    else:
        need += _POLARS_START  # too little even to start its threads: that would abort too
    if need > left:
        raise InputError(
            f"{path}: not enough memory for about {rows:,} points (needs about {_size(need)}, "
            f"{_size(left)} of address space is left); raise the limit (ulimit -v), or give a binary "
            "format (LAS, PLY, PCD) with --out-of-core / a smaller --chunk-points"
        )


def _start_polars() -> None:
    import polars as pl

    pl.read_csv(b"a,b\n1,2\n")


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GB"
