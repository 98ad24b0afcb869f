"""wifi_loop_closure.memory: the heap's free pages handed back where glibc allows it."""

import ctypes.util
import platform

import pytest

from wifi_loop_closure import memory


@pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc"
)
def test_release_trims_the_heap_on_glibc():
    assert memory.release_freed_memory() is True


def test_release_is_a_no_op_without_malloc_trim(monkeypatch):
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    memory._malloc_trim.cache_clear()
    try:
        assert memory.release_freed_memory() is False
    finally:
        memory._malloc_trim.cache_clear()
