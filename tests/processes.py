"""Test helper: the live child processes of a pid, read from /proc (Linux)."""

from pathlib import Path


def children(pid):
    """Pids whose parent is ``pid``, zombies left out (they are dead, only not yet reaped)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found
