"""The thrust attitude of a burn: pitch and yaw in the coast orbit's frame at ignition.

NASA TM-X-66180 iterates on the three direction cosines of the thrust vector; we keep its unit
norm by construction with the two angles of the report's Figure II: pitch from the velocity vector
to the projection of the thrust vector on the orbit plane, positive towards the outward in-plane
normal of the velocity (``v_hat x h_hat``, "up"); yaw from that projection to the thrust vector,
positive towards the orbit normal ``h_hat``. Pitch +-180 deg is retrograde.
"""

from __future__ import annotations

import math

import numpy as np


def attitude_frame(position_m: np.ndarray, velocity_m_s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Unit vectors (velocity, up in-plane normal ``v_hat x h_hat``, orbit normal) of a state."""
    v_hat = velocity_m_s / np.linalg.norm(velocity_m_s)
    h = np.cross(position_m, velocity_m_s)
    h_hat = h / np.linalg.norm(h)
    up = np.cross(v_hat, h_hat)
    return v_hat, up, h_hat


def direction_in_frame(frame: tuple[np.ndarray, ...], pitch: float, yaw: float) -> np.ndarray:
    """Inertial unit thrust vector for pitch/yaw in a given frame.

    The frame is an argument, not derived from a state, so a dispersed flight can keep the
    nominal plan's frame and a turning attitude reuses one frame for the whole burn.
    """
    v_hat, up, h_hat = frame
    cy = math.cos(yaw)
    return cy * (math.cos(pitch) * v_hat + math.sin(pitch) * up) + math.sin(yaw) * h_hat


def thrust_direction(
    position_m: np.ndarray, velocity_m_s: np.ndarray, pitch_rad: float, yaw_rad: float
) -> np.ndarray:
    """Inertial unit thrust vector for pitch/yaw measured in the state's orbit frame."""
    return direction_in_frame(attitude_frame(position_m, velocity_m_s), pitch_rad, yaw_rad)


def pitch_yaw_of(
    position_m: np.ndarray, velocity_m_s: np.ndarray, direction: np.ndarray
) -> tuple[float, float]:
    """Inverse of :func:`thrust_direction`: pitch and yaw (rad) of a unit vector."""
    v_hat, up, h_hat = attitude_frame(position_m, velocity_m_s)
    yaw = math.asin(max(-1.0, min(1.0, float(direction @ h_hat))))
    pitch = math.atan2(float(direction @ up), float(direction @ v_hat))
    return pitch, yaw
