"""Frames of an ascent episode: altitude vs downrange, pitch and speed panels (matplotlib).

``rgb_array`` frames are drawn on an off-screen Agg canvas (no display needed); ``human`` mode
shows the same figure in a pyplot window, imported only when asked for.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ascent_gym.envs.physics.units import M_PER_KM


def draw_frame(
    figure: Figure,
    history: Sequence[tuple[float, float, float, float, float]],
    body_radius_m: float,
    target_altitude_m: float,
    title: str,
) -> None:
    """Draw ``history`` rows ``(t, downrange_rad, altitude_m, pitch_rad, speed_m_s)``."""
    figure.clear()
    h = np.array(history, dtype=float).reshape(-1, 5)
    ax1, ax2, ax3 = figure.subplots(3, 1, gridspec_kw={"height_ratios": [2, 1, 1]})
    ax1.plot(h[:, 1] * body_radius_m / M_PER_KM, h[:, 2] / M_PER_KM, color="tab:blue")
    ax1.axhline(target_altitude_m / M_PER_KM, color="k", lw=0.8, ls="--", label="target periapsis")
    ax1.set_xlabel("downrange [km]")
    ax1.set_ylabel("altitude [km]")
    ax1.legend(loc="lower right", fontsize=7)
    ax2.plot(h[:, 0], np.degrees(h[:, 3]), color="tab:orange")
    ax2.set_ylabel("pitch [deg]")
    ax3.plot(h[:, 0], h[:, 4] / M_PER_KM, color="tab:green")
    ax3.set_ylabel("speed [km/s]")
    ax3.set_xlabel("time since ignition [s]")
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()


class FrameRenderer:
    """Renders frames for ``rgb_array`` mode, or a live window for ``human`` mode."""

    #: Draws one frame from a history (the 3-D env's renderer replaces it).
    draw = staticmethod(draw_frame)

    def __init__(self, mode: str, body_radius_m: float, target_altitude_m: float) -> None:
        self.mode = mode
        self.body_radius_m = body_radius_m
        self.target_altitude_m = target_altitude_m
        self._window = None
        if mode == "human":
            import matplotlib.pyplot as plt  # only for a window

            plt.ion()
            self._window = plt.figure(figsize=(6, 6))
            self.figure = self._window
        else:
            self.figure = Figure(figsize=(6, 6), dpi=80)
            FigureCanvasAgg(self.figure)

    def render(self, history: Sequence[tuple[float, ...]], title: str) -> np.ndarray | None:
        """Draw and return an ``(H, W, 3)`` uint8 frame (``rgb_array``) or refresh the window."""
        self.draw(self.figure, history, self.body_radius_m, self.target_altitude_m, title)
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.pause(0.001)
            return None
        canvas = self.figure.canvas
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Close the window, if any."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = None


def speed(radial_m_s: float, horizontal_m_s: float) -> float:
    """Inertial speed from its components."""
    return math.hypot(radial_m_s, horizontal_m_s)
