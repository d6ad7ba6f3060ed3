"""Plots: matplotlib figures without pyplot (no display, no global state), written as PNG.

Units become km and degrees here, at the edge.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

from matplotlib.figure import Figure

from ascent_gym.envs.monte_carlo import MonteCarloResult
from ascent_gym.experiments.atomic import write_bytes_atomic

M_PER_KM = 1000.0


def plot_monte_carlo(
    result: MonteCarloResult, path: str | Path, title: str, body_radius_m: float
) -> Path:
    """Histograms of periapsis and apoapsis altitude, eccentricity and inclination."""
    panels = (
        ("periapsis_radius_m", "periapsis altitude [km]", lambda x: (x - body_radius_m) / M_PER_KM),
        ("apoapsis_radius_m", "apoapsis altitude [km]", lambda x: (x - body_radius_m) / M_PER_KM),
        ("eccentricity", "eccentricity [-]", lambda x: x),
        ("inclination_rad", "inclination [deg]", lambda x: x * 180.0 / math.pi),
    )
    fig = Figure(figsize=(9, 6.5))
    axes = fig.subplots(2, 2)
    for ax, (name, label, convert) in zip(axes.flat, panels, strict=True):
        values = convert(result.values(name))
        ax.hist(values, bins=40, color="tab:blue", alpha=0.8)
        ax.axvline(convert(result.nominal[name]), color="k", lw=1.2, label="nominal")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(
        f"{title}: {result.bound_count} of {len(result.records)} samples in orbit, "
        f"seed {result.base_seed}"
    )
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return write_bytes_atomic(path, buffer.getvalue())
