"""The forked map of independent diagnosis pieces (carsway.diagnose._pool.fork_map)."""

import os

import numpy as np

from carsway.diagnose import _pool
from carsway.diagnose._pool import fork_map


def test_results_come_back_in_order_and_equal_to_the_serial_loop():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(7, 40, 40))

    def task(i):   # a closure over the parent's data, as the candidate fits are
        return np.linalg.solve(a[i] + 40 * np.eye(40), a[i, :, 0]), os.getpid()

    par = fork_map(task, 7, 2)
    ser = [task(i) for i in range(7)]
    for (x, _), (y, _) in zip(par, ser):
        assert np.array_equal(x, y)   # bit for bit: the children run the parent's arithmetic
    if "fork" in __import__("multiprocessing").get_all_start_methods():
        assert {pid for _, pid in par} - {os.getpid()}   # and they did run in children
    assert _pool._TASK is None


def test_one_job_a_single_task_or_a_nested_map_runs_in_turn():
    def task(i):
        return os.getpid(), fork_map(lambda j: (os.getpid(), j), 2, 2)   # nested: run in turn in the child

    assert fork_map(lambda i: os.getpid(), 3, 1) == [os.getpid()] * 3
    assert fork_map(lambda i: os.getpid(), 1, 2) == [os.getpid()]
    for pid, inner in fork_map(task, 2, 2):
        assert [p for p, _ in inner] == [pid, pid] and [j for _, j in inner] == [0, 1]
    assert fork_map(task, 0, 2) == []
