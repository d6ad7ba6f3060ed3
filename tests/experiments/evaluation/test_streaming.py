"""Huge campaigns stream their chunks: nothing is built up front, memory stays flat."""

import os
import time
import tracemalloc

import pytest
from processes import children  # tests/, on sys.path (beside conftest.py)

from ascent_gym.experiments.evaluation.executors import Chunks, chunked, map_chunks
from ascent_gym.experiments.evaluation.protocol import BYTES_PER_EPISODE, check_episode_memory
from ascent_gym.experiments.evaluation.suite import Suite


class _Enough(Exception):
    pass


def _count(chunk):
    return len(chunk)


def test_chunks_are_the_list_of_lists_they_stand_for():
    assert chunked(10, 3) == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
    c = Chunks(10, 3)
    assert len(c) == 4 and c[-1] == [9] and c[1:3] == [[3, 4, 5], [6, 7, 8]]
    assert list(Chunks(0, 5)) == [] and len(Chunks(5, 0)) == 5  # size floors at 1
    with pytest.raises(IndexError):
        c[4]
    for bad in ((2.5, 3), (10, 1.5), (True, 3), ("10", 3)):  # 2.5 samples are not 2
        with pytest.raises(TypeError, match="must be an integer"):
            Chunks(*bad)


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["serial", "local"])
def test_a_billion_items_start_at_once_with_flat_memory(executor):
    import torch  # noqa: F401  (imported by every chunk; not part of what is measured)

    chunks = Chunks(10**9, 512)  # ~2e6 chunks of 512: ~36 GB as lists of ints
    seen = []

    def progress(outcome):
        seen.append(outcome)
        if len(seen) == 6:
            raise _Enough

    tracemalloc.start()
    started = time.perf_counter()
    with pytest.raises(_Enough):
        map_chunks(_count, (), chunks, executor=executor, workers=2, progress=progress)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert time.perf_counter() - started < 20.0
    assert seen == [512] * 6
    # the outcome slots (8 bytes a chunk) are the one allocation that grows with the count
    assert peak < 8 * len(chunks) + 20e6


@pytest.mark.slow
def test_an_interrupted_local_map_leaves_no_worker(tmp_path):
    before = set(children(os.getpid()))
    calls = []

    def progress(outcome):
        calls.append(outcome)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        map_chunks(_count, (), Chunks(10**6, 10), executor="local", workers=2, progress=progress)
    end = time.monotonic() + 5
    while set(children(os.getpid())) - before and time.monotonic() < end:
        time.sleep(0.05)
    assert not set(children(os.getpid())) - before and len(calls) == 1


def test_a_suite_too_large_for_memory_is_refused_before_anything_is_built():
    tracemalloc.start()
    with pytest.raises(ValueError, match=r"a suite of 1000000000 episodes keeps about \d+ GiB"):
        check_episode_memory(Suite(episodes=10**9).episodes)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 1e6
    pages = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    check_episode_memory(pages // BYTES_PER_EPISODE)  # the largest that fits is accepted
    with pytest.raises(ValueError):
        check_episode_memory(pages // BYTES_PER_EPISODE + 1)


def test_evaluate_refuses_a_suite_too_large_for_memory_at_once():
    from ascent_gym.experiments.evaluation.protocol import evaluate

    started = time.perf_counter()
    with pytest.raises(ValueError, match="fly fewer episodes"):
        evaluate("mass-law", Suite(episodes=10**12), executor="serial")
    assert time.perf_counter() - started < 1.0
