"""UPFG (the Shuttle's Powered Explicit Guidance) as a policy on ``AscentEnv`` observations.

The guidance equations (thrust integrals, linear tangent steering, conic gravity, the adaptive
relaxed predictor-corrector and its convergence test) are in
:mod:`ascent_gym.baselines.upfg_solver`, in 3-D with a target plane; this module flies them on
the planar task. It steers only from what a flight computer has: the decoded observation
(radius, radial and horizontal speed, sensed thrust acceleration), the vehicle's nominal
exhaust velocity and the target; never the episode's dispersions.

Frame: on the planar ``AscentEnv`` the frame is inertial, fixed at ignition, with the orbit in
its x-y plane (target normal ``+z``): the position direction is ``(cos phi, sin phi, 0)``
where ``phi`` is the downrange angle the policy integrates itself (``v_h / r``, trapezoidal, as
:class:`~ascent_gym.baselines.open_loop.OpenLoopPolicy` does). The pitch above the local
horizontal is the angle of ``i_F`` from the local horizontal at the interval's mid-point (the
action is held over the interval).

The guidance updates at 1 Hz on the policy's own clock (calls times the control interval, as
:class:`~ascent_gym.baselines.mass_law.MassLawGuidance`); between updates it commands from the
last linear tangent law. The first update (cold start) iterates up to
:data:`COLD_START_PASSES` passes, later ones up to ``passes`` (default 10) from the previous
solution less the thrust velocity sensed since (the velocity change less the mean of the
gravity at both ends; only the first guess of the next update depends on it).

Terminal phase: once an update finds ``t_go`` below ``terminal_s`` (default 6 s) the
predictor-corrector stops. As ``t_go -> 0`` it divides by ``t_go`` (``1.2 r_thrust / t_go``)
and by ``Q - S J/L ~ t_go^3``, so the last seconds' updates amplify small state errors into
attitude swings (frozen at 2 s, falcon9-leo200 misses by 130 m and centaur-leo185 by 900 m;
4 s to 8 s give under 21 m on every ascent preset, 6 s under 10 m). What steers after that is
``terminal_mode``:

* ``"velocity"`` (default): every call, the pitch is the direction of the velocity still to be
  gained in the local frame, ``atan2(-v_r + (mu/r^2 - v_h^2/r) t_go, v_T - v_h)`` (radial speed
  zero and horizontal speed ``v_T`` at cutoff; the position is no longer steered, which over
  the last 6 s costs metres). Feedback on ``v_r`` cancels the episode's pitch pointing error,
  which the frozen law would carry to cutoff: dispersed falcon9-leo200 (a circular target,
  where the flight-path angle at cutoff moves both heights) insertion error median 10 m, p95
  31 m against 81 m, 227 m frozen (200 episodes).
* ``"freeze"``: the last linear tangent law flies open loop to cutoff.

Fallback: an update whose numbers are degenerate (``a_T <= 0``, ``t_go <= 0``, an unconverged
conic, anything nonfinite) is discarded and the previous law keeps steering; a nonfinite
observation or command holds the last pitch (zero before the first update), so an episode sees
no NaN and no exception.

Approximations beyond the solver's: the downrange angle is the policy's integral, not a
navigated position; no yaw steering (the target plane is the orbit plane).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ascent_gym.baselines.arithmetic import ARRAY, FLOAT
from ascent_gym.baselines.policy import attitude_action, check_mask, rows_to_reset, task_of
from ascent_gym.baselines.upfg_solver import (
    RELAXATION,
    SOLUTION_FIELDS,
    UpfgSolution,
    UpfgTarget,
    cold_start,
    solution_fields,
    solution_from_fields,
    thrust_direction,
    upfg_update,
)

#: Guidance update period on the policy's own clock (as the mass-law's inner loop).
UPDATE_INTERVAL_S = 1.0
#: Below this t_go the updates stop and the terminal mode steers to cutoff.
TERMINAL_S = 6.0
#: Terminal phases: velocity feedback (the default) or the last linear tangent law frozen.
TERMINAL_MODES = ("velocity", "freeze")
#: Passes allowed at the cold start (first update) and at each later update.
COLD_START_PASSES = 40
UPDATE_PASSES = 10
_CLOCK_SLACK_S = 1e-9
_NORMAL = (0.0, 0.0, 1.0)  # orbit-plane normal of the planar env's frame


@dataclass
class _Memory:
    """Per-row state: clocks, downrange integral, last solution and the sensed-velocity base."""

    calls: np.ndarray
    next_update: np.ndarray
    downrange: np.ndarray
    rate: np.ndarray
    solved: np.ndarray
    solution: np.ndarray  # (n, SOLUTION_FIELDS): the UpfgSolution fields flattened
    relaxation: np.ndarray
    velocity: np.ndarray  # (n, 3) at the last update
    gravity: np.ndarray  # (n, 3) at the last update
    time_of_update: np.ndarray
    terminal: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    updates: np.ndarray
    cold_passes: np.ndarray
    passes_total: np.ndarray
    passes_max: np.ndarray
    unconverged: np.ndarray

    @classmethod
    def fresh(cls, n: int, relaxation: float = RELAXATION) -> _Memory:
        def zeros() -> np.ndarray:
            return np.zeros(n)

        def counts() -> np.ndarray:
            return np.zeros(n, dtype=np.int64)

        return cls(
            calls=counts(),
            next_update=zeros(),
            downrange=zeros(),
            rate=zeros(),
            solved=np.zeros(n, dtype=bool),
            solution=np.zeros((n, SOLUTION_FIELDS)),
            relaxation=np.full(n, relaxation),
            velocity=np.zeros((n, 3)),
            gravity=np.zeros((n, 3)),
            time_of_update=zeros(),
            terminal=np.zeros(n, dtype=bool),
            pitch=zeros(),
            yaw=zeros(),
            updates=counts(),
            cold_passes=counts(),
            passes_total=counts(),
            passes_max=counts(),
            unconverged=counts(),
        )

    def reset_rows(self, rows: np.ndarray, relaxation: float) -> None:
        blank = _Memory.fresh(rows.size, relaxation)
        for name, value in vars(blank).items():
            getattr(self, name)[rows] = value


def _atan2(y: float, x: float) -> float:
    """``atan2`` with numpy's kernel (the array path's), on floats."""
    return float(np.arctan2(y, x))


def _solution_of(flat: np.ndarray | list[float]) -> UpfgSolution:
    """A stored ``(m, SOLUTION_FIELDS)`` block as a solution of arrays (a list: of floats)."""
    if isinstance(flat, list):
        return solution_from_fields(flat)
    return solution_from_fields([flat[:, j] for j in range(SOLUTION_FIELDS)])


class UpfgGuidance:
    """UPFG as a policy on ``AscentEnv`` observations (see the module docstring).

    Parameters
    ----------
    task : AscentTask or an ascent env
        The task it flies: codec, scenario (nominal engine, target, body), control interval
        and pitch limit.
    batched : bool
        Take ``(N, 8)`` observations instead of one ``(8,)``. Rows are solved together as
        arrays (one due row as floats) with the same arithmetic, so a batch equals its rows
        flown alone bit for bit.
    terminal_s : float
        Stop updating once ``t_go`` falls below this; the terminal mode steers to cutoff.
    update_interval_s : float
        Guidance update period on the policy's own clock.
    passes : int
        Predictor-corrector passes allowed per update after the cold start.
    relaxation : float
        Each row's first corrector relaxation, in (0, 1]; it adapts from there.
    terminal_mode : str
        Below ``terminal_s``: ``"velocity"`` (feedback on the velocity to be gained) or
        ``"freeze"`` (the last linear tangent law flies to cutoff); see the module docstring.
    """

    def __init__(
        self,
        task: Any,
        *,
        batched: bool = False,
        terminal_s: float = TERMINAL_S,
        update_interval_s: float = UPDATE_INTERVAL_S,
        passes: int = UPDATE_PASSES,
        relaxation: float = RELAXATION,
        terminal_mode: str = "velocity",
    ) -> None:
        for name, value in (("terminal_s", terminal_s), ("update_interval_s", update_interval_s)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name} = {value!r} must be a number")
        if not 0.0 <= terminal_s < math.inf:
            raise ValueError(f"terminal_s = {terminal_s!r} must be finite and >= 0")
        if not 0.0 < update_interval_s < math.inf:
            raise ValueError(f"update_interval_s = {update_interval_s!r} must be finite and > 0")
        if isinstance(passes, bool) or not isinstance(passes, numbers.Integral) or passes < 1:
            raise ValueError(f"passes = {passes!r} must be an integer >= 1")
        if isinstance(relaxation, bool) or not isinstance(relaxation, numbers.Real):
            raise ValueError(f"relaxation = {relaxation!r} must be a number")
        if not 0.0 < relaxation <= 1.0:
            raise ValueError(f"relaxation = {relaxation!r} must be in (0, 1]")
        if terminal_mode not in TERMINAL_MODES:
            raise ValueError(f"terminal_mode = {terminal_mode!r} must be one of {TERMINAL_MODES}")
        task = task_of(task)
        self.batched = batched
        self.codec = task.codec
        sc = task.scenario
        self.control_interval_s = float(task.control_interval_s)
        self.pitch_limit_rad = float(task.config.pitch_limit_rad)
        #: The 3-D task (``Ascent3DEnv``): its codec reads the target plane; the action is
        #: (pitch, yaw) and the frame has the target plane's normal along +z.
        self.spatial = hasattr(task.codec, "target_normal")
        self.yaw_limit_rad = float(getattr(task.config, "yaw_limit_rad", math.nan))
        self.exhaust_velocity = float(sc.vehicle.engine.exhaust_velocity_m_s)
        self.mu = float(sc.body.mu_m3_s2)
        self.target = UpfgTarget(
            float(sc.target.periapsis_radius_m(sc.body)),
            float(sc.target.periapsis_speed_m_s(sc.body)),
            _NORMAL,
        )
        self.terminal_s = float(terminal_s)
        self.update_interval_s = float(update_interval_s)
        self.passes = int(passes)
        self.relaxation = float(relaxation)
        self.terminal_mode = terminal_mode
        self._memory: _Memory | None = None
        #: Time spent inside the guidance equations (``upfg_update``), and how many times they
        #: ran (once per due row solved alone, once per batch of due rows): the solver's cost
        #: apart from the policy's decoding and memory, which the cost benchmark reports.
        self.solver_seconds = 0.0
        self.solver_calls = 0

    @property
    def target_radius(self) -> float:
        """Cutoff radius (m): the target's periapsis."""
        return self.target.radius_m

    @property
    def target_speed(self) -> float:
        """Cutoff speed (m/s), horizontal: the target's periapsis speed."""
        return self.target.speed_m_s

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the rows in ``mask`` (every row for None): they start a new episode."""
        if self._memory is None:
            check_mask(mask)
            return
        rows = rows_to_reset(mask, self._memory.calls.shape[0])
        if rows is None:
            self._memory = None
            return
        self._memory.reset_rows(np.asarray(rows), self.relaxation)

    def _counts(self, name: str) -> np.ndarray:
        if self._memory is None:
            return np.zeros(1, dtype=np.int64)
        return getattr(self._memory, name).copy()

    @property
    def time_to_go_s(self) -> np.ndarray:
        """``t_go`` per row as the last update found it (``inf`` before the first)."""
        if self._memory is None:
            return np.full(1, np.inf)
        return np.where(self._memory.solved, self._memory.solution[:, 12], np.inf)

    @property
    def update_count(self) -> np.ndarray:
        """Successful guidance updates per row since its reset."""
        return self._counts("updates")

    @property
    def cold_start_passes(self) -> np.ndarray:
        """Predictor-corrector passes the cold start took per row (0 before it)."""
        return self._counts("cold_passes")

    @property
    def update_passes_total(self) -> np.ndarray:
        """Passes of all in-flight updates (after the cold start) per row."""
        return self._counts("passes_total")

    @property
    def update_passes_max(self) -> np.ndarray:
        """Most passes one in-flight update took per row."""
        return self._counts("passes_max")

    @property
    def unconverged_updates(self) -> np.ndarray:
        """Updates per row that used every pass allowed without meeting both tolerances."""
        return self._counts("unconverged")

    def _update(
        self,
        mem: _Memory,
        rows: np.ndarray,
        r: np.ndarray,
        v: np.ndarray,
        t: np.ndarray,
        accel: np.ndarray,
    ) -> None:
        """Advance the due ``rows``' solutions; a degenerate row keeps its previous one.

        ``r``, ``v`` are ``(m, 3)``, ``t`` and ``accel`` ``(m,)``, for the rows in order. One
        row is solved as floats, several as arrays (the same arithmetic).
        """
        cold = ~mem.solved[rows]
        gravity = -self.mu * r / np.linalg.norm(r, axis=1, keepdims=True) ** 3
        # Warm start: the previous solution less the thrust velocity sensed since (the
        # velocity change less the trapezoidal mean gravity).
        dt = (t - mem.time_of_update[rows])[:, None]
        sensed = v - mem.velocity[rows] - 0.5 * (gravity + mem.gravity[rows]) * dt
        warm = mem.solution[rows].copy()
        warm[:, 0:3] -= sensed
        fine = np.isfinite(accel) & (accel > 0.0)
        limit = np.where(cold, COLD_START_PASSES, self.passes)
        if rows.size == 1:
            i = 0
            if not fine[0]:
                return
            vr = (float(r[i, 0]), float(r[i, 1]), float(r[i, 2]))
            vv = (float(v[i, 0]), float(v[i, 1]), float(v[i, 2]))
            a = float(accel[i])
            if cold[i]:
                start = cold_start(vr, vv, a, self.exhaust_velocity, self.target, self.mu, FLOAT)
            else:
                # Python floats, not numpy scalars: the float path is ~10x cheaper on them.
                start = _solution_of(warm[i].tolist())
            t0 = time.perf_counter()
            out = upfg_update(
                start,
                float(mem.relaxation[rows[i]]),
                vr,
                vv,
                float(t[i]),
                a,
                self.exhaust_velocity,
                self.target,
                self.mu,
                int(limit[i]),
                FLOAT,
            )
            self.solver_seconds += time.perf_counter() - t0
            self.solver_calls += 1
            ok = np.array([bool(out.ok)])
            flat = np.array([solution_fields(out.solution)], dtype=float)
            relaxation = np.array([out.relaxation], dtype=float)
            used = np.array([out.passes], dtype=np.int64)
            converged = np.array([bool(out.converged)])
        else:
            with np.errstate(all="ignore"):
                vr = (r[:, 0], r[:, 1], r[:, 2])
                vv = (v[:, 0], v[:, 1], v[:, 2])
                safe = np.where(fine, accel, 1.0)
                fresh = cold_start(vr, vv, safe, self.exhaust_velocity, self.target, self.mu, ARRAY)
                start = np.where(cold[:, None], np.stack(solution_fields(fresh), axis=1), warm)
                t0 = time.perf_counter()
                out = upfg_update(
                    _solution_of(start),
                    mem.relaxation[rows],
                    vr,
                    vv,
                    t,
                    safe,
                    self.exhaust_velocity,
                    self.target,
                    self.mu,
                    limit,
                    ARRAY,
                )
                self.solver_seconds += time.perf_counter() - t0
                self.solver_calls += 1
            ok = np.asarray(out.ok) & fine
            flat = np.stack(
                [np.asarray(x, dtype=float) for x in solution_fields(out.solution)], axis=1
            )
            relaxation = np.asarray(out.relaxation, dtype=float)
            used = np.asarray(out.passes, dtype=np.int64)
            converged = np.asarray(out.converged, dtype=bool)
        if rows.size == 1:  # plain indexing: a third of the masked form's cost on one row
            if not ok[0]:
                return
            j = int(rows[0])
            mem.solution[j] = flat[0]
            mem.relaxation[j] = relaxation[0]
            mem.solved[j] = True
            mem.velocity[j] = v[0]
            mem.gravity[j] = gravity[0]
            mem.time_of_update[j] = t[0]
            mem.updates[j] += 1
            if cold[0]:
                mem.cold_passes[j] = used[0]
            else:
                mem.passes_total[j] += used[0]
                mem.passes_max[j] = max(mem.passes_max[j], used[0])
            mem.unconverged[j] += not converged[0]
            mem.terminal[j] |= flat[0, 12] < self.terminal_s
            return
        good = rows[ok]
        if good.size == 0:
            return
        cold_ok = cold[ok]
        mem.solution[good] = flat[ok]
        mem.relaxation[good] = relaxation[ok]
        mem.solved[good] = True
        mem.velocity[good] = v[ok]
        mem.gravity[good] = gravity[ok]
        mem.time_of_update[good] = t[ok]
        mem.updates[good] += 1
        used_ok = used[ok]
        mem.cold_passes[good] = np.where(cold_ok, used_ok, mem.cold_passes[good])
        mem.passes_total[good] += np.where(cold_ok, 0, used_ok)
        mem.passes_max[good] = np.maximum(mem.passes_max[good], np.where(cold_ok, 0, used_ok))
        mem.unconverged[good] += ~converged[ok]
        mem.terminal[good] |= flat[ok, 12] < self.terminal_s

    def pitch(self, observation: np.ndarray) -> np.ndarray:
        """Pitch commands (rad) above the local horizontal for observations ``(N, 8)``.

        On the 3-D task, :meth:`attitude` gives the yaw as well.
        """
        if self.spatial:
            return self.attitude(observation)[0]
        obs = np.atleast_2d(observation)
        phys = self.codec.decode(obs)
        n = obs.shape[0]
        mem = self._memory
        if mem is None or mem.calls.shape[0] != n:
            mem = self._memory = _Memory.fresh(n, self.relaxation)
        if n == 1:
            return np.array([self._pitch_one(mem, phys)])
        dt = self.control_interval_s
        radius = np.asarray(phys.radius_m, dtype=float)
        v_r = np.asarray(phys.radial_speed_m_s, dtype=float)
        v_h = np.asarray(phys.horizontal_speed_m_s, dtype=float)
        accel = np.asarray(phys.thrust_acceleration_m_s2, dtype=float)
        owned = mem.calls * dt
        with np.errstate(all="ignore"):
            rate = np.where(radius > 0.0, v_h / radius, np.nan)
        # A degenerate observation must not poison the downrange integral.
        rate = np.where(np.isfinite(rate), rate, mem.rate)
        mem.downrange = np.where(mem.calls == 0, 0.0, mem.downrange + 0.5 * (rate + mem.rate) * dt)
        mem.rate = rate
        phi = mem.downrange
        finite = (
            np.isfinite(radius)
            & np.isfinite(v_r)
            & np.isfinite(v_h)
            & np.isfinite(phi)
            & (radius > 0.0)
        )
        due = finite & ~mem.terminal & (owned >= mem.next_update - _CLOCK_SLACK_S)
        if np.any(due):
            rows = np.flatnonzero(due)
            c, s = np.cos(phi[rows]), np.sin(phi[rows])
            zero = np.zeros(rows.size)
            r = np.stack([radius[rows] * c, radius[rows] * s, zero], axis=1)
            v = np.stack(
                [v_r[rows] * c - v_h[rows] * s, v_r[rows] * s + v_h[rows] * c, zero], axis=1
            )
            self._update(mem, rows, r, v, owned[rows], accel[rows])
            ticks = np.floor((owned[rows] + _CLOCK_SLACK_S) / self.update_interval_s) + 1.0
            mem.next_update[rows] = ticks * self.update_interval_s
        mem.calls += 1
        steer = finite & mem.solved
        terminal = mem.terminal if self.terminal_mode == "velocity" else np.zeros(n, dtype=bool)
        with np.errstate(all="ignore"):
            # Each law only where it steers (elementwise: the same numbers as evaluating both).
            if terminal.all():
                law = self._terminal_pitch(mem, radius, v_r, v_h, accel)
            elif not terminal.any():
                law = self._law_pitch(mem, owned, phi, rate)
            else:
                law = np.where(
                    terminal,
                    self._terminal_pitch(mem, radius, v_r, v_h, accel),
                    self._law_pitch(mem, owned, phi, rate),
                )
        use = steer & np.isfinite(law)
        mem.pitch = np.where(use, law, mem.pitch)
        return mem.pitch.copy()

    def _pitch_one(self, mem: _Memory, phys: Any) -> float:
        """:meth:`pitch` for one row, on floats: the same operations, numpy's kernels.

        A one-row call spends most of its time in numpy's per-call overhead on 1-element
        arrays; this is the array path's arithmetic step for step on Python floats (the
        transcendental functions are numpy's, :mod:`~ascent_gym.baselines.arithmetic`), so a
        single env and a row of a batch command the same pitch to the last bit (tested).
        """
        xp = FLOAT
        dt = self.control_interval_s
        radius = float(phys.radius_m[0])
        v_r = float(phys.radial_speed_m_s[0])
        v_h = float(phys.horizontal_speed_m_s[0])
        accel = float(phys.thrust_acceleration_m_s2[0])
        calls = int(mem.calls[0])
        owned = calls * dt
        previous = float(mem.rate[0])
        rate = v_h / radius if radius > 0.0 else math.nan
        if not math.isfinite(rate):
            rate = previous
        phi = 0.0 if calls == 0 else float(mem.downrange[0]) + 0.5 * (rate + previous) * dt
        mem.downrange[0] = phi
        mem.rate[0] = rate
        finite = all(math.isfinite(x) for x in (radius, v_r, v_h, phi)) and radius > 0.0
        if finite and not mem.terminal[0] and owned >= float(mem.next_update[0]) - _CLOCK_SLACK_S:
            c, s = xp.cos(phi), xp.sin(phi)
            r = np.array([[radius * c, radius * s, 0.0]])
            v = np.array([[v_r * c - v_h * s, v_r * s + v_h * c, 0.0]])
            self._update(
                mem, np.zeros(1, dtype=np.int64), r, v, np.array([owned]), np.array([accel])
            )
            ticks = math.floor((owned + _CLOCK_SLACK_S) / self.update_interval_s) + 1.0
            mem.next_update[0] = ticks * self.update_interval_s
        mem.calls[0] = calls + 1
        if not (finite and mem.solved[0]):
            return float(mem.pitch[0])
        with np.errstate(all="ignore"):
            if mem.terminal[0] and self.terminal_mode == "velocity":
                dvh = self.target.speed_m_s - v_h
                net = self.mu / radius**2 - v_h * v_h / radius
                live = accel > 0.0 and math.isfinite(accel) and dvh > 0.0
                if not live:
                    return float(mem.pitch[0])
                tau = self.exhaust_velocity / accel
                t_go = tau * (1.0 - xp.exp(-dvh / self.exhaust_velocity))
                mid = 0.5 * self.control_interval_s
                law = _atan2(-v_r + net * max(t_go - mid, 0.0), dvh)
            else:
                sol = _solution_of(mem.solution[0].tolist())
                i_f = thrust_direction(sol, owned + 0.5 * dt, xp)
                phi_mid = phi + rate * 0.5 * dt
                c, s = xp.cos(phi_mid), xp.sin(phi_mid)
                law = _atan2(i_f[0] * c + i_f[1] * s, -i_f[0] * s + i_f[1] * c)
        if math.isfinite(law):
            mem.pitch[0] = law
        return float(mem.pitch[0])

    def _law_pitch(
        self, mem: _Memory, owned: np.ndarray, phi: np.ndarray, rate: np.ndarray
    ) -> np.ndarray:
        """The linear tangent law at the interval's mid-point, as a pitch there."""
        dt = self.control_interval_s
        sol = _solution_of(mem.solution)
        i_f = thrust_direction(sol, owned + 0.5 * dt, ARRAY)
        phi_mid = phi + rate * 0.5 * dt
        c, s = np.cos(phi_mid), np.sin(phi_mid)
        up = i_f[0] * c + i_f[1] * s
        along = -i_f[0] * s + i_f[1] * c
        return np.arctan2(up, along)

    def _terminal_pitch(
        self,
        mem: _Memory,
        radius: np.ndarray,
        v_r: np.ndarray,
        v_h: np.ndarray,
        accel: np.ndarray,
    ) -> np.ndarray:
        """Terminal steering on the velocity still to be gained (``terminal_mode="velocity"``).

        The remaining horizontal speed, and the radial speed that cancels ``v_r`` and the net
        downward acceleration ``mu/r^2 - v_h^2/r`` over the remaining ``t_go`` (from the rocket
        equation), evaluated at the interval's mid-point: a feedback law that corrects a
        pointing error the frozen law would carry to cutoff. NaN (the last pitch is held) where
        no speed is left to gain or no thrust is sensed.
        """
        dvh = self.target.speed_m_s - v_h
        net = self.mu / radius**2 - v_h * v_h / radius
        live = (accel > 0.0) & np.isfinite(accel) & (dvh > 0.0)
        tau = self.exhaust_velocity / np.where(live, accel, 1.0)
        t_go = tau * (1.0 - np.exp(-dvh / self.exhaust_velocity))
        mid = 0.5 * self.control_interval_s
        pitch = np.arctan2(-v_r + net * np.maximum(t_go - mid, 0.0), dvh)
        return np.where(live, pitch, np.nan)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Action(s) in [-1, 1] for the observation(s): pitch, and on the 3-D task yaw."""
        if self.spatial:
            pitch, yaw = self.attitude(observation)
            return attitude_action(
                pitch, yaw, self.pitch_limit_rad, self.yaw_limit_rad, self.batched
            )
        pitch = self.pitch(observation)
        action = np.clip(pitch / self.pitch_limit_rad, -1.0, 1.0).astype(np.float32)
        return action.reshape(-1, 1) if self.batched else action.reshape(1)

    # ---- the 3-D task ------------------------------------------------------------------------
    def attitude(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pitch and yaw commands (rad) for 3-D observations ``(N, 11)``.

        Navigation in the frame of the target plane (its normal along +z): the policy
        integrates the in-plane angle ``phi`` of the position; with ``z = r . n_T`` and ``v_z =
        v . n_T`` from the observation, ``r = (rho cos phi, rho sin phi, z)``, ``rho =
        sqrt(r^2 - z^2)``, and the velocity is ``v_r r_hat + a t_hat + b c_hat`` with ``t_hat =
        unit(n_T x r_hat)`` (horizontal, in the target plane), ``c_hat = r_hat x t_hat``, ``b``
        from ``v . n_T = v_z`` and ``a = sqrt(v_h^2 - b^2)``; ``phi_dot = a / rho``. The thrust
        direction ``i_F`` of the linear tangent law is then pitch above the local horizontal and
        yaw out of the current orbit plane (towards ``h = r x v``), the env's attitude.
        """
        obs = np.atleast_2d(observation)
        phys = self.codec.decode(obs)
        n = obs.shape[0]
        mem = self._memory
        if mem is None or mem.calls.shape[0] != n:
            mem = self._memory = _Memory.fresh(n, self.relaxation)
        dt = self.control_interval_s
        radius = np.asarray(phys["radius_m"], dtype=float)
        v_r = np.asarray(phys["radial_speed_m_s"], dtype=float)
        v_h = np.asarray(phys["horizontal_speed_m_s"], dtype=float)
        accel = np.asarray(phys["thrust_acceleration_m_s2"], dtype=float)
        z = np.asarray(phys["out_of_plane_m"], dtype=float)
        v_z = np.asarray(phys["out_of_plane_speed_m_s"], dtype=float)
        owned = mem.calls * dt
        with np.errstate(all="ignore"):
            rho = np.sqrt(np.maximum(radius * radius - z * z, 0.0))
            b = (v_z - v_r * z / radius) * radius / rho
            a = np.sqrt(np.maximum(v_h * v_h - b * b, 0.0))
            rate = np.where(rho > 0.0, a / rho, np.nan)
        rate = np.where(np.isfinite(rate), rate, mem.rate)
        mem.downrange = np.where(mem.calls == 0, 0.0, mem.downrange + 0.5 * (rate + mem.rate) * dt)
        mem.rate = rate
        phi = mem.downrange
        finite = (radius > 0.0) & (rho > 0.0)
        for x in (radius, v_r, v_h, z, v_z, phi, b):
            finite &= np.isfinite(x)
        r, v = self._spatial_state(radius, v_r, z, phi, rho, a, b)
        due = finite & ~mem.terminal & (owned >= mem.next_update - _CLOCK_SLACK_S)
        if np.any(due):
            rows = np.flatnonzero(due)
            self._update(mem, rows, r[rows], v[rows], owned[rows], accel[rows])
            ticks = np.floor((owned[rows] + _CLOCK_SLACK_S) / self.update_interval_s) + 1.0
            mem.next_update[rows] = ticks * self.update_interval_s
        mem.calls += 1
        steer = finite & mem.solved
        with np.errstate(all="ignore"):
            # The frame at the interval's mid-point: the position advanced by half a step.
            r_mid = r + 0.5 * dt * v
            r_hat = r_mid / np.linalg.norm(r_mid, axis=1, keepdims=True)
            h = np.cross(r, v)
            h_hat = h / np.linalg.norm(h, axis=1, keepdims=True)
            along = np.cross(h_hat, r_hat)
            if self.terminal_mode == "velocity" and np.any(mem.terminal):
                wanted = self._terminal_gain_3d(radius, v_r, v_h, accel, r, v, phi, z, a, b)
            else:
                wanted = np.full((n, 3), np.nan)
            sol = _solution_of(mem.solution)
            law = np.stack(thrust_direction(sol, owned + 0.5 * dt, ARRAY), axis=1)
            use_terminal = mem.terminal & (self.terminal_mode == "velocity")
            direction = np.where(use_terminal[:, None], wanted, law)
            up = np.sum(direction * r_hat, axis=1)
            fore = np.sum(direction * along, axis=1)
            side = np.sum(direction * h_hat, axis=1)
            pitch = np.arctan2(up, np.hypot(fore, side))
            yaw = np.arctan2(side, fore)
        use = steer & np.isfinite(pitch) & np.isfinite(yaw)
        mem.pitch = np.where(use, pitch, mem.pitch)
        mem.yaw = np.where(use, yaw, mem.yaw)
        return mem.pitch.copy(), mem.yaw.copy()

    @staticmethod
    def _spatial_state(
        radius: np.ndarray,
        v_r: np.ndarray,
        z: np.ndarray,
        phi: np.ndarray,
        rho: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity rows ``(N, 3)`` in the target plane's frame (see attitude)."""
        c, s = np.cos(phi), np.sin(phi)
        with np.errstate(all="ignore"):
            r = np.stack([rho * c, rho * s, z], axis=1)
            r_hat = r / radius[:, None]
            t_hat = np.stack([-s, c, np.zeros_like(c)], axis=1)
            c_hat = np.stack([-z * c / radius, -z * s / radius, rho / radius], axis=1)
            v = v_r[:, None] * r_hat + a[:, None] * t_hat + b[:, None] * c_hat
        return r, v

    def _terminal_gain_3d(
        self,
        radius: np.ndarray,
        v_r: np.ndarray,
        v_h: np.ndarray,
        accel: np.ndarray,
        r: np.ndarray,
        v: np.ndarray,
        phi: np.ndarray,
        z: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
    ) -> np.ndarray:
        """The velocity still to be gained, as a direction (the 3-D terminal law).

        As the planar terminal law: radially, cancel ``v_r`` and the net downward acceleration
        over the remaining ``t_go``; horizontally, reach ``v_T`` along the target plane's
        horizontal ``t_hat`` and cancel the crosswise speed ``b`` (which carries ``v_z``).
        NaN rows (held) where no speed is left to gain or no thrust is sensed.
        """
        c, s = np.cos(phi), np.sin(phi)
        r_hat = r / radius[:, None]
        t_hat = np.stack([-s, c, np.zeros_like(c)], axis=1)
        rho = np.sqrt(np.maximum(radius * radius - z * z, 0.0))
        c_hat = np.stack([-z * c / radius, -z * s / radius, rho / radius], axis=1)
        gain_t = self.target.speed_m_s - a
        gain_h = np.hypot(gain_t, b)
        net = self.mu / radius**2 - v_h * v_h / radius
        live = (accel > 0.0) & np.isfinite(accel) & (gain_t > 0.0)
        tau = self.exhaust_velocity / np.where(live, accel, 1.0)
        t_go = tau * (1.0 - np.exp(-gain_h / self.exhaust_velocity))
        mid = 0.5 * self.control_interval_s
        up = -v_r + net * np.maximum(t_go - mid, 0.0)
        wanted = up[:, None] * r_hat + gain_t[:, None] * t_hat - b[:, None] * c_hat
        return np.where(live[:, None], wanted, np.nan)
