"""A forked process map for independent pieces of a diagnosis (the spectral candidate fits).

The tasks are closures over the parent's predictor and recording: with ``fork`` the children inherit
them, so only an index goes out and the result comes back pickled.  The arithmetic is the parent's, so
the results are those of the serial loop, bit for bit (tests/diagnose/test_diagnose_pool.py).  Without
``fork`` (or with one job) the tasks run in turn.
"""

from __future__ import annotations

import multiprocessing as mp

_TASK = None


def _call(i: int):
    return _TASK(i)


def fork_map(task, n: int, n_jobs: int) -> list:
    """``[task(0), ..., task(n - 1)]``, over up to ``n_jobs`` forked processes.

    ``task`` should return its failures rather than raise them (an exception raised in a child comes back
    as itself only if it pickles).
    """
    global _TASK
    if n_jobs <= 1 or n < 2 or "fork" not in mp.get_all_start_methods() or _TASK is not None:
        return [task(i) for i in range(n)]
    _TASK = task
    try:
        with mp.get_context("fork").Pool(min(n_jobs, n)) as pool:
            return pool.map(_call, range(n), chunksize=1)
    finally:
        _TASK = None
