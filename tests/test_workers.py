"""Local `reproduce --workers N` processes: each pinned to one core, XLA without Eigen's pool."""

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import pytest

from actlib import reproduce

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="needs CPU affinity (Linux)")


def _where_am_i(_):
    time.sleep(0.5)  # keep this worker busy so the next task goes to the other one
    return os.getpid(), sorted(os.sched_getaffinity(0)), os.environ.get("XLA_FLAGS", "")


def test_each_worker_runs_on_one_core_of_the_allowed_ones_round_robin():
    cores = reproduce._allowed_cores()
    context = multiprocessing.get_context("spawn")
    counter = context.Value("i", 0)
    with ProcessPoolExecutor(max_workers=2, mp_context=context, initializer=reproduce._one_core_worker,
                             initargs=(counter, cores)) as pool:
        seen = {pid: (affinity, flags) for pid, affinity, flags in pool.map(_where_am_i, range(4))}
    assert counter.value == len(seen) == 2
    pinned = [affinity for affinity, _ in seen.values()]
    assert all(len(affinity) == 1 and affinity[0] in cores for affinity in pinned)
    if len(cores) >= 2:
        assert pinned[0] != pinned[1], "two workers on a machine with two cores share none"
    assert all("--xla_cpu_multi_thread_eigen=false" in flags for _, flags in seen.values())
    assert all("intra_op_parallelism_threads" not in flags for _, flags in seen.values())


def test_flags_keep_what_the_user_set(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x")
    assert reproduce._single_threaded_xla_flags() == "--xla_dump_to=/tmp/x --xla_cpu_multi_thread_eigen=false"
