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


def _save(fig: Figure, path: str | Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return write_bytes_atomic(path, buffer.getvalue())


def plot_error_scatter(documents: list[dict], path: str | Path) -> Path:
    """Periapsis vs apoapsis height error per policy (km, symmetric-log axes)."""
    fig = Figure(figsize=(6.5, 5.5))
    ax = fig.subplots()
    for doc in documents:
        pe = [e["periapsis_error_km"] for e in doc["episodes"]]
        ap = [e["apoapsis_error_km"] for e in doc["episodes"]]
        ax.scatter(pe, ap, s=8, alpha=0.6, label=doc["policy"])
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_yscale("symlog", linthresh=0.1)
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("periapsis height error [km]")
    ax.set_ylabel("apoapsis height error [km]")
    ax.legend(fontsize=8)
    ax.set_title(_suite_title(documents[0]), fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_error_cdf(documents: list[dict], path: str | Path) -> Path:
    """Empirical CDF of the insertion error per policy (km, log axis)."""
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.subplots()
    for doc in documents:
        x = sorted(
            max(e["insertion_error_km"], 1e-4)
            for e in doc["episodes"]
            if isinstance(e["insertion_error_km"], float)
        )
        ax.step(x, [(k + 1) / len(x) for k in range(len(x))], where="post", label=doc["policy"])
    ax.set_xscale("log")
    ax.set_xlabel("insertion error [km]")
    ax.set_ylabel("fraction of episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(_suite_title(documents[0]), fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_median_episodes(
    traces: dict[str, list[dict]], body_radius_m: float, path: str | Path, title: str
) -> Path:
    """Altitude vs downrange and pitch vs time of each policy's median episode."""
    fig = Figure(figsize=(7, 6.5))
    ax1, ax2 = fig.subplots(2, 1)
    for policy, steps in traces.items():
        downrange = [s["downrange_rad"] * body_radius_m / M_PER_KM for s in steps]
        altitude = [s["altitude_m"] / M_PER_KM for s in steps]
        ax1.plot(downrange, altitude, label=policy)
        ax2.plot(
            [s["time_s"] for s in steps[1:]],
            [math.degrees(s["pitch_rad"]) for s in steps[1:]],
            label=policy,
        )
    ax1.set_xlabel("downrange [km]")
    ax1.set_ylabel("altitude [km]")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("time since ignition [s]")
    ax2.set_ylabel("thrust pitch [deg]")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _suite_title(doc: dict) -> str:
    s = doc["suite"]
    kind = "nominal" if s["nominal"] else "dispersed"
    return f"{s['scenario']}: {s['episodes']} {kind} episodes, seed {s['seed']}"


def plot_training_curves(
    curves: dict[int, list[dict]],
    path: str | Path,
    title: str,
    reference_km: float | None = None,
    reference_label: str = "mass-law",
) -> Path:
    """Selection-suite median insertion error vs training steps, one line per seed (log y)."""
    fig = Figure(figsize=(6.5, 4.2))
    ax = fig.subplots()
    for seed, curve in sorted(curves.items()):
        steps = [p["timesteps"] for p in curve]
        ax.plot(
            steps,
            [p["insertion_error_median_km"] for p in curve],
            marker="o",
            ms=3,
            label=f"seed {seed}",
        )
    if reference_km is not None:
        ax.axhline(reference_km, color="k", ls="--", lw=1, label=f"{reference_label} (same suite)")
    ax.set_yscale("log")
    ax.set_xlabel("training steps (agent decisions)")
    ax.set_ylabel("median insertion error [km]\n(selection suite, deterministic)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
