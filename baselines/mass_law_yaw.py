"""The mass-law pitch with a linear yaw program as a policy on ``Ascent3DEnv`` observations.

The guidance is :mod:`ascent_gym.baselines.yaw_law` (the mass law of the mass-law ascent
guidance document for the pitch, our linear yaw program for the plane), flown as
:class:`~ascent_gym.baselines.mass_law.MassLawGuidance` flies the planar law: an inner loop at
1 Hz on the policy's own clock (calls since the row's reset times the control interval), the
pitch law at the interval's mid-point mass between updates, and below ``t_b`` = 10 s a
terminal hold of ``thbar`` while the last yaw program ``psi0 + psi1 (t - t_update)`` flies on
(both open loop to cutoff).

**What it reads.** Only the observation (:mod:`ascent_gym.envs.task.codec3d`): the radius
``r``, radial and horizontal speeds ``v_r``, ``v_h`` and the mass as in the planar codec, and
``z = r . n`` (component 8 times 100 km), ``v_z = v . n`` (component 9 times 100 m/s) relative to
the unit normal ``n`` of the target plane; the engine data are the vehicle's nominal values.

**From the law's yaw to the env's yaw.** The law asks for a thrust direction ``i_F`` with
``sin p`` along the local vertical (``p`` the mass law's pitch) and ``n . i_F = sin psi``
(``psi`` the program's yaw, out of the *target* plane). The env's attitude is ``i_F = (sin p,
cos p cos y, cos p sin y)`` in the local frame (``u_r``, ``a = h x u_r``, ``h``) of the
*current* orbit plane (``h`` its unit normal), so the pitch is the same and the yaw ``y`` has
to be solved for. Write ``n = n_r u_r + n_a a + n_c h``: ``n_r = z / r``; the velocity is ``v_r
u_r + v_h a`` (it has no ``h`` part), so ``v_z = v_r n_r + v_h n_a`` gives ``n_a = (v_z - v_r
n_r) / v_h``; and ``n_c = sqrt(1 - n_r^2 - n_a^2)``, taken positive (the current orbit turns
the same way as the target's: its normal within 90 deg of ``n``). Then

    n . i_F = n_r sin p + cos p (n_a cos y + n_c sin y) = n_r sin p + cos p cos(beta) sin(y + eps)

with ``cos beta = sqrt(n_a^2 + n_c^2) = sqrt(1 - n_r^2)`` and ``eps = atan2(n_a, n_c)``, so

    y = asin((sin psi - n_r sin p) / (cos p cos beta)) - eps,

the branch with ``cos(y + eps) > 0`` (thrust forward). In the target plane (``n = h``: ``n_r =
n_a = 0``) this is ``sin y = sin psi / cos p``: the env's yaw is an azimuth in the horizontal
plane, the program's an angle out of the plane, and they differ by the pitch alone.

**Why the tilt matters.** The current plane is tilted from the target's by the plane error
still to be removed and, while the vehicle is out of the target plane, by much more: on
falcon9-dogleg ``n_a`` reaches 0.065
(``eps`` 3.7 deg) mid-burn, more than the yaw then commanded, and ``n_r sin p`` (the target
normal leaning off the horizontal by ``z / r``) takes a share of the out-of-plane thrust from
the pitch. With the conversion the flown ``n . i_F`` is the program's ``sin psi`` (checked in
flight: ``n_r`` and ``n_a`` from the float32 observation agree with the state's to 7e-9).
Measured against the same law with the tilt ignored (``n_r = n_a = 0``, only ``sin y = sin psi /
cos p``; ``experiments/benchmarks/guidance3d.py`` flies the converted law): the 1 Hz re-solve
closes the plane either way, but ignoring the tilt spends 51.7 kg over the 3-D optimum on the
dog-leg against 6.1 kg (5.1 against 3.3 kg on falcon9-iss), the price of steering against the
program's model; it ends closer on the dog-leg all the same (nominal heights -16 / -5 m
against -45 / +24 m, dispersed insertion-error p95 0.48 km against 0.84 km).

This is the geometry of :func:`~ascent_gym.baselines.yaw_law.thrust_direction`, whose azimuth
``phi`` from the target plane's downrange is ``y + eps``. The conversion is made at the
interval's mid-point: the local frame is turned by the downrange angle ``v_h dt / (2 r)`` the
vehicle travels in half an interval (the env holds the attitude in the local frame over it).

The yaw is clipped to the task's yaw limit and the pitch to the pitch limit (the action's
range). Degenerate observations have defined results, never NaN and never an exception: a row
whose observation is not finite, or has no radius, mass or horizontal speed, holds its last
command (zero before the first) and skips the update; an update whose numbers are not finite
is discarded (the previous law keeps steering); ``cos p`` and ``cos beta`` are kept away from
zero and the arcsine's argument clipped to [-1, 1].
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from ascent_gym.baselines.arithmetic import ARRAY, FLOAT
from ascent_gym.baselines.mass_law import TERMINAL_SWITCH_S, UPDATE_INTERVAL_S, mass_law_update
from ascent_gym.baselines.policy import attitude_action, check_mask, rows_to_reset, task_of
from ascent_gym.baselines.yaw_law import yaw_program

_CLOCK_SLACK_S = 1e-9
_COS_FLOOR = 1e-6


@dataclass
class _Memory:
    """Guidance state between calls, one entry per row."""

    calls: np.ndarray
    next_update: np.ndarray
    thbar: np.ndarray
    theta0: np.ndarray
    theta1: np.ndarray
    psi0: np.ndarray
    psi1: np.ndarray
    time_of_update: np.ndarray
    terminal: np.ndarray
    t_b: np.ndarray
    updates: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray

    @classmethod
    def fresh(cls, n: int) -> _Memory:
        return cls(
            calls=np.zeros(n, dtype=np.int64),
            next_update=np.zeros(n),
            thbar=np.zeros(n),
            theta0=np.zeros(n),
            theta1=np.zeros(n),
            psi0=np.zeros(n),
            psi1=np.zeros(n),
            time_of_update=np.zeros(n),
            terminal=np.zeros(n, dtype=bool),
            t_b=np.full(n, np.inf),
            updates=np.zeros(n, dtype=np.int64),
            pitch=np.zeros(n),
            yaw=np.zeros(n),
        )

    def reset_rows(self, rows: np.ndarray) -> None:
        blank = _Memory.fresh(rows.size)
        for name, value in vars(blank).items():
            getattr(self, name)[rows] = value


def yaw_in_current_plane(
    pitch_rad: np.ndarray,
    out_of_target_plane_rad: np.ndarray,
    normal_radial: np.ndarray,
    normal_along: np.ndarray,
) -> np.ndarray:
    """The env's yaw (out of the current orbit plane) giving ``n . i_F = sin(psi)``.

    ``normal_radial`` and ``normal_along`` are the target normal's components along the local
    vertical and the current along-track axis (the module docstring's ``n_r``, ``n_a``).
    """
    n_r = np.clip(normal_radial, -1.0, 1.0)
    n_c = np.sqrt(np.maximum(1.0 - n_r * n_r - normal_along * normal_along, 0.0))
    cos_beta = np.maximum(np.sqrt(np.maximum(1.0 - n_r * n_r, 0.0)), _COS_FLOOR)
    cos_p = np.maximum(np.cos(pitch_rad), _COS_FLOOR)
    q = (np.sin(out_of_target_plane_rad) - n_r * np.sin(pitch_rad)) / (cos_p * cos_beta)
    return np.arcsin(np.clip(q, -1.0, 1.0)) - np.arctan2(normal_along, n_c)


class MassLawYawGuidance:
    """Mass-law pitch and linear yaw program as a policy on the 3-D task (module docstring).

    Parameters
    ----------
    task : Ascent3DTask or a 3-D ascent env
        The task it flies: codec (with the target plane), scenario (nominal engine, target,
        body), control interval, pitch and yaw limits.
    batched : bool
        Take ``(N, 11)`` observations and return ``(N, 2)`` actions instead of one ``(11,)``
        and a ``(2,)``. One due row is solved as floats, several as arrays, with the same
        arithmetic, so a batch equals its rows flown alone bit for bit.
    terminal_switch_s : float
        Hold ``thbar`` (and fly the last yaw program) once an update finds ``t_b`` below this
        (the document: 10 s).
    update_interval_s : float
        Inner-loop period on the policy's clock (the document: 1 s).

    Raises
    ------
    ValueError
        On the planar task (no target plane to steer to) or an out-of-range option.
    """

    def __init__(
        self,
        task: Any,
        *,
        batched: bool = False,
        terminal_switch_s: float = TERMINAL_SWITCH_S,
        update_interval_s: float = UPDATE_INTERVAL_S,
    ) -> None:
        for field, value in (
            ("terminal_switch_s", terminal_switch_s),
            ("update_interval_s", update_interval_s),
        ):
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{field} = {value!r} must be a number")
        if not 0.0 <= terminal_switch_s < math.inf:
            raise ValueError(f"terminal_switch_s = {terminal_switch_s!r} must be finite and >= 0")
        if not 0.0 < update_interval_s < math.inf:
            raise ValueError(f"update_interval_s = {update_interval_s!r} must be finite and > 0")
        task = task_of(task)
        if not hasattr(task.codec, "target_normal"):
            raise ValueError("mass-law-yaw flies the 3-D task only (it steers to a target plane)")
        self.batched = batched
        self.codec = task.codec
        sc = task.scenario
        self.scenario = sc
        self.control_interval_s = float(task.control_interval_s)
        self.pitch_limit_rad = float(task.config.pitch_limit_rad)
        self.yaw_limit_rad = float(task.config.yaw_limit_rad)
        engine = sc.vehicle.engine
        self.mass_flow = float(engine.mass_flow_kg_s)
        self.exhaust_velocity = float(engine.exhaust_velocity_m_s)
        self.terminal_switch_s = float(terminal_switch_s)
        self.update_interval_s = float(update_interval_s)
        self._memory: _Memory | None = None

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the rows in ``mask`` (every row for None): they start a new episode."""
        if self._memory is None:
            check_mask(mask)
            return
        rows = rows_to_reset(mask, self._memory.calls.shape[0])
        if rows is None:
            self._memory = None
            return
        self._memory.reset_rows(rows)

    @property
    def update_count(self) -> np.ndarray:
        """Inner-loop updates per row since its reset (the one that switched included)."""
        if self._memory is None:
            return np.zeros(1, dtype=np.int64)
        return self._memory.updates.copy()

    @property
    def time_to_go_s(self) -> np.ndarray:
        """``t_b`` per row as the last update found it (``inf`` before the first)."""
        if self._memory is None:
            return np.full(1, np.inf)
        return self._memory.t_b.copy()

    def _solve(
        self, mass: Any, v_h: Any, v_r: Any, radius: Any, z: Any, v_z: Any, xp: Any
    ) -> tuple[Any, ...]:
        """``(t_b, thbar, theta0, theta1, psi0, psi1)`` of one update (floats or arrays)."""
        sc = self.scenario
        body = sc.body
        t_b, thbar, theta0, theta1 = mass_law_update(
            mass,
            self.mass_flow,
            self.exhaust_velocity,
            v_h,
            v_r,
            radius - body.radius_m,
            sc.target.periapsis_altitude_m,
            sc.target.apoapsis_altitude_m,
            body.radius_m,
            body.mu_m3_s2,
            3,
            xp,
        )
        psi0, psi1 = yaw_program(
            z, v_z, radius, t_b, mass / self.mass_flow, self.exhaust_velocity, body.mu_m3_s2, xp
        )
        return t_b, thbar, theta0, theta1, psi0, psi1

    def _update(self, mem: _Memory, rows: np.ndarray, columns: tuple[np.ndarray, ...]) -> None:
        """The inner loop on the due ``rows``; a row whose numbers are not finite keeps its law."""
        picked = [c[rows] for c in columns]
        if rows.size == 1:
            try:
                out = self._solve(*(float(c[0]) for c in picked), FLOAT)
            except (ArithmeticError, ValueError):
                return
            values = np.array([[float(x)] for x in out])
        else:
            with np.errstate(all="ignore"):
                out = self._solve(*picked, ARRAY)
            values = np.stack([np.asarray(x, dtype=float) for x in out])
        ok = np.all(np.isfinite(values), axis=0)
        t_b, thbar, theta0, theta1, psi0, psi1 = values[:, ok]
        good = rows[ok]
        terminal = t_b < self.terminal_switch_s
        # dv_h <= 0 gives t_b = 0 and zero angles: keep the previous thbar and yaw program.
        keep = ~terminal | (t_b > 0.0)
        owned = mem.calls[good] * self.control_interval_s
        mem.thbar[good] = np.where(keep, thbar, mem.thbar[good])
        mem.psi0[good] = np.where(keep, psi0, mem.psi0[good])
        mem.psi1[good] = np.where(keep, psi1, mem.psi1[good])
        mem.time_of_update[good] = np.where(keep, owned, mem.time_of_update[good])
        mem.theta0[good] = theta0
        mem.theta1[good] = theta1
        mem.terminal[good] = terminal
        mem.t_b[good] = t_b
        mem.updates[good] += 1

    def attitude(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pitch and yaw commands (rad) for observations ``(N, 11)``; call once per step."""
        obs = np.atleast_2d(observation)
        phys = self.codec.decode(obs)
        n = obs.shape[0]
        mem = self._memory
        if mem is None or mem.calls.shape[0] != n:
            mem = self._memory = _Memory.fresh(n)
        dt = self.control_interval_s
        radius = np.asarray(phys["radius_m"], dtype=float)
        v_r = np.asarray(phys["radial_speed_m_s"], dtype=float)
        v_h = np.asarray(phys["horizontal_speed_m_s"], dtype=float)
        mass = np.asarray(phys["mass_kg"], dtype=float)
        z = np.asarray(phys["out_of_plane_m"], dtype=float)
        v_z = np.asarray(phys["out_of_plane_speed_m_s"], dtype=float)
        sane = (radius > 0.0) & (mass > 0.0) & (v_h > 0.0)
        for x in (radius, v_r, v_h, mass, z, v_z):
            sane &= np.isfinite(x)
        owned = mem.calls * dt
        due = sane & ~mem.terminal & (owned >= mem.next_update - _CLOCK_SLACK_S)
        if np.any(due):
            rows = np.flatnonzero(due)
            self._update(mem, rows, (mass, v_h, v_r, radius, z, v_z))
            ticks = np.floor((owned[rows] + _CLOCK_SLACK_S) / self.update_interval_s) + 1.0
            mem.next_update[rows] = ticks * self.update_interval_s
        mem.calls += 1
        with np.errstate(all="ignore"):
            # The laws at the interval's mid-point: the mass law at the mid-point mass (terminal:
            # thbar held), the yaw program at the mid-point time.
            m_mid = mass - 0.5 * self.mass_flow * dt
            law = np.where(mem.terminal, mem.thbar, mem.thbar + mem.theta0 + mem.theta1 * m_mid)
            psi = mem.psi0 + mem.psi1 * (owned + 0.5 * dt - mem.time_of_update)
            # The target normal in the local frame, turned to the interval's mid-point.
            n_r = z / radius
            n_a = (v_z - v_r * n_r) / v_h
            half = 0.5 * dt * v_h / radius
            c, s = np.cos(half), np.sin(half)
            yaw = yaw_in_current_plane(law, psi, n_r * c + n_a * s, n_a * c - n_r * s)
        use = sane & (mem.updates > 0) & np.isfinite(law) & np.isfinite(yaw)
        mem.pitch = np.where(use, law, mem.pitch)
        mem.yaw = np.where(use, yaw, mem.yaw)
        return mem.pitch.copy(), mem.yaw.copy()

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Actions in [-1, 1]: ``(pitch, yaw)`` over their limits."""
        pitch, yaw = self.attitude(observation)
        return attitude_action(pitch, yaw, self.pitch_limit_rad, self.yaw_limit_rad, self.batched)
