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

Streaming. ``chunks`` may be a lazy sequence (:class:`Chunks`, what :func:`chunked` returns):
a chunk's item list is built only when it is submitted, and at most a few chunks per worker are
in flight (:data:`IN_FLIGHT_PER_WORKER`), so a campaign of 10^9 items starts at once and holds
no more than ``len(chunks)`` outcome slots (8 bytes each) besides the outcomes themselves. What
the caller keeps per item (the protocol keeps every episode's record) is the caller's memory.

Interruption. Local workers die with their parent, however it ends: each worker asks Linux to
send it SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)`` through ``ctypes``) and runs a
watchdog thread that exits when its parent process is gone (every
:data:`WATCHDOG_INTERVAL_S`; the portable fallback, and the only guard off Linux). Workers ignore
SIGINT (a Ctrl-C reaches the whole process group; the parent alone handles it). In the parent,
any exception while the pool runs (``KeyboardInterrupt``, :class:`Terminated`) cancels the
pending chunks and kills the workers before it propagates; while :func:`map_chunks` runs in the
main thread, SIGTERM raises :class:`Terminated` unless the program has a SIGTERM handler of its
own. Evaluation workers write nothing; training workers write their checkpoints atomically
(:mod:`ascent_gym.envs.task.files`), so a killed one leaves at worst a stale temporary file,
which readers ignore and the next write removes. ``PR_SET_PDEATHSIG`` fires when the *thread*
that started a worker ends: :func:`map_chunks` starts them from the calling thread and returns
only after the pool is shut down, so that thread outlives them.
"""

from __future__ import annotations

import contextlib
import operator
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, overload

from ascent_gym.envs.physics.validation import require_positive_int

EXECUTORS = ("serial", "local", "ray")
RAY_EXTRA_HINT = "the Ray executor needs the ray extra: pip install 'ascent-gym[ray]'"
#: Chunks submitted ahead per worker (the rest wait, unbuilt, in the chunk sequence).
IN_FLIGHT_PER_WORKER = 2
#: How often a worker's watchdog checks that its parent is alive, s.
WATCHDOG_INTERVAL_S = 0.5
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class Terminated(BaseException):
    """SIGTERM arrived: raised in the main thread so the pool is stopped and files are kept whole.

    A ``BaseException`` like ``KeyboardInterrupt``, so ``except Exception`` blocks (a chunk's
    failure isolation) do not swallow it.
    """

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(f"terminated by signal {signal.Signals(signum).name}")
        self.signum = signum


def raise_terminated(signum: int, frame: Any) -> None:
    """A signal handler that raises :class:`Terminated` (install it for SIGTERM)."""
    raise Terminated(signum)


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`Terminated` (main thread, default handler only)."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    ):
        yield
        return
    signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _parent_alive(parent_pid: int, parent_ppid: int) -> bool:
    """Whether the parent still runs: it has not re-parented us, and its pid exists."""
    if os.getppid() != parent_ppid:
        return False
    try:
        os.kill(parent_pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover (exists, another user's)
        return True
    return True


def _watchdog(parent_pid: int, parent_ppid: int) -> None:
    while _parent_alive(parent_pid, parent_ppid):
        time.sleep(WATCHDOG_INTERVAL_S)
    os._exit(1)  # the parent is gone: nobody will read this worker's results


def _worker_init(parent_pid: int) -> None:
    """Pool initializer: die with the parent (see the module docstring), leave SIGINT to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover (no libc prctl): the watchdog
            pass
    ppid = os.getppid()  # the pool's process (or a fork server standing for it)
    if not _parent_alive(parent_pid, ppid) or ppid == 1:
        os._exit(1)  # the parent died before the death signal was armed
    threading.Thread(target=_watchdog, args=(parent_pid, ppid), daemon=True).start()


def _stop_pool(pool: Any) -> None:
    """Cancel what is pending and kill the workers now (an interrupted map)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.kill()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(timeout=2.0)
    # Let the pool's manager thread finish closing its wakeup pipe now: at interpreter exit
    # concurrent.futures wakes every manager, and one still closing its pipe then would race
    # it and print an ignored "Bad file descriptor" traceback after our one-line message.
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:
        with contextlib.suppress(Exception):
            manager.join(timeout=2.0)


class Chunks(Sequence[list[int]]):
    """``range(count)`` cut into consecutive chunks of at most ``size`` items, built on demand.

    A sequence: ``len``, indexing and slicing work as on the list of lists, but no chunk exists
    until it is asked for, so 10^9 items cost nothing up front. Not the positive-integer check of
    user counts: callers validate those; here zero items map to no chunks and a size below 1
    floors at 1.
    """

    def __init__(self, count: int, size: int) -> None:
        checked = []
        for name, value in (("count", count), ("size", size)):
            try:  # an int or a numpy integer, not a float (2.5 samples) nor a bool
                checked.append(operator.index(value) if not isinstance(value, bool) else None)
            except TypeError:
                checked.append(None)
            if checked[-1] is None:
                raise TypeError(f"Chunks {name} must be an integer, got {value!r}")
        self.count = max(0, checked[0])
        self.size = max(1, checked[1])

    def __len__(self) -> int:
        return -(-self.count // self.size)

    @overload
    def __getitem__(self, k: int) -> list[int]: ...
    @overload
    def __getitem__(self, k: slice) -> list[list[int]]: ...
    def __getitem__(self, k: int | slice) -> list[int] | list[list[int]]:
        """Chunk ``k`` (a list of item indices), or a list of chunks for a slice."""
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        n = len(self)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError(f"chunk {k} of {n}")
        start = k * self.size
        return list(range(start, min(start + self.size, self.count)))

    def __eq__(self, other: object) -> bool:
        """Equal to another sequence of the same chunks (a list of lists included)."""
        if isinstance(other, Chunks):
            return (self.count, self.size) == (other.count, other.size) or (
                self.count == other.count == 0
            )
        if isinstance(other, Sequence):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Chunks(count={self.count}, size={self.size})"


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
    if workers is not None:
        require_positive_int("workers", workers)


def _guarded(
    function: Callable[..., Any], args: tuple[Any, ...], chunk: list[int], threads: int = 1
) -> Any:
    """Worker side: run one chunk on ``threads`` torch threads; an exception is a ChunkFailure.

    The count comes from the caller (:func:`map_chunks` reads it when the chunk is submitted),
    not from the worker's environment: a fork-server worker inherits the environment the fork
    server started with, not the one the caller has now.
    """
    try:  # one core per worker unless told otherwise: workers are the parallelism
        from ascent_gym.agents.threads import set_torch_threads

        set_torch_threads(threads, export=False)
    except ImportError:  # pragma: no cover (torch is a dependency)
        pass
    try:
        return function(*args, chunk)
    except Exception as err:  # reported with its items; other chunks go on
        return ChunkFailure(tuple(chunk), f"{type(err).__name__}: {err}", traceback.format_exc())


def _threads_here() -> int:
    """The torch thread count chunks get: the caller's (``$ASCENT_TORCH_THREADS`` or 1)."""
    from ascent_gym.agents.threads import torch_threads

    return torch_threads()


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
            outcomes[k] = _guarded(function, args, chunk, _threads_here())
            if progress is not None:
                progress(outcomes[k])
    elif executor == "local":
        _map_local(function, args, chunks, outcomes, workers, progress)
    else:
        ray = ensure_ray(address, workers)
        remote = ray.remote(num_cpus=1)(_guarded)
        shared = ray.put(args)
        cpus = int(ray.cluster_resources().get("CPU", workers or 1))
        window = max(1, IN_FLIGHT_PER_WORKER * cpus)
        threads = _threads_here()
        refs: dict[Any, int] = {}
        upcoming = iter(enumerate(chunks))
        try:
            while True:
                for k, chunk in upcoming:  # top up the window, building chunks as needed
                    refs[remote.remote(function, shared, chunk, threads)] = k
                    if len(refs) >= window:
                        break
                if not refs:
                    break
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    k = refs.pop(ref)
                    outcomes[k] = ray.get(ref)
                    if progress is not None:
                        progress(outcomes[k])
        except BaseException:
            for ref in refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
    return outcomes


def _pool_context() -> Any:
    """How the local pool starts its workers: forked, unless this process runs Ray.

    A fork copies only the calling thread, so a child of a process whose Ray client threads
    hold locks can hang in its first Ray or gRPC call (seen: a local pool after a Ray run in
    the same process never finished). Then the workers come from a fork server started now,
    which has no Ray in it; otherwise fork is kept, the cheapest start on Linux.
    """
    import multiprocessing

    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        return multiprocessing.get_context("forkserver")
    return None


def _map_local(
    function: Callable[..., Any],
    args: tuple[Any, ...],
    chunks: Sequence[list[int]],
    outcomes: list[Any],
    workers: int | None,
    progress: Callable[[Any], None] | None,
) -> None:
    """The local process pool: a bounded window of chunks in flight, workers tied to us."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    count = min(workers or os.cpu_count() or 1, len(chunks))
    pool = ProcessPoolExecutor(
        max_workers=count,
        mp_context=_pool_context(),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        with _sigterm_raises():
            futures: dict[Any, int] = {}
            upcoming = iter(enumerate(chunks))
            threads = _threads_here()
            while True:
                for k, chunk in upcoming:
                    futures[pool.submit(_guarded, function, args, chunk, threads)] = k
                    if len(futures) >= IN_FLIGHT_PER_WORKER * count:
                        break
                if not futures:
                    break
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for future in done:
                    k = futures.pop(future)
                    outcomes[k] = future.result()
                    if progress is not None:
                        progress(outcomes[k])
    except BaseException:  # KeyboardInterrupt, Terminated, a broken pool: no orphans
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def chunked(count: int, size: int) -> Chunks:
    """``range(count)`` cut into consecutive chunks of at most ``size`` items (lazily).

    See :class:`Chunks`: it compares equal to the list of lists it stands for.
    """
    return Chunks(count, size)
