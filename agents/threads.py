"""How many threads torch uses in each process: one, unless told otherwise.

torch's default (one thread per core) makes the small networks here slower, not faster: their
matrix products are too small to split, and the threads contend with the environments and with
each other (SB3 PPO trained 8x slower with torch's default threads here). Evaluation and
training set the count through :func:`set_torch_threads`, which also writes it to the
environment variable :data:`TORCH_THREADS_ENV` for processes started later; the evaluation
executors pass the caller's count with every chunk, so local, fork-server and Ray workers
(remote ones included) use it whatever environment they started with.
"""

from __future__ import annotations

import os

#: Environment variable holding the per-process torch thread count (read by every process).
TORCH_THREADS_ENV = "ASCENT_TORCH_THREADS"
#: The count when nothing says otherwise.
DEFAULT_TORCH_THREADS = 1


def _checked(value: object, where: str) -> int:
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise ValueError(f"{where} = {value!r} must be a positive integer") from None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{where} = {value!r} must be a positive integer")
    return value


def torch_threads() -> int:
    """The thread count this process should give torch (``$ASCENT_TORCH_THREADS`` or 1).

    Raises
    ------
    ValueError
        If the environment variable is set to anything but a positive integer.
    """
    raw = os.environ.get(TORCH_THREADS_ENV)
    if raw is None or raw == "":
        return DEFAULT_TORCH_THREADS
    return _checked(raw, TORCH_THREADS_ENV)


def set_torch_threads(threads: int | None = None, *, export: bool = True) -> int:
    """Give torch ``threads`` threads here (default: :func:`torch_threads`); return the count.

    An explicit count is also written to :data:`TORCH_THREADS_ENV` (unless ``export`` is
    False, as in a worker told its count), so processes started after this call use it too.

    Raises
    ------
    ValueError
        If ``threads`` (or the environment variable) is not a positive integer.
    """
    if threads is None:
        count = torch_threads()
    else:
        count = _checked(threads, "torch threads")
        if export:
            os.environ[TORCH_THREADS_ENV] = str(count)
    import torch

    if torch.get_num_threads() != count:
        torch.set_num_threads(count)
    return count
