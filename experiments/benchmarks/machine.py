"""The machine line of the generated benchmark sections in ``docs/benchmarks.md``.

A ratio measured on one machine says little without the machine, so every ``--docs`` section
ends with the cores and the versions it ran with. The torch version is read from the installed
package's metadata, not by importing torch, so the physics and env benchmarks stay torch-free.
:func:`require_counts` is the benchmarks' check of their count arguments.
"""

from __future__ import annotations

import argparse
import os
import platform
from importlib import metadata
from pathlib import Path

from ascent_gym.envs.physics.validation import require_positive_int

#: The generated benchmark page; each benchmark writes only between its own markers.
DOCS_PAGE = Path(__file__).resolve().parents[2] / "docs" / "benchmarks.md"


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_summary() -> str:
    """One Markdown line: cores usable here, CPU, Python, numpy, torch and gymnasium versions."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return (
        f"Machine: {cores} cores ({_cpu_name()}), Python {platform.python_version()}, "
        f"numpy {_version('numpy')}, torch {_version('torch')}, "
        f"gymnasium {_version('gymnasium')}."
    )


def require_counts(parser: argparse.ArgumentParser, args: argparse.Namespace, *names: str) -> None:
    """Refuse a count argument that is not a positive integer, as a usage error naming it."""
    for name in names:
        try:
            require_positive_int(f"--{name}", getattr(args, name))
        except ValueError as err:
            parser.error(str(err))
