"""Atomic file writes: a reader sees the old file or the new one, never half of either.

A write goes through a temporary file in the target's folder, named
``.NAME.HOST-PID.RANDOM.tmp``, and a rename. Whatever interrupts it, the target is whole:

* an exception, ``KeyboardInterrupt`` or SIGTERM (which the CLI turns into an exception) removes
  the temporary file before it propagates;
* SIGKILL (or a power cut) cannot be caught and leaves the temporary file behind. Such a stale
  file is **ignored** by every reader (it ends in ``.tmp``, and readers take ``*.json``) and
  **removed** by the next write to the same target from the same host once the process named
  in it is gone (a live writer's file is never touched).

:func:`check_writable` lets a command fail before a long run rather than after it.
:func:`encode_non_finite` / :func:`decode_non_finite` are the one spelling of infinities and NaN
in every JSON file written here (results files, scenario files).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import socket
import tempfile
from pathlib import Path
from typing import Any

#: The strings that stand for the floats JSON has no literal for (``json`` would write the
#: non-standard ``Infinity``/``NaN``, which strict readers refuse): ``str`` of the float.
NON_FINITE_STRINGS = ("inf", "-inf", "nan")


def encode_non_finite(value: Any) -> Any:
    """``value`` with each non-finite float, at any depth of dicts, lists and tuples, as a string.

    The string is one of :data:`NON_FINITE_STRINGS`; tuples become lists (as JSON writes them).
    """
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: encode_non_finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [encode_non_finite(v) for v in value]
    return value


def decode_non_finite(value: Any, keep: tuple[str, ...] = ()) -> Any:
    """The inverse of :func:`encode_non_finite`: the strings back as floats.

    Values under the keys in ``keep`` (fields that hold text, such as a termination reason) stay
    as they are, so a name spelt ``"inf"`` is not taken for a number.
    """
    if isinstance(value, str) and value in NON_FINITE_STRINGS:
        return float(value)
    if isinstance(value, dict):
        return {k: v if k in keep else decode_non_finite(v, keep) for k, v in value.items()}
    if isinstance(value, list):
        return [decode_non_finite(v, keep) for v in value]
    return value


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9-]", "", socket.gethostname().split(".")[0]) or "host"


def _writer_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Delete the temporary files of ``path`` left by writers of this host that are gone.

    Returns the files removed. Another host's files and live writers' files are kept.
    """
    path = Path(path)
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.{re.escape(_host())}-(\d+)\.[^.]+\.tmp$")
    removed = []
    with contextlib.suppress(OSError):
        for entry in path.parent.iterdir():
            match = pattern.match(entry.name)
            pid = int(match.group(1)) if match else os.getpid()
            if pid != os.getpid() and not _writer_alive(pid):
                with contextlib.suppress(OSError):
                    entry.unlink()
                    removed.append(entry)
    return removed


def check_writable(path: str | Path, what: str = "output file") -> Path:
    """Raise ``ValueError`` now if ``path`` could not be written later (one line, naming it).

    The folder (or, if it does not exist yet, the nearest existing folder above it, where it
    would be created) must take a new file: tried by creating and removing an empty one, which
    is the only test that holds for every user (root included) and read-only file systems. An
    existing ``path`` must not be a folder. Nothing is left behind.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ValueError(f"{what} {str(path)!r}: {str(folder)!r} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".ascent-write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ValueError(
            f"{what} {str(path)!r} cannot be written ({err.strerror or err} in {str(folder)!r})"
        ) from None
    return path


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The temporary file is flushed and fsynced before ``os.replace``, so an interruption at any
    point leaves either the previous file intact or the complete new one (see the module
    docstring for what a SIGKILL leaves and who removes it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.{_host()}-{os.getpid()}.", suffix=".tmp", dir=path.parent
    )
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide the file from others
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """Serialize ``data`` as indented JSON (NaN/inf rejected) and write it atomically."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    return write_bytes_atomic(path, text.encode("utf-8"))


def replace_section(path: str | Path, begin: str, end: str, text: str) -> Path:
    """Replace what stands between the markers ``begin`` and ``end`` of ``path`` (atomic).

    Generated tables live between such markers in the README and the docs pages, so a command,
    never a hand edit, writes them; the rest of the page is kept as it is.

    Raises
    ------
    ValueError
        If either marker is missing or they are out of order.
    """
    page = Path(path)
    content = page.read_text(encoding="utf-8")
    start, stop = content.find(begin), content.find(end)
    if start < 0 or stop < start + len(begin):
        raise ValueError(f"{page}: needs the markers {begin} ... {end}, in that order")
    new = content[: start + len(begin)] + "\n" + text + "\n" + content[stop:]
    return write_bytes_atomic(page, new.encode("utf-8"))


def read_bounded(path: Any, limit: int) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes.

    The one reader of every file a user hands us (scenario, agent, results files): the size is
    checked before reading and the read stops at ``limit + 1`` bytes whatever the file became
    meanwhile, so a link to ``/dev/zero`` or a growing file never fills memory.

    Raises
    ------
    ValueError
        One line without the path (the caller names the file): not a regular file, too large,
        unreadable, or grown past the limit while being read.
    """
    import stat
    from pathlib import Path

    path = Path(path)
    try:
        info = path.stat()  # follows links: a link to a regular file is fine
        if not stat.S_ISREG(info.st_mode):
            raise ValueError("not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{info.st_size} bytes, more than the {limit} allowed")
        with path.open("rb") as handle:
            data = handle.read(limit + 1)
    except OSError as err:
        raise ValueError(f"cannot read it ({err.strerror or err})") from None
    if len(data) > limit:
        raise ValueError(f"grew past the {limit} bytes allowed while being read")
    return data
