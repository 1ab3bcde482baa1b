"""The C heap's policy for large blocks: keep freed memory for reuse instead of handing it back each time.

numpy allocates each large temporary afresh. glibc serves a block above its mmap threshold (at most 32 MB,
adapted upward as such blocks are freed) from a fresh mapping and unmaps it on free, and trims the heap top
once more than twice that is free: the refinement loop's arrays of up to ~100 MB are then faulted in page by
page on every check (seconds of system time on the arm bench). Raising both thresholds keeps those pages in
the process for the next array of that size. Only the allocator's policy changes, never a result; on
another C library (no ``mallopt``) nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util

#: mallopt parameters (glibc's malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: blocks up to this size come from the heap (glibc's largest allowed mmap threshold on 64 bits is 32 MB
#: when adapted, but any value set explicitly is taken); the heap top is trimmed past twice this much free
MMAP_THRESHOLD = 1 << 30


def keep_freed_memory() -> bool:
    """Set the thresholds (and numpy's huge-page advice off) for this process; True when the C library took
    the thresholds."""
    _no_huge_page_advice()
    name = ctypes.util.find_library("c")
    if not name:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl, macOS): its own policy stays
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD))


def _no_huge_page_advice() -> None:
    """numpy stops advising huge pages for its new arrays (a private switch, so looked up, never required)."""
    try:
        from numpy._core import multiarray
    except ImportError:  # numpy 1.x
        from numpy.core import multiarray  # type: ignore[no-redef]
    switch = getattr(multiarray, "_set_madvise_hugepage", None)
    if switch is not None:
        switch(False)
