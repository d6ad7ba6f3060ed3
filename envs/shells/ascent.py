"""``AscentEnv``: the Gymnasium shell over one :class:`~ascent_gym.envs.task.task.AscentTask`."""

from __future__ import annotations

import sys
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TimeLimit

from ascent_gym.envs.shells.render import FrameRenderer, speed
from ascent_gym.envs.shells.spaces import action_space, observation_space
from ascent_gym.envs.shells.task_views import TaskViews
from ascent_gym.envs.task.episode import step_limit_warning
from ascent_gym.envs.task.inputs import require_action_value, require_seed
from ascent_gym.envs.task.task import AscentTask, Episode


class AscentEnv(TaskViews, gym.Env):
    """Upper-stage powered ascent to a target orbit, steered by the thrust pitch.

    ## Description

    A rocket upper stage ignites after a coast from its staging state and must be steered from
    ignition to engine cutoff so that it is inserted into the target orbit (periapsis and
    apoapsis heights). The physics is exact point-mass powered flight over a spherical,
    non-rotating body without atmosphere, in the planar polar form
    (:mod:`ascent_gym.envs.physics.dynamics`): RK4 with sub-steps inside each control interval, the
    cutoff instant located inside the step. The scenario (vehicle, staging state, target,
    dispersions) is a preset such as ``"falcon9-leo200"`` (the default), a
    :class:`~ascent_gym.envs.task.scenarios.Scenario` or a scenario file.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the commanded thrust pitch above the local horizontal is
    ``action * pitch_limit_rad`` (default limit 90 deg, so -1 points straight down and +1
    straight up). It is held over the control interval. Finite actions outside [-1, 1] are
    clipped; a NaN or infinite action or one of another shape raises ``ValueError``, one that
    is not real numbers (complex, string, bool, object) ``TypeError`` (complex is never cut to
    its real part). ``reset(seed=...)`` takes Python or numpy integers. The actual thrust
    direction is the command plus the episode's pitch pointing error.

    ## Observation Space

    ``Box(-1e4, 1e4, (8,), float32)`` (bounds no reachable state exceeds; values are never
    clipped), dimensionless, encoded by
    :class:`~ascent_gym.envs.task.codec.ObservationCodec` (baselines decode through it):

    ===  ====================================================  ======  ===========================
    idx  quantity                                              unit    scale
    ===  ====================================================  ======  ===========================
    0    altitude above the target periapsis, r - r_p          m       / 100 km
    1    radial speed v_r                                      m/s     / 1 km/s
    2    horizontal speed relative to the target, v_h - v_p    m/s     / v_p (periapsis speed)
    3    propellant fraction remaining                         1       (m - m_dry) / m_prop
    4    sensed thrust acceleration                            m/s^2   / g0 (0 after cutoff)
    5    sensed / nominal thrust acceleration - 1              1       * 100 (percent)
    6    last commanded pitch                                  rad     / pitch limit
    7    time since ignition                                   s       / planned burn time
    ===  ====================================================  ======  ===========================

    With ``observation_noise = s`` each component gets independent Gaussian noise of standard
    deviation ``s`` (in these units) from the episode's generator.

    ## Rewards

    Paid once, at the end of the episode, as the weighted sum of three named terms
    (:mod:`ascent_gym.envs.task.reward`, revision 2); every other step pays 0:

    * ``insertion``, at cutoff only: ``max(0, 1 - log10(1 + err / 10 m) / 5)`` for the
      insertion error ``err`` (RMS of the periapsis and apoapsis height errors): 1 for a
      perfect insertion, 0.79 at 0.1 km, 0.60 at 1 km, 0 from 1000 km.
    * ``failure``, on propellant exhaustion or re-entry: ``-(1 - 0.5 * progress)``, graded by
      the specific orbital energy reached (``progress`` 1 on the target orbit's energy, 0 at
      rest on the surface or as far above the target), so -1 to -0.5; 0 at cutoff.
    * ``propellant``: minus the fraction of the propellant load used.

    Default weights ``insertion`` 1, ``failure`` 1, ``propellant`` 0.05 (``reward_weights=``,
    validated so that every failure scores below every cutoff). ``info["reward_terms"]`` holds
    the terms **unweighted**; the reward is ``sum(weight * term)``. An episode cut by the step
    limit (truncation) pays nothing and has no end-of-episode ``info``. Higher return means
    lower insertion error.

    ## Starting State

    ``reset(seed=...)`` draws, through the finite-burn targeter's Monte Carlo machinery
    (:func:`ascent_gym.envs.task.ignition.draw_episode_start`), a dispersed staging state
    coasted to the planned ignition time, a thrust magnitude error and pitch/yaw pointing errors;
    the same seed gives the same episode bit for bit. ``reset(options={"dispersions": False})`` (or
    ``dispersions=False`` at construction) gives the nominal start. Time 0 is ignition.

    ## Episode End

    Termination (``terminated=True``, ``info["termination"]``): ``"cutoff"`` when the cutoff
    rule is met (default: horizontal speed reaches the target's periapsis speed, the terminal
    rule of the mass-law ascent guidance document; also ``"energy"`` and
    ``"angular_momentum"``), located at the exact instant inside the step;
    ``"propellant_exhausted"``; ``"reentry"`` when the altitude falls below
    ``altitude_floor_m``. Truncation only from the registered ``max_episode_steps`` (1500
    control intervals, by ``gym.make``'s ``TimeLimit``), which at the default 1 s interval
    never cuts a burn; at shorter intervals it can (centaur-leo185 at 0.5 s is cut at 750 s,
    before its 751.6 s cutoff), and the first ``reset`` then warns and names the limit that
    lets every episode end by itself (``gym.make(..., max_episode_steps=N)``), as the vector
    env does at construction. Stepping a finished episode raises ``RuntimeError``.

    ``info`` (SI, unit in the key; public API). Every step: ``time_s`` (since ignition),
    ``altitude_m``, ``downrange_rad``, ``radial_speed_m_s``, ``horizontal_speed_m_s``,
    ``mass_kg``, ``pitch_rad`` (actual thrust pitch over the last interval). At reset also
    ``thrust_n`` (in-plane thrust of this episode), ``exhaust_velocity_m_s``,
    ``pointing_error_rad``, ``ignition_time_s`` (coast from staging), ``ignition_plan``
    (``"converged"``, or ``"fallback"`` where the open-loop targeter found no plan and the
    vehicle ignites at its staging state, see :func:`~ascent_gym.envs.task.ignition.plan_ignition`;
    a closed-loop policy flies either). At the end also
    ``periapsis_altitude_m``, ``apoapsis_altitude_m``, ``eccentricity``, ``periapsis_error_m``,
    ``apoapsis_error_m``, ``insertion_error_km``, ``propellant_used_kg``, ``burn_time_s``,
    ``termination`` and ``reward_terms``.

    ## Arguments

    ``gym.make("AscentEnv-v0", scenario="falcon9-leo200", render_mode=None,
    control_interval_s=None, cutoff=None, dispersions=True, observation_noise=0.0,
    pitch_limit_rad=pi/2, altitude_floor_m=50e3, reward_weights=None, substeps=2)``; ``None``
    keeps the scenario's value. Invalid options raise ``ValueError`` naming the option.
    ``render_mode="rgb_array"`` returns frames (trajectory, pitch and speed panels);
    ``"human"`` opens a window.

    ## Version History

    * v0: initial version; reward revision 2 (failures graded by the orbital energy they
      reached, :mod:`ascent_gym.envs.task.reward`) made before any release.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}
    #: Whether the first reset has looked for a step limit that truncates burns (once per env).
    _step_limit_checked: bool = False

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"option render_mode = {render_mode!r} is not one of "
                f"{self.metadata['render_modes']} or None"
            )
        self.render_mode = render_mode
        #: The task this env is a shell over (policies are built from it).
        self.task = AscentTask.from_options(**options)
        self.action_space = action_space()
        self.observation_space = observation_space()
        self._episode: Episode | None = None
        self._history: list[tuple[float, float, float, float, float]] = []
        self._renderer: FrameRenderer | None = None

    @property
    def episode(self) -> Episode | None:
        """The episode in flight (None before the first reset); wrappers may fly it on."""
        return self._episode

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at ignition (see the class docstring)."""
        super().reset(seed=require_seed(seed))
        #: The episode's generator (Gymnasium's ``np_random``), looked up once per episode.
        self._rng = self.np_random
        if not self._step_limit_checked:
            self._step_limit_checked = True
            _warn_if_truncating(self, _enclosing_step_limit(self))
        task = self.task
        episode = self._episode = task.begin(task.start(self._rng, task.dispersions_for(options)))
        info = task.reset_info(episode)
        self._history = [self._history_row()] if self.render_mode else []
        return task.observe(episode, self._rng), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the commanded pitch for one control interval (see the class docstring)."""
        episode = self._episode
        if episode is None or not episode.engine_on:
            raise RuntimeError("the episode has ended (or never started): call reset()")
        task = self.task
        obs, termination, info = task.advance(episode, require_action_value(action), self._rng)
        assert info is not None
        reward = 0.0
        if termination is not None:
            reward, end = task.outcome(episode, termination)
            info.update(end)
        if self.render_mode:
            self._history.append(self._history_row())
            if self.render_mode == "human":
                self.render()
        return obs, reward, termination is not None, False, info

    # --------------------------------------------------------------------------------------
    def _history_row(self) -> tuple[float, float, float, float, float]:
        episode = self._episode
        assert episode is not None
        s = episode.state
        return (
            episode.time_s,
            s[1],
            s[0] - self.task.scenario.body.radius_m,
            episode.pitch_rad,
            speed(s[2], s[3]),
        )

    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``), a window update (``human``) or None."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make")
            return None
        if self._renderer is None:
            sc = self.task.scenario
            self._renderer = FrameRenderer(
                self.render_mode, sc.body.radius_m, sc.target.periapsis_altitude_m
            )
        if self._episode is None:
            return self._renderer.render([], f"{self.task.scenario.name}: not started")
        title = f"{self.task.scenario.name}: t = {self._episode.time_s:.1f} s"
        return self._renderer.render(self._history or [self._history_row()], title)

    def close(self) -> None:
        """Release the render window."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _enclosing_step_limit(env: AscentEnv) -> int | None:
    """The ``max_episode_steps`` of the ``TimeLimit`` wrapped around ``env``, if any.

    ``gym.make`` gives the unwrapped env a spec with ``max_episode_steps=None`` and puts the
    limit in a ``TimeLimit`` wrapper outside it, which the env cannot reach. The first
    ``reset`` is called through that wrapper, so the wrapper is found among the calling frames
    (at most 16 up); failing that, the env's own spec is read (an env built with a spec).

    Why not a registered wrapper: ``gym.make`` applies a registration's ``additional_wrappers``
    outside its ``TimeLimit``, where ``env.spec.max_episode_steps`` is the effective limit
    (1500, the caller's ``max_episode_steps``, or None for -1), which would let a wrapper warn
    at construction. But gymnasium 1.x's ``make_vec(..., vectorization_mode=
    "vector_entry_point")`` refuses any id whose spec has ``additional_wrappers`` (checked in
    ``tests/envs/test_single_env_step_limit.py``), so registering one would lose the native
    vector env; it would also miss a ``TimeLimit`` wrapped by hand.
    """
    frame = sys._getframe(1)
    for _ in range(16):
        if frame is None:
            break
        owner = frame.f_locals.get("self")
        if isinstance(owner, TimeLimit) and owner.unwrapped is env:
            return int(owner._max_episode_steps)
        frame = frame.f_back
    spec = env.spec
    return None if spec is None else spec.max_episode_steps


def _warn_if_truncating(env: AscentEnv, max_episode_steps: int | None) -> None:
    """Warn, as the vector env does, when the step limit can cut a burn short."""
    message = step_limit_warning(env.config, max_episode_steps, env.plan.burn_time_s)
    if message:
        gym.logger.warn("%s", message)  # the message is not a format string
