"""core/heap.py: the allocator policy is set, or left alone, without an error; results never depend on it."""

from __future__ import annotations

import numpy as np

from voxcegar.core.heap import keep_freed_memory


def test_keep_freed_memory_is_idempotent_and_harmless():
    first = keep_freed_memory()
    assert isinstance(first, bool) and keep_freed_memory() == first  # the CLI calls it on every main()
    a = np.arange(1 << 22, dtype=np.int64)  # a large block after the change still holds what is written
    assert int((a + 1).sum()) == (1 << 22) * ((1 << 22) + 1) // 2


def test_numpy_huge_page_advice_is_off_after_it():
    from numpy._core import multiarray
    keep_freed_memory()
    get = getattr(multiarray, "_get_madvise_hugepage", None)
    if get is not None:  # numpy's private switch: where it exists, the CLI's call turned the advice off
        assert get() is False
