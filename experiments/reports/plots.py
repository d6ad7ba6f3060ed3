"""Plots: matplotlib figures without pyplot (no display, no global state), written as PNG.

Units become km and degrees here, at the edge.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

from matplotlib.figure import Figure

from ascent_gym.agents.registry import POLICIES
from ascent_gym.envs.physics.units import M_PER_KM, RAD_PER_DEG
from ascent_gym.envs.targeting.monte_carlo import MonteCarloResult
from ascent_gym.envs.task.files import write_bytes_atomic


def plot_monte_carlo(
    result: MonteCarloResult, path: str | Path, title: str, body_radius_m: float
) -> Path:
    """Histograms of periapsis and apoapsis altitude, eccentricity and inclination."""
    panels = (
        ("periapsis_radius_m", "periapsis altitude [km]", lambda x: (x - body_radius_m) / M_PER_KM),
        ("apoapsis_radius_m", "apoapsis altitude [km]", lambda x: (x - body_radius_m) / M_PER_KM),
        ("eccentricity", "eccentricity [-]", lambda x: x),
        ("inclination_rad", "inclination [deg]", lambda x: x / RAD_PER_DEG),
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


def policy_label(spec: str) -> str:
    """A legend name for a policy spec (``ppo:DIR`` -> ``PPO agent (DIR)``)."""
    if spec in POLICIES:
        return spec
    if spec.startswith("ppo:"):
        return f"PPO agent ({spec[4:]})"
    if spec.startswith("python:"):
        parts = spec.split(":")
        return f"{parts[-1]} ({':'.join(parts[1:-1])})" if len(parts) >= 3 else spec
    return spec


def suite_title(doc: dict) -> str:
    """What a figure shows, in words: vehicle, target orbit, episode count and kind.

    Read from the file's ``identity`` block (the resolved scenario), so no preset key or file
    name appears; a document without one falls back to its scenario's name.
    """
    s = doc["suite"]
    kind = "dispersed" if s["dispersions"] else "nominal"
    episodes = f"{s['episodes']} {kind} episode{'s' if s['episodes'] != 1 else ''}"
    scenario = doc.get("identity", {}).get("scenario")
    if not isinstance(scenario, dict):
        return f"{s['scenario']}: {episodes}, suite seed {s['seed']}"
    target = scenario["target"]
    pe = float(target["periapsis_altitude_m"]) / M_PER_KM
    ap = float(target["apoapsis_altitude_m"]) / M_PER_KM
    interval = float(scenario["control_interval_s"])
    return (
        f"{scenario['vehicle']['name']} to a {pe:g} x {ap:g} km orbit\n{episodes} "
        f"(suite seed {s['seed']}), {interval:g} s control interval"
    )


def _height_errors_m(doc: dict) -> tuple[list[float], list[float], int]:
    """Finite (periapsis, apoapsis) height errors in m, and how many episodes had none."""
    pe, ap, dropped = [], [], 0
    for e in doc["episodes"]:
        x, y = float(e["periapsis_error_km"]), float(e["apoapsis_error_km"])
        if math.isfinite(x) and math.isfinite(y):
            pe.append(x * M_PER_KM)
            ap.append(y * M_PER_KM)
        else:
            dropped += 1
    return pe, ap, dropped


def plot_error_scatter(documents: list[dict], path: str | Path) -> Path:
    """Periapsis vs apoapsis height error per policy, in linear metres, success box drawn.

    Two panels: every episode, and the same axes zoomed on the success box (both height
    errors within :data:`~ascent_gym.experiments.evaluation.metrics.SUCCESS_TOLERANCE_KM`), where
    the
    closed-loop policies' errors are told apart. Linear axes, so distances on the page are
    distances in metres (the symmetric-log axes before this hid the scale).
    """
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import MaxNLocator, StrMethodFormatter

    from ascent_gym.experiments.evaluation.metrics import SUCCESS_TOLERANCE_KM

    box_m = SUCCESS_TOLERANCE_KM * M_PER_KM
    fig = Figure(figsize=(11, 5.4))
    axes = fig.subplots(1, 2)
    for doc in documents:
        pe, ap, dropped = _height_errors_m(doc)
        inside = sum(abs(x) <= box_m and abs(y) <= box_m for x, y in zip(pe, ap, strict=True))
        label = f"{policy_label(doc['policy'])}: {inside}/{len(doc['episodes'])} in the box"
        if dropped:
            label += f", {dropped} escaped (not drawn)"
        for ax in axes:
            ax.scatter(pe, ap, s=8, alpha=0.6, label=label)
    for ax, title in zip(axes, ("every episode", "zoom on the success box"), strict=True):
        ax.add_patch(
            Rectangle(
                (-box_m, -box_m),
                2 * box_m,
                2 * box_m,
                fill=False,
                ec="k",
                lw=1.2,
                ls="--",
                label=f"success: both within {SUCCESS_TOLERANCE_KM:g} km",
            )
        )
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel("periapsis height error [m]")
        ax.set_ylabel("apoapsis height error [m]")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].xaxis.set_major_locator(MaxNLocator(5))
    axes[0].xaxis.set_major_formatter(StrMethodFormatter("{x:,.0f}"))
    axes[0].yaxis.set_major_formatter(StrMethodFormatter("{x:,.0f}"))
    zoom = axes[1]
    zoom.set_xlim(-1.5 * box_m, 1.5 * box_m)
    zoom.set_ylim(-1.5 * box_m, 1.5 * box_m)
    zoom.set_aspect("equal")
    axes[0].legend(*axes[1].get_legend_handles_labels(), fontsize=7, loc="best")
    fig.suptitle(suite_title(documents[0]), fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_error_cdf(documents: list[dict], path: str | Path) -> Path:
    """Empirical CDFs per policy: the insertion error, and the larger height error.

    Success needs both height errors within the tolerance (and a cutoff), which an RMS below
    1 km does not imply; so the success line is drawn on the CDF of the larger of the two
    height errors, where its crossing with a curve reads off that policy's success rate
    (episodes that did not end in cutoff count as beyond every error). Log x axes in km.
    """
    from ascent_gym.experiments.evaluation.metrics import SUCCESS_TOLERANCE_KM

    fig = Figure(figsize=(11, 5.8))
    left, right = fig.subplots(1, 2)
    floor = 1e-4
    for doc in documents:
        n = len(doc["episodes"])
        fractions = [(k + 1) / n for k in range(n)]
        ins = sorted(max(float(e["insertion_error_km"]), floor) for e in doc["episodes"])
        worst = sorted(
            max(abs(float(e["periapsis_error_km"])), abs(float(e["apoapsis_error_km"])), floor)
            if e["termination"] == "cutoff"
            else math.inf
            for e in doc["episodes"]
        )
        rate = sum(bool(e["success"]) for e in doc["episodes"]) / n
        name = policy_label(doc["policy"])
        left.step(ins, fractions, where="post", label=name)
        right.step(worst, fractions, where="post", label=f"{name}: {100 * rate:.1f} % success")
    left.set_xlabel("insertion error (RMS of the two height errors) [km]")
    right.set_xlabel("larger of the periapsis and apoapsis height errors [km]")
    right.axvline(
        SUCCESS_TOLERANCE_KM,
        color="k",
        ls="--",
        lw=1.2,
        label=f"success line: both within {SUCCESS_TOLERANCE_KM:g} km",
    )
    for ax in (left, right):
        ax.set_xscale("log")
        ax.set_ylabel("fraction of episodes")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    fig.suptitle(suite_title(documents[0]), fontsize=9)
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
        ax1.plot(downrange, altitude, label=policy_label(policy))
        ax2.plot(
            [s["time_s"] for s in steps[1:]],
            [math.degrees(s["pitch_rad"]) for s in steps[1:]],
            label=policy_label(policy),
        )
    ax1.set_xlabel("downrange [km]")
    ax1.set_ylabel("altitude [km]")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("time since ignition [s]")
    ax2.set_ylabel("thrust pitch [deg]")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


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
