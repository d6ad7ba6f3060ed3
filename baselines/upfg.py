"""Unified Powered Flight Guidance (UPFG, the Shuttle's PEG) for a single constant-thrust burn.

The guidance of Brand, Brown and Higgins (1973), "Space Shuttle GN&C Equation Document", and
Jaggers (1977), reduced to one stage: the thrust direction follows the linear tangent law
``i_F(t) = unit(lambda + lambda_dot (t - t_lambda))``, and a predictor-corrector finds the
velocity to be gained ``v_go`` that puts the vehicle at the target radius with the target speed
and zero flight-path angle (insertion at periapsis, the environment's cutoff rule). Each update:

* thrust integrals from the rocket equation with ``tau = v_e / a_T`` (``a_T`` the sensed thrust
  acceleration, ``v_e`` the nominal exhaust velocity): ``L = |v_go|``,
  ``t_go = tau (1 - exp(-L / v_e))``, ``J = L tau - v_e t_go``, ``S = -J + L t_go``,
  ``Q = S tau - v_e t_go^2 / 2``, ``P = Q tau - v_e t_go^3 / 6``, ``H = J t_go - Q``;
* ``lambda = unit(v_go)``, ``r_go`` from the target position less the coast and gravity terms
  plus ``r_bias``, its free downrange component chosen so that ``lambda . r_go = S``;
  ``lambda_dot = (r_go - S lambda) / (Q - S J / L)``, ``t_lambda = t + J / L``;
* the thrust-only velocity and position gains ``v_thrust``, ``r_thrust`` of the turning law
  (second order in the turning angle), ``r_bias = r_go - r_thrust``;
* gravity over the burn by a conic extrapolation: the coast of the substitute state
  ``r - r_thrust/10 - v_thrust t_go/30``, ``v + 1.2 r_thrust/t_go - v_thrust/10`` for ``t_go``
  (:func:`~ascent_gym.envs.physics.orbits.kepler_propagate`) gives ``v_grav``, ``r_grav``;
* the predicted cutoff state sets the target direction (its projection into the orbit plane,
  at the target radius) and the target velocity; ``v_go -= k v_miss``.

The corrector is relaxed (``k`` = :data:`RELAXATION`, 0.5; the textbook ``k = 1`` is
``relaxation=1.0``): on a long burn the target point moves downrange with ``t_go``, which turns
the target velocity, and the undamped iteration falls into a period-2 oscillation (on
centaur-leo185, a 785 s burn over ~40 deg of arc, ``t_go`` alternates between 731 s and 785 s
at the cold start and never settles); halving the step makes it contract. The passes repeat
until ``t_go`` changes by less than :data:`TGO_TOLERANCE_S` *and* ``v_go`` turns by less than
:data:`DIRECTION_TOLERANCE_RAD`: on a low thrust-to-weight stage ``t_go`` barely depends on the
direction, so a ``t_go`` test alone stops with the steering unconverged. The first call (cold
start, ``v_go`` = target velocity minus the current one, gravity the current field over the
first estimate of ``t_go``) iterates up to :data:`COLD_START_PASSES` passes, later updates up
to ``passes`` (default 10) from the previous solution less the thrust velocity sensed since (the
velocity change less the mean of the gravity at both ends).

The vectors are 3-D so that a 3-D environment can reuse the arithmetic; on the planar
``AscentEnv`` the frame is inertial, fixed at ignition, with the orbit in its x-y plane: the
position direction is ``(cos phi, sin phi, 0)`` where ``phi`` is the downrange angle the policy
integrates itself (``v_h / r``, trapezoidal, as
:class:`~ascent_gym.baselines.open_loop.OpenLoopPolicy` does). The pitch above the local
horizontal is the angle of ``i_F`` from the local horizontal at the interval's mid-point (the
action is held over the interval).

The guidance updates at 1 Hz on the policy's own clock (calls times the control interval, as
:class:`~ascent_gym.baselines.mass_law.MassLawGuidance`); between updates it commands from the
last linear tangent law. Once an update finds ``t_go`` below ``terminal_s`` (default 6 s) the
predictor-corrector stops: as ``t_go -> 0`` it divides by ``t_go`` (``1.2 r_thrust / t_go``)
and by ``Q - S J/L ~ t_go^3``, so the last seconds' updates amplify small state errors into
attitude swings (frozen at 2 s, falcon9-leo200 misses by 130 m and centaur-leo185 by 900 m;
4 s to 8 s give under 21 m on every ascent preset, 6 s under 6 m). What steers after that is
``terminal_mode``:

* ``"freeze"``: the last linear tangent law flies open loop to cutoff. Nominally accurate, but
  the episode's pitch pointing error is then uncorrected for 6 s: dispersed falcon9-leo200
  (a circular target, where the flight-path angle at cutoff moves both heights) misses by a
  insertion error median 81 m, p95 227 m (200 episodes).
* ``"velocity"`` (default): every call, the pitch is the direction of the velocity still to be
  gained in the local frame, ``atan2(-v_r + (mu/r^2 - v_h^2/r) t_go, v_T - v_h)`` (radial speed
  zero and horizontal speed ``v_T`` at cutoff; the position is no longer steered, which over
  the last 6 s costs metres). Feedback on ``v_r`` cancels the pointing error: dispersed
  falcon9-leo200 insertion error median 10 m, p95 31 m (200 episodes; mass-law 144 m, 357 m).

Fallback: an update whose numbers are degenerate (``a_T <= 0``, ``t_go <= 0``, a failed
conic, anything nonfinite) is discarded and the previous law keeps steering; a nonfinite
observation or command holds the last pitch (zero before the first update), so an episode sees
no NaN and no exception.

Approximations: one stage of constant thrust and nominal exhaust velocity (the thrust is the
sensed acceleration times the mass, so ``tau = m v_e / F = v_e / a_T`` needs no mass), no
throttling, no coast, no yaw steering (the target plane is the orbit plane); the downrange
angle is the policy's integral, not a navigated position; the sensed thrust velocity between
updates is the velocity change less the trapezoidal mean gravity (only the first guess of the
next update depends on it).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ascent_gym.baselines.policy import check_mask, rows_to_reset, task_of
from ascent_gym.envs.physics.orbits import kepler_propagate

#: Guidance update period on the policy's own clock (as the mass-law's inner loop).
UPDATE_INTERVAL_S = 1.0
#: Below this t_go the updates stop and the last linear tangent law flies to cutoff.
TERMINAL_S = 6.0
#: The velocity terminal mode holds its last pitch below this t_go (0: it steers to cutoff; a
#: hold of 0.3 s, 0.6 s, 2 s raises the dispersed falcon9-leo200 median from 9 m to 14, 20,
#: 189 m, because the held pitch carries the episode's pointing error to cutoff).
TERMINAL_HOLD_S = 0.0
#: Terminal phases: the last linear tangent law frozen, or velocity feedback (the default).
TERMINAL_MODES = ("velocity", "freeze")
#: Convergence: t_go change and v_go direction change between passes.
TGO_TOLERANCE_S = 1e-2
DIRECTION_TOLERANCE_RAD = 1e-5
#: Passes allowed at the cold start (first call) and at each later update.
COLD_START_PASSES = 40
UPDATE_PASSES = 10
#: Fraction of the velocity miss removed per pass (1: the textbook corrector).
RELAXATION = 0.5
_CLOCK_SLACK_S = 1e-9
_NORMAL = np.array([0.0, 0.0, 1.0])  # orbit-plane normal of the planar env's frame


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0.0 else v


@dataclass
class UpfgState:
    """The guidance solution carried between updates (inertial frame, SI units)."""

    v_go: np.ndarray
    r_grav: np.ndarray
    r_bias: np.ndarray
    r_d: np.ndarray
    t_go: float
    lam: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lam_dot: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t_lambda: float = 0.0


def upfg_pass(
    state: UpfgState,
    r: np.ndarray,
    v: np.ndarray,
    t: float,
    thrust_acceleration: float,
    exhaust_velocity: float,
    target_radius: float,
    target_speed: float,
    normal: np.ndarray,
    mu: float,
    relaxation: float = 1.0,
) -> UpfgState:
    """One predictor-corrector pass from the current state ``r, v`` at time ``t``.

    ``normal`` is the unit normal of the target plane (along the angular momentum). Returns the
    new solution; raises ``FloatingPointError`` on degenerate numbers (the caller holds).
    """
    ve = exhaust_velocity
    tau = ve / thrust_acceleration
    v_go = state.v_go
    big_l = float(np.linalg.norm(v_go))
    t_go = tau * (1.0 - math.exp(-big_l / ve))
    if not (t_go > 0.0 and math.isfinite(t_go) and big_l > 0.0):
        raise FloatingPointError("degenerate time to go")
    big_j = big_l * tau - ve * t_go
    big_s = -big_j + t_go * big_l
    big_q = big_s * tau - 0.5 * ve * t_go**2
    big_p = big_q * tau - ve * t_go**3 / 6.0
    big_h = big_j * t_go - big_q
    lam = v_go / big_l
    iy = -normal
    # Position to go: the downrange component is free, set so that lambda . r_go = S.
    r_go = state.r_d - (r + v * t_go + state.r_grav)
    iz = _unit(np.cross(state.r_d, iy))
    r_go_xy = r_go - float(np.dot(iz, r_go)) * iz
    lam_iz = float(np.dot(lam, iz))
    if abs(lam_iz) < 1e-9:
        raise FloatingPointError("thrust direction normal to the free direction")
    r_go_z = (big_s - float(np.dot(lam, r_go_xy))) / lam_iz
    r_go = r_go_xy + r_go_z * iz + state.r_bias
    denominator = big_q - big_s * big_j / big_l
    lam_dot = (r_go - big_s * lam) / denominator
    t_lambda = t + big_j / big_l
    # Thrust-only gains of the turning law, to second order in the turning angle.
    i_f = _unit(lam - lam_dot * (big_j / big_l))
    phi = math.acos(min(1.0, max(-1.0, float(np.dot(i_f, lam)))))
    phi_dot = -phi * big_l / big_j
    turn = _unit(lam_dot)
    v_thrust = (
        big_l - 0.5 * big_l * phi**2 - big_j * phi * phi_dot - 0.5 * big_h * phi_dot**2
    ) * lam
    v_thrust = v_thrust - (big_l * phi + big_j * phi_dot) * turn
    r_thrust = (
        big_s - 0.5 * big_s * phi**2 - big_q * phi * phi_dot - 0.5 * big_p * phi_dot**2
    ) * lam
    r_thrust = r_thrust - (big_s * phi + big_q * phi_dot) * turn
    r_bias = r_go - r_thrust
    # Gravity over the burn: conic coast of the substitute state.
    rc1 = r - 0.1 * r_thrust - (t_go / 30.0) * v_thrust
    vc1 = v + 1.2 * r_thrust / t_go - 0.1 * v_thrust
    rc2, vc2 = kepler_propagate(rc1, vc1, t_go, mu)
    v_grav = vc2 - vc1
    r_grav = rc2 - rc1 - vc1 * t_go
    # Predicted cutoff state; target at the target radius in the plane, zero flight-path angle.
    r_p = r + v * t_go + r_grav + r_thrust
    r_p = r_p - float(np.dot(r_p, iy)) * iy
    ix = _unit(r_p)
    r_d = target_radius * ix
    v_d = target_speed * np.cross(ix, iy)
    v_p = v + v_thrust + v_grav
    v_go = v_go - relaxation * (v_p - v_d)
    new = UpfgState(v_go, r_grav, r_bias, r_d, t_go, lam, lam_dot, t_lambda)
    for x in (v_go, r_grav, r_bias, r_d, lam, lam_dot):
        if not np.all(np.isfinite(x)):
            raise FloatingPointError("nonfinite guidance solution")
    if not math.isfinite(t_lambda):
        raise FloatingPointError("nonfinite guidance solution")
    return new


def cold_start(
    r: np.ndarray, v: np.ndarray, target_radius: float, target_speed: float, normal: np.ndarray
) -> UpfgState:
    """The first guess: the target straight ahead along the current downrange direction."""
    ix = _unit(r)
    r_d = target_radius * ix
    v_d = target_speed * np.cross(ix, -normal)
    v_go = v_d - v
    return UpfgState(v_go, np.zeros(3), np.zeros(3), r_d, 0.0)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b)) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-300)
    return math.acos(min(1.0, max(-1.0, c)))


@dataclass
class _Row:
    """One row's memory: its clock, downrange integral, last state and guidance solution."""

    calls: int = 0
    next_update: float = 0.0
    downrange: float = 0.0
    rate: float = 0.0
    time: float = 0.0
    solution: UpfgState | None = None
    velocity: np.ndarray | None = None
    gravity: np.ndarray | None = None
    time_of_update: float = 0.0
    terminal: bool = False
    pitch: float = 0.0
    updates: int = 0
    cold_passes: int = 0
    passes_total: int = 0
    passes_max: int = 0
    unconverged: int = 0


class UpfgGuidance:
    """UPFG as a policy on ``AscentEnv`` observations (see the module docstring).

    Parameters
    ----------
    task : AscentTask or an ascent env
        The task it flies: codec, scenario (nominal engine, target, body), control interval
        and pitch limit.
    batched : bool
        Take ``(N, 8)`` observations instead of one ``(8,)``; rows are guided one by one with
        the same arithmetic, so a batch equals its rows flown alone bit for bit.
    terminal_s : float
        Stop updating once ``t_go`` falls below this; the last law flies to cutoff.
    update_interval_s : float
        Guidance update period on the policy's own clock.
    passes : int
        Predictor-corrector passes allowed per update after the cold start.
    relaxation : float
        Fraction of the velocity miss removed per pass, in (0, 1].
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
        self.exhaust_velocity = float(sc.vehicle.engine.exhaust_velocity_m_s)
        self.mu = float(sc.body.mu_m3_s2)
        self.target_radius = float(sc.target.periapsis_radius_m(sc.body))
        self.target_speed = float(sc.target.periapsis_speed_m_s(sc.body))
        self.terminal_s = float(terminal_s)
        self.update_interval_s = float(update_interval_s)
        self.passes = int(passes)
        self.relaxation = float(relaxation)
        self.terminal_mode = terminal_mode
        self._rows: list[_Row] | None = None

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the rows in ``mask`` (every row for None): they start a new episode."""
        if self._rows is None:
            check_mask(mask)
            return
        rows = rows_to_reset(mask, len(self._rows))
        if rows is None:
            self._rows = None
            return
        for i in rows:
            self._rows[int(i)] = _Row()

    @property
    def time_to_go_s(self) -> np.ndarray:
        """``t_go`` per row as the last update found it (``inf`` before the first)."""
        if self._rows is None:
            return np.full(1, np.inf)
        return np.array([row.solution.t_go if row.solution else np.inf for row in self._rows])

    @property
    def update_count(self) -> np.ndarray:
        """Successful guidance updates per row since its reset."""
        if self._rows is None:
            return np.zeros(1, dtype=np.int64)
        return np.array([row.updates for row in self._rows], dtype=np.int64)

    def _counts(self, name: str) -> np.ndarray:
        if self._rows is None:
            return np.zeros(1, dtype=np.int64)
        return np.array([getattr(row, name) for row in self._rows], dtype=np.int64)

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

    def _update(self, row: _Row, r: np.ndarray, v: np.ndarray, t: float, accel: float) -> None:
        """Advance ``row.solution`` by a few passes; on degenerate numbers keep the old one."""
        try:
            if not (accel > 0.0 and math.isfinite(accel)):
                raise FloatingPointError("no sensed thrust")
            cold = row.solution is None
            if cold:
                sol = cold_start(r, v, self.target_radius, self.target_speed, _NORMAL)
            else:
                assert row.solution is not None
                sol = row.solution
                if row.velocity is not None and row.gravity is not None:
                    # Thrust velocity sensed since the last update: dv less the mean gravity.
                    gravity = -self.mu * r / float(np.linalg.norm(r)) ** 3
                    dt = t - row.time_of_update
                    sensed = v - row.velocity - 0.5 * (gravity + row.gravity) * dt
                    sol = UpfgState(
                        sol.v_go - sensed,
                        sol.r_grav,
                        sol.r_bias,
                        sol.r_d,
                        sol.t_go,
                        sol.lam,
                        sol.lam_dot,
                        sol.t_lambda,
                    )
            if cold:
                # The first pass's gravity: the current field held over the estimated burn.
                tau = self.exhaust_velocity / accel
                big_l = float(np.linalg.norm(sol.v_go))
                t_go = tau * (1.0 - math.exp(-big_l / self.exhaust_velocity))
                sol.r_grav = -0.5 * self.mu * r / float(np.linalg.norm(r)) ** 3 * t_go**2
            limit = COLD_START_PASSES if cold else self.passes
            done = False
            used = 0
            for k in range(limit):
                new = upfg_pass(
                    sol,
                    r,
                    v,
                    t,
                    accel,
                    self.exhaust_velocity,
                    self.target_radius,
                    self.target_speed,
                    _NORMAL,
                    self.mu,
                    self.relaxation,
                )
                done = (
                    k > 0
                    and abs(new.t_go - sol.t_go) < TGO_TOLERANCE_S
                    and _angle(new.v_go, sol.v_go) < DIRECTION_TOLERANCE_RAD
                )
                sol = new
                used = k + 1
                if done:
                    break
        except (FloatingPointError, ZeroDivisionError, ValueError, OverflowError, RuntimeError):
            return
        row.solution = sol
        row.velocity = v
        row.gravity = -self.mu * r / float(np.linalg.norm(r)) ** 3
        row.time_of_update = t
        row.updates += 1
        if cold:
            row.cold_passes = used
        else:
            row.passes_total += used
            row.passes_max = max(row.passes_max, used)
        if not done:
            row.unconverged += 1
        if sol.t_go < self.terminal_s:
            row.terminal = True

    def _terminal_velocity_pitch(
        self, row: _Row, radius: float, v_r: float, v_h: float, accel: float
    ) -> float:
        """Terminal steering on the velocity to be gained alone (``terminal_mode="velocity"``).

        The remaining horizontal speed and the radial speed that cancels ``v_r`` and the net
        downward acceleration ``mu/r^2 - v_h^2/r`` over the remaining ``t_go``: a feedback law
        that corrects a pointing error the frozen law would carry to cutoff. Held in the last
        :data:`TERMINAL_HOLD_S`, where the direction of a vanishing ``v_go`` is noise.
        """
        dvh = self.target_speed - v_h
        net = self.mu / radius**2 - v_h * v_h / radius
        if not (accel > 0.0 and math.isfinite(accel) and dvh > 0.0):
            return row.pitch
        tau = self.exhaust_velocity / accel
        t_go = tau * (1.0 - math.exp(-dvh / self.exhaust_velocity))
        if t_go < TERMINAL_HOLD_S:
            return row.pitch
        mid = 0.5 * self.control_interval_s
        pitch = math.atan2(-v_r + net * max(t_go - mid, 0.0), dvh)
        if math.isfinite(pitch):
            row.pitch = pitch
        return row.pitch

    def _row_pitch(self, row: _Row, radius: float, v_r: float, v_h: float, accel: float) -> float:
        dt = self.control_interval_s
        owned = row.calls * dt
        rate = v_h / radius if radius > 0.0 else math.nan
        if not math.isfinite(rate):
            rate = row.rate  # a degenerate observation must not poison the downrange integral
        if row.calls == 0:
            row.downrange = 0.0
        else:
            row.downrange += 0.5 * (rate + row.rate) * dt
        row.rate = rate
        phi = row.downrange
        ux = np.array([math.cos(phi), math.sin(phi), 0.0])
        uh = np.cross(_NORMAL, ux)
        finite = all(math.isfinite(x) for x in (radius, v_r, v_h, phi)) and radius > 0.0
        if finite and not row.terminal and owned >= row.next_update - _CLOCK_SLACK_S:
            self._update(row, radius * ux, v_r * ux + v_h * uh, owned, accel)
            ticks = math.floor((owned + _CLOCK_SLACK_S) / self.update_interval_s) + 1.0
            row.next_update = ticks * self.update_interval_s
        row.calls += 1
        sol = row.solution
        if sol is None or not finite:
            return row.pitch
        if row.terminal and self.terminal_mode == "velocity":
            return self._terminal_velocity_pitch(row, radius, v_r, v_h, accel)
        # The linear tangent law at the interval's mid-point, as a pitch there.
        mid = owned + 0.5 * dt
        i_f = sol.lam + sol.lam_dot * (mid - sol.t_lambda)
        phi_mid = phi + rate * 0.5 * dt
        ux_mid = np.array([math.cos(phi_mid), math.sin(phi_mid), 0.0])
        uh_mid = np.cross(_NORMAL, ux_mid)
        pitch = math.atan2(float(np.dot(i_f, ux_mid)), float(np.dot(i_f, uh_mid)))
        if math.isfinite(pitch):
            row.pitch = pitch
        return row.pitch

    def pitch(self, observation: np.ndarray) -> np.ndarray:
        """Pitch commands (rad) above the local horizontal for observations ``(N, 8)``."""
        obs = np.atleast_2d(observation)
        phys = self.codec.decode(obs)
        n = obs.shape[0]
        if self._rows is None or len(self._rows) != n:
            self._rows = [_Row() for _ in range(n)]
        out = np.empty(n)
        for i, row in enumerate(self._rows):
            out[i] = self._row_pitch(
                row,
                float(phys.radius_m[i]),
                float(phys.radial_speed_m_s[i]),
                float(phys.horizontal_speed_m_s[i]),
                float(phys.thrust_acceleration_m_s2[i]),
            )
        return out

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Action(s) in [-1, 1] for the observation(s)."""
        pitch = self.pitch(observation)
        action = np.clip(pitch / self.pitch_limit_rad, -1.0, 1.0).astype(np.float32)
        return action.reshape(-1, 1) if self.batched else action.reshape(1)
