"""Behaviour and physics of ``AscentEnv`` (``ascent_gym.envs.shells.ascent``), asserted with
numbers.

References used here:

* the targeted open-loop plan (``ascent_gym.baselines.open_loop.OpenLoopBurn``) flown nominally,
  whose insertion the targeter puts within metres of the target;
* ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12) over the last control interval from the
  env's own state, with ``scipy.optimize.brentq`` on its dense output for the cutoff instant;
* closed forms: the exhaustion instant ``m_prop / mdot``, vis-viva periapsis speed, the reward's
  weighted sum, the codec's scales (float32 rounding bounds).

Measured figures (falcon9-leo200, default options; ``pytest -s`` prints them): cutoff instant
within ~1e-11 s of the reference, open-loop nominal insertion error ~0.6 m, return 0.948 against
-1.04 for constant pitch 0.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.baselines.open_loop import OpenLoopBurn
from ascent_gym.envs.physics.vehicles import STANDARD_GRAVITY_M_S2
from ascent_gym.envs.shells.ascent import AscentEnv
from ascent_gym.envs.shells.ascent_vector import AscentVectorEnv
from ascent_gym.envs.targeting.dispersions import Dispersions
from ascent_gym.envs.task.codec import (
    ALTITUDE_SCALE_M,
    OBSERVATION_BOUND,
    RADIAL_SPEED_SCALE_M_S,
    THRUST_RATIO_SCALE,
)
from ascent_gym.envs.task.config import OPTION_NAMES
from ascent_gym.envs.task.episode import TERMINATIONS
from ascent_gym.envs.task.reward import DEFAULT_REWARD_WEIGHTS, REWARD_TERMS
from ascent_gym.envs.task.scenarios import SCENARIOS

ENV_ID = "AscentEnv-v0"
F9 = SCENARIOS["falcon9-leo200"]
R_EARTH = F9.body.radius_m
MU_EARTH = F9.body.mu_m3_s2


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _act(value: float) -> np.ndarray:
    return np.array([value], dtype=np.float32)


def _open_loop_policy(env: AscentEnv):
    """Action of the planned open-loop burn from the (public) step info."""
    sc = env.config.scenario
    burn = OpenLoopBurn(sc)
    limit = env.config.pitch_limit_rad
    dt = sc.control_interval_s

    def policy(info: dict) -> np.ndarray:
        rate = info["horizontal_speed_m_s"] / (info["altitude_m"] + sc.body.radius_m)
        pitch = burn.pitch_rad(info["time_s"], info["downrange_rad"], rate, dt)
        return np.array([pitch / limit])

    return policy


def _constant(value: float):
    return lambda info: _act(value)


def _fly(env, policy, *, seed=None, options=None, max_steps=5000):
    """One episode: ``(obs0, info0, [(obs, reward, terminated, truncated, info), ...])``."""
    obs, info = env.reset(seed=seed, options=options)
    obs0, info0 = obs, info
    steps = []
    for _ in range(max_steps):
        out = env.step(policy(info))
        steps.append(out)
        info = out[4]
        if out[2] or out[3]:
            break
    return obs0, info0, steps


def _walk_finite(info: dict, where: str = "info") -> None:
    for key, value in info.items():
        if key == "termination":
            assert value in TERMINATIONS, value
        elif key == "ignition_plan":
            assert value in ("converged", "fallback"), value
        elif isinstance(value, dict):
            _walk_finite(value, f"{where}[{key!r}]")
        else:
            assert isinstance(value, float | int), (where, key, value)
            assert math.isfinite(value), (where, key, value)


def _planar_rhs(thrust_n: float, mdot: float, pitch: float, mu: float):
    c, s = math.cos(pitch), math.sin(pitch)

    def rhs(_t, y):
        r, _phi, vr, vh, m = y
        a = thrust_n / m
        return [vr, vh / r, a * s + vh * vh / r - mu / (r * r), a * c - vr * vh / r, -mdot]

    return rhs


def _reference_cutoff(env: AscentEnv, steps: list, info0: dict) -> tuple[float, np.ndarray]:
    """Cutoff instant and state by DOP853 + brentq over the last interval from the env's state."""
    sc = env.config.scenario
    dt = sc.control_interval_s
    prev = steps[-2][4]
    before = steps[-3][4]  # two full intervals: the mass flow from the public mass info
    mdot = (before["mass_kg"] - prev["mass_kg"]) / dt
    final = steps[-1][4]
    rhs = _planar_rhs(info0["thrust_n"], mdot, final["pitch_rad"], sc.body.mu_m3_s2)
    y0 = [
        prev["altitude_m"] + sc.body.radius_m,
        prev["downrange_rad"],
        prev["radial_speed_m_s"],
        prev["horizontal_speed_m_s"],
        prev["mass_kg"],
    ]
    sol = solve_ivp(rhs, (0.0, dt), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    rule = sc.cutoff_rule
    mu = sc.body.mu_m3_s2

    def g(t):
        y = sol.sol(t)
        return rule.planar_value(y[0], y[2], y[3], mu)

    assert g(0.0) < 0.0 < g(dt)
    root = brentq(g, 0.0, dt, xtol=1e-14, rtol=4 * np.finfo(float).eps)
    return prev["time_s"] + root, sol.sol(root)


# --------------------------------------------------------------------------------------------
# 1. Checkers and registration
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"render_mode": "rgb_array", "observation_noise": 0.05, "control_interval_s": 5.0}],
)
def test_gymnasium_and_sb3_env_checkers_pass_without_warnings(kwargs):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(ENV_ID, **kwargs)
        check_env(env.unwrapped)
        sb3_check_env(env)
        env.close()
    assert [str(w.message) for w in caught] == []


def test_make_vec_vector_entry_point_returns_native_vector_env():
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, AscentVectorEnv)
    assert venv.num_envs == 3
    assert venv.max_episode_steps == 1500 == gym.spec(ENV_ID).max_episode_steps
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 8) and obs.dtype == np.float32


# --------------------------------------------------------------------------------------------
# 2. Property-based: robustness to any finite actions, invalid options
# --------------------------------------------------------------------------------------------

_CONFIGS = (
    {"scenario": "falcon9-leo200"},
    {"scenario": "sivb-parking185"},
    {"scenario": "falcon9-200x400", "cutoff": "energy"},
    {"scenario": "falcon9-200x400", "cutoff": "angular_momentum"},
)
_ACTION = st.one_of(
    st.floats(-1.5, 1.5),
    st.floats(-1e6, 1e6, allow_nan=False),
    st.sampled_from([-1.0, 0.0, 1.0, -0.0, 1e6, -1e6]),
)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    config=st.sampled_from(_CONFIGS),
    interval=st.sampled_from([5.0, 20.0, 60.0]),
    noise=st.sampled_from([0.0, 0.05, 1.0]),
    seed=st.integers(0, 2**32 - 1),
    actions=st.lists(_ACTION, min_size=30, max_size=400),
)
@pytest.mark.slow
def test_any_finite_actions_keep_everything_finite(config, interval, noise, seed, actions):
    env = AscentEnv(control_interval_s=interval, observation_noise=noise, **config)
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    _walk_finite(info)
    episodes = 0
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(_act(a))
        assert obs.dtype == np.float32 and obs.shape == (8,)
        assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) < OBSERVATION_BOUND)
        assert math.isfinite(reward)
        assert truncated is False  # only the TimeLimit wrapper truncates
        _walk_finite(info)
        if terminated:
            assert info["termination"] in TERMINATIONS
            assert -1.0 - DEFAULT_REWARD_WEIGHTS["propellant"] <= reward <= 1.0
            episodes += 1
            obs, info = env.reset()
        else:
            assert reward == 0.0 and "termination" not in info


_F9_STAGING_ALT = F9.initial_state.altitude_m
_SIVB_STAGING_ALT = SCENARIOS["sivb-parking185"].initial_state.altitude_m
_NOT_BOOL = st.one_of(st.integers(), st.floats(allow_nan=False), st.text(max_size=5), st.none())
_NOT_NUMBER = st.one_of(st.booleans(), st.text(max_size=5), st.none(), st.just([1.0]))


def _opt(name, values):
    return values.map(lambda v: (name, {name: v}))


_INVALID_OPTIONS = st.one_of(
    st.from_regex(r"[a-z][a-z0-9_]{0,15}", fullmatch=True)
    .filter(lambda s: s not in (*OPTION_NAMES, "render_mode"))
    .map(lambda s: (s, {s: 1.0})),
    _opt(
        "control_interval_s",
        st.one_of(
            st.floats(max_value=0.0),
            st.floats(min_value=60.0, exclude_min=True),
            st.sampled_from([math.nan, 0.0, -0.0]),
            st.booleans(),
            st.text(max_size=3),
        ),
    ),
    _opt(
        "cutoff",
        st.one_of(
            st.text(max_size=20).filter(
                lambda s: s not in ("horizontal_speed", "energy", "angular_momentum")
            ),
            st.integers(),
            st.just("Energy"),
        ),
    ),
    _opt("dispersions", _NOT_BOOL),
    _opt(
        "observation_noise",
        st.one_of(
            st.floats(max_value=0.0, exclude_max=True),
            st.floats(min_value=1.0, exclude_min=True),
            st.just(math.nan),
            _NOT_NUMBER,
        ),
    ),
    _opt(
        "pitch_limit_rad",
        st.one_of(
            st.floats(max_value=0.0),
            st.floats(min_value=math.pi / 2, exclude_min=True),
            st.just(math.nan),
            _NOT_NUMBER,
        ),
    ),
    _opt(
        "altitude_floor_m",
        st.one_of(
            st.floats(max_value=0.0, exclude_max=True),
            st.floats(min_value=_F9_STAGING_ALT, exclude_min=True),
            st.just(math.nan),
            _NOT_NUMBER,
        ),
    ),
    st.floats(min_value=_SIVB_STAGING_ALT, exclude_min=True).map(
        lambda v: ("altitude_floor_m", {"scenario": "sivb-parking185", "altitude_floor_m": v})
    ),
    _opt(
        "reward_weights",
        st.one_of(
            st.from_regex(r"[a-z_]{1,10}", fullmatch=True)
            .filter(lambda s: s not in REWARD_TERMS)
            .map(lambda s: {s: 1.0}),
            st.tuples(
                st.sampled_from(REWARD_TERMS), st.floats(max_value=0.0, exclude_max=True)
            ).map(lambda kv: {kv[0]: kv[1]}),
            st.tuples(st.sampled_from(REWARD_TERMS), st.sampled_from([math.nan, math.inf])).map(
                lambda kv: {kv[0]: kv[1]}
            ),
            # failure must exceed propellant
            st.floats(0.0, 2.0).map(lambda w: {"failure": w, "propellant": w}),
            st.floats(0.05, 10.0).map(lambda w: {"propellant": w * 1.5, "failure": w}),
            st.just({"insertion": 0.0}),
            st.sampled_from([1.0, "insertion", [("insertion", 1.0)]]),
        ),
    ),
    _opt(
        "substeps",
        st.one_of(
            st.integers(max_value=0),
            st.integers(min_value=1001),
            st.booleans(),
            st.floats(allow_nan=True),
            st.just(2.0),
        ),
    ),
    _opt(
        "scenario",
        st.one_of(
            st.from_regex(r"[a-z0-9\-]{1,20}", fullmatch=True).filter(lambda s: s not in SCENARIOS),
            st.just("loi-tmx66180"),
            st.just(SCENARIOS["loi-tmx66180"]),
            st.integers(),
            st.none(),
        ),
    ),
    st.text(max_size=12)
    .filter(lambda s: s not in ("rgb_array", "human"))
    .map(lambda v: ("render_mode", {"render_mode": v})),
)


@settings(max_examples=60, deadline=None)
@given(case=_INVALID_OPTIONS)
def test_invalid_constructor_options_raise_value_error_naming_the_option(case):
    name, kwargs = case
    with pytest.raises(ValueError) as err:
        AscentEnv(**kwargs)
    assert name in str(err.value)


def test_reward_weights_that_let_failure_beat_a_cutoff_are_rejected():
    for weights in ({"failure": 0.05}, {"propellant": 1.0}, {"failure": 0.01, "propellant": 0.02}):
        with pytest.raises(ValueError, match="failure"):
            AscentEnv(reward_weights=weights)
    # The boundary just inside is accepted.
    env = AscentEnv(reward_weights={"failure": 0.101})
    assert env.config.reward_weights == {"insertion": 1.0, "failure": 0.101, "propellant": 0.05}


# --------------------------------------------------------------------------------------------
# 3. Termination paths and truncation
# --------------------------------------------------------------------------------------------


def test_open_loop_nominal_reaches_cutoff_at_the_target():
    env = AscentEnv(dispersions=False)
    _, info0, steps = _fly(env, _open_loop_policy(env))
    obs, reward, terminated, truncated, info = steps[-1]
    assert terminated and not truncated and reward > 0.9
    assert info["termination"] == "cutoff"
    print(f"open-loop nominal: {len(steps)} steps, insertion error {info['insertion_error_km']} km")
    assert info["insertion_error_km"] < 0.01  # measured 5.5e-4 km (0.55 m)
    assert abs(info["periapsis_altitude_m"] - 200e3) < 10.0
    assert abs(info["apoapsis_altitude_m"] - 200e3) < 10.0
    assert info["eccentricity"] < 1e-6
    vp = math.sqrt(MU_EARTH * (2.0 / (R_EARTH + 200e3) - 2.0 / (2 * (R_EARTH + 200e3))))
    assert info["horizontal_speed_m_s"] == pytest.approx(vp, rel=1e-9)
    assert info["horizontal_speed_m_s"] >= env.config.scenario.cutoff_rule.target
    # The flown burn matches the targeter's plan: same duration and propellant.
    assert abs(info["burn_time_s"] - env.plan.burn_time_s) < 1e-3
    assert info["time_s"] == info["burn_time_s"]
    mdot = info0["thrust_n"] / info0["exhaust_velocity_m_s"]
    assert info["propellant_used_kg"] == pytest.approx(mdot * info["burn_time_s"], rel=1e-12)
    assert len(steps) == math.ceil(info["burn_time_s"] / env.config.scenario.control_interval_s)
    # Engine off in the final observation.
    assert obs[4] == 0.0 and obs[5] == -100.0
    assert abs(obs[2]) < 1e-7  # v_h - v_p relative


def _energy_progress(info):
    """Reward revision 2's failure grade, from the end state in info (independent arithmetic)."""
    r = R_EARTH + info["altitude_m"]
    v2 = info["radial_speed_m_s"] ** 2 + info["horizontal_speed_m_s"] ** 2
    energy = 0.5 * v2 - MU_EARTH / r
    surface, target = -MU_EARTH / R_EARTH, -MU_EARTH / (2.0 * (R_EARTH + 200e3))
    return min(max(1.0 - abs(energy - target) / (target - surface), 0.0), 1.0)


def test_failures_are_graded_by_the_energy_they_reached():
    """Reward revision 2: more orbital energy at a failure scores higher (still below cutoff).

    Revision 1 paid a flat -1, so the propellant term made crashing early the best failure and
    plain PPO learned to re-enter sooner and sooner.
    """
    env = AscentEnv(dispersions=False, control_interval_s=5.0)
    ends = {a: _fly(env, _constant(a))[2][-1] for a in (-1.0, -0.3, 1.0)}
    terms = {a: end[4]["reward_terms"]["failure"] for a, end in ends.items()}
    assert all(end[4]["termination"] != "cutoff" for end in ends.values())
    energies = {a: _energy_progress(end[4]) for a, end in ends.items()}
    assert sorted(terms, key=terms.get) == sorted(energies, key=energies.get)
    assert all(-1.0 <= t <= -0.5 for t in terms.values())


def test_straight_up_exhausts_the_propellant_exactly():
    env = AscentEnv(dispersions=False, control_interval_s=5.0)
    obs0, _, steps = _fly(env, _constant(1.0))
    assert obs0[3] == 1.0 and obs0[5] == 0.0
    obs, reward, terminated, truncated, info = steps[-1]
    assert terminated and not truncated
    assert info["termination"] == "propellant_exhausted"
    v = F9.vehicle
    assert info["mass_kg"] == v.dry_mass_kg
    assert obs[3] == 0.0 and obs[4] == 0.0 and obs[5] == -100.0
    t_exhaust = v.propellant_mass_kg / v.engine.mass_flow_kg_s
    assert info["time_s"] == pytest.approx(t_exhaust, rel=1e-12)
    assert len(steps) == math.ceil(t_exhaust / 5.0)
    assert info["pitch_rad"] == pytest.approx(math.pi / 2)
    assert info["propellant_used_kg"] == pytest.approx(v.propellant_mass_kg, rel=1e-12)
    progress = _energy_progress(info)
    assert 0.0 < progress < 1.0
    assert info["reward_terms"] == pytest.approx(
        {"insertion": 0.0, "failure": -(1.0 - 0.5 * progress), "propellant": -1.0}, abs=1e-15
    )
    assert reward == pytest.approx(-(1.0 - 0.5 * progress) - 0.05, abs=1e-12)
    # Straight up from 80 km: high, slow horizontally, far from the target.
    assert info["altitude_m"] > 500e3 and info["insertion_error_km"] > 1000.0


def test_straight_down_reenters_below_the_floor():
    for floor in (50e3, 70e3):
        env = AscentEnv(dispersions=False, control_interval_s=5.0, altitude_floor_m=floor)
        _, _, steps = _fly(env, _constant(-1.0))
        _, reward, terminated, truncated, info = steps[-1]
        assert terminated and not truncated and info["termination"] == "reentry"
        assert info["altitude_m"] < floor <= steps[-2][4]["altitude_m"]
        assert info["radial_speed_m_s"] < -1000.0
        assert all(not s[2] for s in steps[:-1])
        frac = (F9.vehicle.gross_mass_kg - info["mass_kg"]) / F9.vehicle.propellant_mass_kg
        fail = -(1.0 - 0.5 * _energy_progress(info))
        assert info["reward_terms"] == pytest.approx(
            {"insertion": 0.0, "failure": fail, "propellant": -frac}, abs=1e-15
        )
        assert reward == pytest.approx(fail - 0.05 * frac, abs=1e-15)
        if floor == 50e3:
            steps_50 = len(steps)
    assert len(steps) < steps_50  # a higher floor ends the descent earlier


def test_truncation_only_from_max_episode_steps():
    env = gym.make(ENV_ID, max_episode_steps=5)
    env.reset(seed=0)
    for k in range(1, 6):
        _, reward, terminated, truncated, info = env.step(_act(0.3))
        assert terminated is False and reward == 0.0
        assert truncated is (k == 5)
    assert info["time_s"] == 5.0
    assert gym.make(ENV_ID).spec.max_episode_steps == 1500


def test_stepping_a_finished_or_unstarted_episode_raises():
    env = AscentEnv(control_interval_s=5.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(_act(0.0))
    _fly(env, _constant(-1.0), seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(_act(0.0))
    wrapped = gym.make(ENV_ID, control_interval_s=5.0)
    _fly(wrapped, _constant(-1.0), seed=0)
    with pytest.raises(RuntimeError):
        wrapped.step(_act(0.0))
    env.reset(seed=0)  # and a reset starts again
    assert env.step(_act(0.0))[2] is False


# --------------------------------------------------------------------------------------------
# 4. The cutoff instant against a fine reference
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("scenario", "cutoff", "seed"),
    [
        ("falcon9-leo200", None, None),
        ("falcon9-leo200", None, 5),
        ("falcon9-200x400", "energy", None),
        ("falcon9-200x400", "angular_momentum", 3),
    ],
)
def test_cutoff_instant_matches_dop853_bisection(scenario, cutoff, seed):
    env = AscentEnv(scenario=scenario, cutoff=cutoff, dispersions=seed is not None)
    _, info0, steps = _fly(env, _open_loop_policy(env), seed=seed)
    info = steps[-1][4]
    assert info["termination"] == "cutoff"
    t_ref, y_ref = _reference_cutoff(env, steps, info0)
    err = abs(info["time_s"] - t_ref)
    print(f"{scenario} cutoff={cutoff} seed={seed}: cutoff instant error {err:.3g} s")
    assert err < 1e-6  # required < 1 ms; measured ~1e-11 s
    assert info["altitude_m"] + R_EARTH == pytest.approx(y_ref[0], abs=1e-3)
    assert info["radial_speed_m_s"] == pytest.approx(y_ref[2], abs=1e-6)
    assert info["horizontal_speed_m_s"] == pytest.approx(y_ref[3], abs=1e-6)
    assert info["mass_kg"] == pytest.approx(y_ref[4], abs=1e-6)
    # The rule's quantity is at its target at the reported state.
    rule = env.config.scenario.cutoff_rule
    g = rule.planar_value(
        info["altitude_m"] + R_EARTH,
        info["radial_speed_m_s"],
        info["horizontal_speed_m_s"],
        MU_EARTH,
    )
    assert 0.0 <= g <= 1e-9 * abs(rule.target)


def test_cutoff_is_located_inside_the_step_at_1_s_and_2_s_intervals():
    """The open-loop law held over 1 s or 2 s intervals cuts off where the dynamics say."""
    times = []
    for dt in (1.0, 2.0):
        env = AscentEnv(dispersions=False, control_interval_s=dt)
        _, info0, steps = _fly(env, _open_loop_policy(env))
        t_ref, _ = _reference_cutoff(env, steps, info0)
        assert abs(steps[-1][4]["time_s"] - t_ref) < 1e-6
        times.append(steps[-1][4]["time_s"])
        # Not on a step boundary: the event is located inside the step.
        assert 0.0 < times[-1] - (len(steps) - 1) * dt < dt
    assert times[0] == pytest.approx(times[1], abs=0.5)


def test_energy_cutoff_on_a_circular_target_builds_and_reaches_cutoff():
    env = AscentEnv(scenario="sivb-parking185", cutoff="energy", dispersions=False)
    _, _, steps = _fly(env, _open_loop_policy(env))
    assert steps[-1][4]["termination"] == "cutoff"
    assert steps[-1][4]["insertion_error_km"] < 0.1


# --------------------------------------------------------------------------------------------
# 5. Determinism and dispersions
# --------------------------------------------------------------------------------------------


def _record(env, seed, actions):
    obs, info = env.reset(seed=seed)
    rec = [(obs, 0.0, False, False, info)]
    for a in actions:
        out = env.step(_act(a))
        rec.append(out)
        if out[2]:
            break
    return rec


def _same(rec_a, rec_b):
    assert len(rec_a) == len(rec_b)
    for a, b in zip(rec_a, rec_b, strict=True):
        assert np.array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        assert a[4] == b[4]


def test_same_seed_same_episode_bit_for_bit_different_seeds_differ():
    actions = np.random.default_rng(42).uniform(-1.2, 1.2, 600)
    kw = {"observation_noise": 0.02}
    rec_a = _record(AscentEnv(**kw), 11, actions)
    rec_b = _record(AscentEnv(**kw), 11, actions)
    assert rec_a[-1][2]  # the episode ended
    _same(rec_a, rec_b)
    # Re-seeding the same instance replays it too.
    env = AscentEnv(**kw)
    _record(env, 99, actions[:10])
    _same(_record(env, 11, actions), rec_a)
    # Another seed: another start (state, engine) and other noise.
    rec_c = _record(AscentEnv(**kw), 12, actions)
    assert not np.array_equal(rec_a[0][0], rec_c[0][0])
    for key in ("altitude_m", "horizontal_speed_m_s", "thrust_n", "pointing_error_rad"):
        assert rec_a[0][4][key] != rec_c[0][4][key], key


def test_nominal_start_three_ways_equals_the_ignition_plan():
    env = AscentEnv()
    obs_opt, info_opt = env.reset(seed=4, options={"dispersions": False})
    obs_cfg, info_cfg = AscentEnv(dispersions=False).reset(seed=4)
    nominal_sc = dataclasses.replace(F9, dispersions=Dispersions.none())
    zero = AscentEnv(scenario=nominal_sc)
    assert np.array_equal(obs_opt, obs_cfg) and info_opt == info_cfg
    for seed in (0, 1, 2**31 + 7):
        obs_zero, info_zero = zero.reset(seed=seed)
        assert np.array_equal(obs_zero, obs_cfg) and info_zero == info_cfg
    plan = env.plan
    s = plan.ignition_state
    assert info_cfg["altitude_m"] == s.radius_m - R_EARTH
    assert info_cfg["radial_speed_m_s"] == s.radial_speed_m_s
    assert info_cfg["horizontal_speed_m_s"] == s.horizontal_speed_m_s
    assert info_cfg["mass_kg"] == s.mass_kg == F9.vehicle.gross_mass_kg
    assert info_cfg["downrange_rad"] == 0.0 and info_cfg["time_s"] == 0.0
    assert info_cfg["thrust_n"] == F9.vehicle.engine.thrust_n
    assert info_cfg["exhaust_velocity_m_s"] == F9.vehicle.engine.exhaust_velocity_m_s
    assert info_cfg["pointing_error_rad"] == 0.0
    assert info_cfg["pitch_rad"] == plan.initial_pitch_rad
    assert info_cfg["ignition_time_s"] == plan.ignition_time_s
    # ... and the nominal start stays nominal over a whole episode.
    ep_cfg = _fly(AscentEnv(dispersions=False), _constant(0.4))[2]
    ep_zero = _fly(zero, _constant(0.4), seed=3)[2]
    _same(ep_cfg, ep_zero)
    # The option does not stick: the next reset is dispersed again.
    _, info_next = env.reset()
    assert info_next["thrust_n"] != F9.vehicle.engine.thrust_n


def test_dispersions_reach_the_state_with_the_scenario_sigmas():
    env = AscentEnv()
    nominal_info = AscentEnv(dispersions=False).reset()[1]
    f_nom = F9.vehicle.engine.thrust_n
    ratio, pointing, alt = [], [], []
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        ratio.append(info["thrust_n"] / f_nom - 1.0)
        pointing.append(info["pointing_error_rad"])
        alt.append(info["altitude_m"] - nominal_info["altitude_m"])
        assert obs[5] == pytest.approx(100.0 * ratio[-1], rel=1e-6, abs=1e-9)
        assert obs[4] == pytest.approx(
            info["thrust_n"] / info["mass_kg"] / STANDARD_GRAVITY_M_S2, rel=1e-6
        )
    sig = F9.dispersions
    assert np.std(ratio) == pytest.approx(sig.thrust_sigma_fraction, rel=0.2)
    assert np.std(pointing) == pytest.approx(sig.pitch_sigma_rad, rel=0.2)
    assert abs(np.mean(ratio)) < 3 * sig.thrust_sigma_fraction / math.sqrt(200)
    assert 20.0 < np.std(alt) < 1000.0  # 100 m radial / 300 m along-track at staging
    assert len(set(ratio)) == 200


# --------------------------------------------------------------------------------------------
# 6. Bad inputs
# --------------------------------------------------------------------------------------------


def test_non_finite_and_misshapen_actions_raise_value_error():
    for env in (AscentEnv(), gym.make(ENV_ID)):
        env.reset(seed=0)
        for bad in (math.nan, math.inf, -math.inf):
            with pytest.raises(ValueError, match="finite"):
                env.step(np.array([bad], dtype=np.float32))
        for shape in ((), (2,), (1, 1), (0,)):
            with pytest.raises(ValueError, match="shape"):
                env.step(np.zeros(shape, dtype=np.float32))
        # A rejected action leaves the episode where it was.
        _, _, _, _, info = env.step(_act(0.0))
        assert info["time_s"] == 1.0


def test_out_of_range_actions_are_clipped():
    for big, edge in ((5.0, 1.0), (1e6, 1.0), (-7.0, -1.0), (-3.4e38, -1.0)):
        env_a, env_b = AscentEnv(), AscentEnv()
        env_a.reset(seed=2)
        env_b.reset(seed=2)
        for _ in range(3):
            out_a = env_a.step(np.array([big], dtype=np.float32))
            out_b = env_b.step(_act(edge))
            assert np.array_equal(out_a[0], out_b[0])
            assert out_a[1:] == out_b[1:]
        assert out_a[0][6] == edge


def test_unknown_or_invalid_reset_options_raise():
    env = AscentEnv()
    for options in ({"foo": 1}, {"dispersions": 1}, {"dispersions": "no"}, {"seed": 3}):
        with pytest.raises(ValueError):
            env.reset(seed=0, options=options)
    assert env.reset(options={})[1]["time_s"] == 0.0


def test_single_env_rejects_the_vector_only_reset_mask_option():
    with pytest.raises(ValueError):
        AscentEnv().reset(seed=0, options={"reset_mask": [True]})


# --------------------------------------------------------------------------------------------
# 7. Reward
# --------------------------------------------------------------------------------------------


def _return(steps):
    return sum(s[1] for s in steps)


def test_reward_ranks_a_good_insertion_far_above_poor_policies():
    env = AscentEnv(dispersions=False)
    _, _, good = _fly(env, _open_loop_policy(env))
    info = good[-1][4]
    frac = info["propellant_used_kg"] / F9.vehicle.propellant_mass_kg
    terms = info["reward_terms"]
    # The plan meets 10 m on the burnout radius and 1 cm/s on v_r: a few metres of error.
    assert terms["insertion"] > 0.9 and terms["failure"] == 0.0
    assert terms["propellant"] == pytest.approx(-frac, rel=1e-12)
    r_good = _return(good)
    assert r_good == pytest.approx(1.0 - 0.05 * frac, abs=0.1)
    assert all(s[1] == 0.0 for s in good[:-1])  # paid once, at the end
    rng = np.random.default_rng(0)
    poor = {
        "pitch 0": _return(_fly(env, _constant(0.0))[2]),
        "random": _return(_fly(env, lambda _i: rng.uniform(-1.0, 1.0, 1))[2]),
        "pitch 0.2": _return(_fly(env, _constant(0.2))[2]),
    }
    print(f"returns: open-loop {r_good:.4f}, " + ", ".join(f"{k} {v:.4f}" for k, v in poor.items()))
    for name, r in poor.items():
        assert r < r_good - 0.5, name


def test_every_failure_scores_below_every_cutoff_and_reward_is_the_weighted_sum():
    weights_list = (None, {"insertion": 2.0, "failure": 3.0, "propellant": 0.5})
    for weights in weights_list:
        env = AscentEnv(dispersions=False, control_interval_s=5.0, reward_weights=weights)
        w = env.config.reward_weights
        returns = {t: [] for t in TERMINATIONS}
        for a in np.linspace(-1.0, 1.0, 17):
            _, _, steps = _fly(env, _constant(float(a)))
            info = steps[-1][4]
            terms = info["reward_terms"]
            assert set(terms) == set(REWARD_TERMS)
            assert steps[-1][1] == pytest.approx(
                sum(w[k] * terms[k] for k in REWARD_TERMS), abs=1e-15
            )
            if info["termination"] != "cutoff":
                assert terms["insertion"] == 0.0 and -1.0 <= terms["failure"] <= -0.5
            returns[info["termination"]].append(steps[-1][1])
        _, _, ol = _fly(env, _open_loop_policy(env))
        returns["cutoff"].append(ol[-1][1])
        assert all(returns.values()), {k: len(v) for k, v in returns.items()}
        failures = returns["reentry"] + returns["propellant_exhausted"]
        assert max(failures) < min(returns["cutoff"])
        assert max(failures) <= -0.5 * w["failure"] < -w["propellant"] <= min(returns["cutoff"])


def test_escape_trajectory_keeps_reward_and_observation_finite():
    """A light stage pitched straight up escapes: the apoapsis is infinite, the reward is not."""
    light = dataclasses.replace(
        F9,
        name="light",
        vehicle=dataclasses.replace(F9.vehicle, gross_mass_kg=111_500.0, dry_mass_kg=2_500.0),
    )
    env = AscentEnv(scenario=light, dispersions=False, control_interval_s=5.0)
    _, _, steps = _fly(env, _constant(1.0))
    obs, reward, terminated, _, info = steps[-1]
    assert terminated and info["termination"] == "propellant_exhausted"
    assert info["eccentricity"] > 1.0
    v2 = info["radial_speed_m_s"] ** 2 + info["horizontal_speed_m_s"] ** 2
    assert v2 > 2.0 * MU_EARTH / (info["altitude_m"] + R_EARTH)
    # Documented in ascent_gym.envs.task.insertion: open orbits have an infinite apoapsis.
    assert info["apoapsis_altitude_m"] == math.inf == info["insertion_error_km"]
    # An escape is as far from the target energy as a crash: graded near the bottom.
    progress = _energy_progress(info)
    assert 0.0 <= progress < 0.2
    assert reward == pytest.approx(-(1.0 - 0.5 * progress) - 0.05, abs=1e-12)
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) < OBSERVATION_BOUND)


# --------------------------------------------------------------------------------------------
# 8. Rendering
# --------------------------------------------------------------------------------------------


def test_rgb_array_frames_change_and_no_mode_renders_nothing():
    env = gym.make(ENV_ID, render_mode="rgb_array", control_interval_s=2.0)
    env.reset(seed=0)
    env.step(_act(0.3))
    frame_1 = env.render()
    for _ in range(49):
        env.step(_act(0.3))
    frame_50 = env.render()
    for frame in (frame_1, frame_50):
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
        assert frame.ndim == 3 and frame.shape[2] == 3 and min(frame.shape[:2]) >= 100
    assert frame_1.shape == frame_50.shape
    changed = np.mean(np.any(frame_1 != frame_50, axis=2))
    assert changed > 0.005  # the curves grew (measured ~2-5 % of pixels)
    assert len(np.unique(frame_50.reshape(-1, 3), axis=0)) > 10  # not a blank canvas
    env.close()
    plain = AscentEnv()
    plain.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert plain.render() is None
    assert any("render_mode" in str(w.message) for w in caught)


# --------------------------------------------------------------------------------------------
# 9. Codec
# --------------------------------------------------------------------------------------------


def test_observation_at_reset_is_the_encoding_of_the_reset_info():
    for seed, options in ((None, {"dispersions": False}), (0, None), (123, None)):
        env = AscentEnv()
        obs, info = env.reset(seed=seed, options=options)
        command = min(max(env.plan.initial_pitch_rad, -math.pi / 2), math.pi / 2)
        expected = env.codec.encode(
            info["altitude_m"] + R_EARTH,
            info["radial_speed_m_s"],
            info["horizontal_speed_m_s"],
            info["mass_kg"],
            info["thrust_n"] / info["mass_kg"],
            command,
            0.0,
        )
        assert np.array_equal(obs, expected)
        assert obs[3] == 1.0 and obs[7] == 0.0  # full tanks, time 0


def test_decode_recovers_the_physical_state_to_float32_precision():
    env = AscentEnv(control_interval_s=2.0)
    codec = env.codec
    obs, info0 = env.reset(seed=8)
    rng = np.random.default_rng(1)
    rows = [(obs, info0, True, env.plan.initial_pitch_rad)]
    terminated = False
    while not terminated:
        a = float(np.clip(0.3 + 0.3 * rng.standard_normal(), -1, 1))
        obs, _, terminated, _, info = env.step(_act(a))
        rows.append((obs, info, not terminated, a * math.pi / 2))
    worst = np.zeros(8)
    for obs, info, engine_on, command in rows:
        d = codec.decode(obs)
        accel = info0["thrust_n"] / info["mass_kg"] if engine_on else 0.0
        truth = (
            info["altitude_m"] + R_EARTH,
            info["radial_speed_m_s"],
            info["horizontal_speed_m_s"],
            info["mass_kg"],
            accel,
            info0["thrust_n"] / codec.nominal_thrust_n if engine_on else 0.0,
            command,
            info["time_s"],
        )
        scales = (
            ALTITUDE_SCALE_M,
            RADIAL_SPEED_SCALE_M_S,
            codec.periapsis_speed_m_s,
            codec.propellant_mass_kg,
            STANDARD_GRAVITY_M_S2,
            1.0 / THRUST_RATIO_SCALE,
            codec.pitch_limit_rad,
            codec.planned_burn_time_s,
        )
        for k, (got, want, scale) in enumerate(zip(d, truth, scales, strict=True)):
            # Half a float32 ulp of the encoded value, in physical units, plus float64 slack.
            bound = scale * 0.5 * float(np.spacing(np.abs(obs[k]))) + 1e-12 * max(abs(want), 1)
            err = abs(float(got) - want)
            assert err <= bound, (k, err, bound)
            worst[k] = max(worst[k], err)
    names = ("r", "vr", "vh", "m", "a", "F", "p", "t")
    print("decode errors (SI):", dict(zip(names, worst.tolist(), strict=True)))
    assert worst[0] < 0.05  # altitude: centimetres
    assert worst[1] < 1e-3 and worst[2] < 1e-3  # speeds: below 1 mm/s
    assert worst[3] < 0.05  # mass: tens of grams of 123 t
    assert worst[7] < 1e-4  # time


def test_the_fast_action_path_accepts_exactly_what_the_full_check_accepts():
    import numpy as np

    from ascent_gym.envs.task.inputs import require_action_value, require_actions

    for good in (np.array([0.3], np.float32), np.array([-1.0]), np.array([1]), [0.5], (0.25,)):
        assert require_action_value(good) == float(require_actions(good, (1,))[0])
    for bad in (
        np.array([np.nan]),
        np.array([np.inf], np.float32),
        np.array([1 + 0j]),
        np.array([True]),
        np.array(["0.5"]),
        np.array([0.1, 0.2]),
        np.array(0.3),
        "0.5",
    ):
        with pytest.raises((TypeError, ValueError)):
            require_actions(bad, (1,))
        with pytest.raises((TypeError, ValueError)):
            require_action_value(bad)
