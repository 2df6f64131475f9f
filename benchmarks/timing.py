"""Timing helper shared by the benchmark scripts."""

from __future__ import annotations

import time


def best(fn, repeat=5, warmup=1):
    """Shortest of ``repeat`` timed calls of ``fn`` [s], after ``warmup`` untimed calls."""
    for _ in range(warmup):  # compilation, caches, allocator
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)
