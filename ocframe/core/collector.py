"""Python's cyclic garbage collector paused around a long build or solve."""
from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def collector_paused():
    """Python's cyclic garbage collector off for the duration (restored as it was). A Pyomo model
    is hundreds of thousands of tracked objects built in one go, and each full collection the
    growing heap triggers walks all of them (docs/benchmarks.md). Nothing is lost: the garbage
    (earlier rounds' models, whose Pyomo components refer to each other) is collected when the
    collector runs again; the process peaks about 100 MB higher meanwhile."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
