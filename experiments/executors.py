"""Executors: map chunks of work items to one function, serially, on local processes or on Ray.

The one job here is the map. What a chunk is (episode indices of the protocol, sample indices
of a targeting Monte Carlo) and how its items are flown stays with the caller; the caller's
function must be a module-level function (it travels to worker processes by reference) and its
arguments plain data (policy specs, never live torch objects).

* ``"serial"``: in this process, chunk after chunk.
* ``"local"``: a standard-library :class:`~concurrent.futures.ProcessPoolExecutor` (no extra
  dependency).
* ``"ray"``: one Ray task per chunk. ``address`` joins a running cluster (``"auto"``,
  ``"ray://host:10001"``); without it a local instance is started. An instance already started
  in this process is used as it is, never re-initialised. Needs the ``ray`` extra. Ray's token
  authentication is left as Ray sets it (on by default in current Ray): a local instance
  generates its token in ``~/.ray/auth_token``; to join a cluster that uses one, copy the head
  node's token (``ray get-auth-token``) there or point ``RAY_AUTH_TOKEN_PATH`` at it.

Outcomes come back in chunk order whatever the completion order, so every executor gives the
same results. A chunk whose function raises is returned as a :class:`ChunkFailure` (exception
type, message and the chunk's items) while the other chunks' results are kept.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

EXECUTORS = ("serial", "local", "ray")
RAY_EXTRA_HINT = "the Ray executor needs the ray extra: pip install 'ascent-gym[ray]'"


@dataclass(frozen=True)
class ChunkFailure:
    """A chunk whose function raised: what it raised, and on which items."""

    items: tuple[int, ...]
    error: str
    traceback: str


def check_executor(executor: str, workers: int | None) -> None:
    """Raise ``ValueError`` for an unknown executor or a bad worker count."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; executors: {list(EXECUTORS)}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers = {workers!r} must be a positive integer")


def _guarded(function: Callable[..., Any], args: tuple[Any, ...], chunk: list[int]) -> Any:
    """Worker side: run one chunk; an exception becomes a :class:`ChunkFailure`."""
    try:  # one core per worker unless told otherwise: workers are the parallelism
        from ascent_gym.experiments.threads import set_torch_threads

        set_torch_threads()
    except ImportError:  # pragma: no cover (torch is a dependency)
        pass
    try:
        return function(*args, chunk)
    except Exception as err:  # reported with its items; other chunks go on
        return ChunkFailure(tuple(chunk), f"{type(err).__name__}: {err}", traceback.format_exc())


def ray_module() -> Any:
    """``ray``, or ``ValueError`` naming the extra when it is not installed."""
    try:
        import ray
    except ImportError:
        raise ValueError(RAY_EXTRA_HINT) from None
    return ray


def ensure_ray(address: str | None, workers: int | None) -> Any:
    """Join ``address`` or start a local Ray instance, unless this process already has one."""
    ray = ray_module()
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and workers is not None:
            kwargs["num_cpus"] = workers
        ray.init(address=address, **kwargs)
    return ray


def map_chunks(
    function: Callable[..., Any],
    args: tuple[Any, ...],
    chunks: Sequence[list[int]],
    *,
    executor: str = "local",
    address: str | None = None,
    workers: int | None = None,
    progress: Callable[[Any], None] | None = None,
) -> list[Any]:
    """``[function(*args, chunk) for chunk in chunks]`` on ``executor``, in chunk order.

    Each entry is the function's result or a :class:`ChunkFailure`. ``progress(outcome)`` is
    called as each chunk finishes (in completion order).
    """
    check_executor(executor, workers)
    if address is not None and executor != "ray":
        raise ValueError(f"address is for the ray executor, not {executor!r}")
    outcomes: list[Any] = [None] * len(chunks)
    if executor == "serial" or (executor == "local" and len(chunks) <= 1):
        for k, chunk in enumerate(chunks):
            outcomes[k] = _guarded(function, args, chunk)
            if progress is not None:
                progress(outcomes[k])
    elif executor == "local":
        from concurrent.futures import ProcessPoolExecutor, as_completed

        count = min(workers or os.cpu_count() or 1, len(chunks))
        with ProcessPoolExecutor(max_workers=count) as pool:
            futures = {pool.submit(_guarded, function, args, c): k for k, c in enumerate(chunks)}
            for future in as_completed(futures):
                outcomes[futures[future]] = future.result()
                if progress is not None:
                    progress(outcomes[futures[future]])
    else:
        ray = ensure_ray(address, workers)
        remote = ray.remote(num_cpus=1)(_guarded)
        shared = ray.put(args)
        refs = {remote.remote(function, shared, c): k for k, c in enumerate(chunks)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                outcomes[refs[ref]] = ray.get(ref)
                if progress is not None:
                    progress(outcomes[refs[ref]])
    return outcomes


def chunked(count: int, size: int) -> list[list[int]]:
    """``range(count)`` cut into consecutive chunks of at most ``size`` items."""
    size = max(1, int(size))
    return [list(range(i, min(i + size, count))) for i in range(0, count, size)]
