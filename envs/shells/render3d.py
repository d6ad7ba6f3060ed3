"""Frames of a 3-D ascent episode: altitude and out-of-plane distance over time, pitch and yaw.

The same renderer as the planar env's (:class:`~ascent_gym.envs.shells.render.FrameRenderer`,
off-screen Agg for ``rgb_array``), drawing these panels instead.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from ascent_gym.envs.physics.units import M_PER_KM
from ascent_gym.envs.shells.render import FrameRenderer


def draw_frame_3d(
    figure: Figure,
    history: Sequence[tuple[float, float, float, float, float]],
    body_radius_m: float,
    target_altitude_m: float,
    title: str,
) -> None:
    """Draw ``history`` rows ``(t, altitude_m, out_of_plane_m, pitch_rad, yaw_rad)``.

    ``body_radius_m`` is unused (the panels are against time); it keeps the planar signature.
    """
    del body_radius_m
    figure.clear()
    h = np.array(history, dtype=float).reshape(-1, 5)
    ax1, ax2, ax3 = figure.subplots(3, 1, sharex=True)
    ax1.plot(h[:, 0], h[:, 1] / M_PER_KM, color="tab:blue")
    ax1.axhline(target_altitude_m / M_PER_KM, color="k", lw=0.8, ls="--", label="target periapsis")
    ax1.set_ylabel("altitude [km]")
    ax1.legend(loc="lower right", fontsize=7)
    ax2.plot(h[:, 0], h[:, 2] / M_PER_KM, color="tab:red")
    ax2.axhline(0.0, color="k", lw=0.8, ls="--")
    ax2.set_ylabel("out of target plane [km]")
    ax3.plot(h[:, 0], np.degrees(h[:, 3]), color="tab:orange", label="pitch")
    ax3.plot(h[:, 0], np.degrees(h[:, 4]), color="tab:green", label="yaw")
    ax3.set_ylabel("attitude [deg]")
    ax3.set_xlabel("time since ignition [s]")
    ax3.legend(loc="upper right", fontsize=7)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()


class FrameRenderer3D(FrameRenderer):
    """:class:`FrameRenderer` drawing the 3-D panels."""

    draw = staticmethod(draw_frame_3d)
