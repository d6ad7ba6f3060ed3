"""Fault models: off by default, validated, round-tripped through files, and applied.

"Applied" is checked against closed forms on episodes flown by the task: the thrust-loss
instant in the mass history and the burn time, the Isp bias in the burn time, the dry-mass
error in the mass at ignition and at exhaustion, the rate limit and the first-order lag in
the flown pitch. The observation's mass is the flight computer's estimate (nominal at
ignition, integrated with the nominal exhaust velocity), never the drawn fault. The float and
array paths (planar and 3-D, navigation error on or off) stay bit-identical.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.envs.shells.ascent import AscentEnv
from ascent_gym.envs.shells.ascent_vector import AscentVectorEnv
from ascent_gym.envs.targeting.dispersions import Dispersions, sample_generator
from ascent_gym.envs.task.faults import (
    NO_FAULTS,
    FaultModels,
    actuate,
    actuate_rows,
    draw_faults,
    mass_estimate,
)
from ascent_gym.envs.task.scenario_files import dumps_scenario, load_scenario, loads_scenario
from ascent_gym.envs.task.scenarios import SCENARIOS, SCENARIOS_3D
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.envs.task.task3d import Ascent3DTask
from ascent_gym.experiments.evaluation.suite import Suite, suite_identity

FAULT_PRESETS = (
    "falcon9-leo200-thrust-loss",
    "centaur-leo185-performance",
    "falcon9-leo200-actuator",
)
FAULT_PRESETS_3D = ("falcon9-iss-thrust-loss",)
#: A constant steep climb: never meets the cutoff rule, so the burn ends at exhaustion.
CLIMB = 0.95


def _task(dispersions=None, cls=AscentTask, base="falcon9-leo200", **faults):
    presets = SCENARIOS_3D if cls is Ascent3DTask else SCENARIOS
    sc = presets[base]
    sc = dataclasses.replace(
        sc,
        name="faults-test",
        dispersions=sc.dispersions if dispersions is None else dispersions,
        faults=FaultModels(**faults),
    )
    return cls.from_options(scenario=sc)


def _fly(task, episode, action, rng=None):
    """Fly ``episode`` under a constant action: its per-step info and the termination."""
    infos = [task.step_info(episode)]
    while True:
        _, termination, info = task.advance(episode, action, rng)
        infos.append(info)
        if termination is not None:
            return infos, termination


# ---- off by default, drawn after the dispersions ------------------------------------------
def test_the_existing_presets_have_no_faults_and_files_and_identities_without_them():
    old = [s for n, s in SCENARIOS.items() if n not in FAULT_PRESETS]
    old += [s for n, s in SCENARIOS_3D.items() if n not in FAULT_PRESETS_3D]
    assert len(old) == 9  # the eight earlier presets and the navigation track (no faults)
    for sc in old:
        assert sc.faults == NO_FAULTS and not sc.faults.on, sc.name
        assert "faults" not in dumps_scenario(sc), sc.name
    identity = suite_identity(Suite("falcon9-leo200", episodes=1))[0]
    assert "faults" not in identity["scenario"]
    assert "faults" in suite_identity(Suite(FAULT_PRESETS[0], episodes=1))[0]["scenario"]
    env = AscentEnv()
    _, info = env.reset(seed=3)
    assert not [k for k in info if k.startswith("fault_")]


def test_the_fault_presets_have_their_models_on_and_cite_a_source():
    for name in FAULT_PRESETS[:2]:
        assert SCENARIOS[name].faults.drawn, name
    actuator = SCENARIOS["falcon9-leo200-actuator"].faults
    assert actuator.actuated and not actuator.drawn  # a deterministic model: nothing drawn
    assert (actuator.attitude_lag_s, actuator.pitch_rate_limit_rad_s) == (16.0, 0.005)
    assert "our choice" in SCENARIOS["falcon9-leo200-actuator"].description
    for name in FAULT_PRESETS_3D:
        assert SCENARIOS_3D[name].faults.drawn, name
    assert "Apollo 13" in SCENARIOS["falcon9-leo200-thrust-loss"].description
    assert "RL10" in SCENARIOS["centaur-leo185-performance"].description


def test_faults_draw_after_the_dispersions_and_only_when_a_model_is_on():
    plain = _task()
    faulted = _task(exhaust_velocity_sigma_fraction=0.01, mass_sigma_kg=100.0)
    actuated = _task(attitude_lag_s=1.0)
    for seed in (0, 1, 7):
        a, b, c = (t.start(sample_generator(5, seed)) for t in (plain, faulted, actuated))
        assert a.sample == b.sample == c.sample  # the dispersion draw is untouched
        assert a.faults is None and c.faults == draw_faults(NO_FAULTS, None)
        assert b.faults.exhaust_velocity_factor != 1.0 and b.faults.mass_offset_kg != 0.0
        rng_a, rng_c = sample_generator(5, seed), sample_generator(5, seed)
        plain.start(rng_a)
        actuated.start(rng_c)
        assert rng_a.random() == rng_c.random()  # an actuator model draws nothing
    nominal = faulted.start(sample_generator(5, 0), dispersions=False)
    assert nominal.faults.info() == {
        "fault_thrust_loss_time_s": math.inf,
        "fault_thrust_loss_fraction": 0.0,
        "fault_exhaust_velocity_factor": 1.0,
        "fault_mass_offset_kg": 0.0,
    }


# ---- validation and files ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("fields", "word"),
    [
        ({"thrust_loss_fraction": 0.95}, "thrust_loss_fraction"),
        ({"thrust_loss_probability": -0.1}, "thrust_loss_probability"),
        ({"thrust_loss_earliest_s": 50.0, "thrust_loss_latest_s": 10.0}, "thrust_loss_latest_s"),
        ({"exhaust_velocity_sigma_fraction": 0.2}, "exhaust_velocity_sigma_fraction"),
        ({"attitude_lag_s": math.nan}, "attitude_lag_s"),
        ({"pitch_rate_limit_rad_s": "0.1"}, "pitch_rate_limit_rad_s"),
    ],
)
def test_bad_values_are_refused_with_one_line_naming_the_field(fields, word):
    with pytest.raises(ValueError, match=word) as err:
        FaultModels(**fields)
    assert "\n" not in str(err.value)


def test_a_dry_mass_error_must_leave_the_stage_a_dry_mass():
    sc = SCENARIOS["centaur-leo185"]
    with pytest.raises(ValueError, match="mass_sigma_kg"):
        dataclasses.replace(sc, faults=FaultModels(mass_sigma_kg=sc.vehicle.dry_mass_kg / 4))


@pytest.mark.parametrize("name", [*FAULT_PRESETS, *FAULT_PRESETS_3D])
@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_fault_presets_round_trip_through_files(name, fmt, tmp_path):
    sc = SCENARIOS.get(name) or SCENARIOS_3D[name]
    text = dumps_scenario(sc, fmt)
    assert "thrust_loss_fraction" in text and "attitude_lag_s" in text
    path = tmp_path / f"s.{fmt}"
    path.write_text(text)
    assert load_scenario(path) == sc


def test_a_faults_table_may_name_only_the_models_it_turns_on_and_no_unknown_key():
    text = dumps_scenario(SCENARIOS["falcon9-leo200"])
    sc = loads_scenario(text + "\n[faults]\nattitude_lag_s = 2\n", "toml")
    assert sc.faults == FaultModels(attitude_lag_s=2.0)
    for bad, word in (
        ("thrust_loss_percent = 20.0", "thrust_loss_percent"),
        ("thrust_loss_fraction = 1.5", "thrust_loss_fraction"),
        ("attitude_lag_s = true", "attitude_lag_s"),
    ):
        with pytest.raises(ValueError, match=word) as err:
            loads_scenario(text + f"\n[faults]\n{bad}\n", "toml")
        assert "\n" not in str(err.value)


# ---- applied ---------------------------------------------------------------------------------
def test_a_thrust_loss_happens_at_its_instant_with_mass_flow_following_the_thrust():
    t0, f = 40.3, 0.25  # mid-interval: the interval is split there
    task = _task(
        Dispersions.none(),
        thrust_loss_probability=1.0,
        thrust_loss_fraction=f,
        thrust_loss_earliest_s=t0,
        thrust_loss_latest_s=t0,
    )
    start = task.start(sample_generator(0, 0))
    episode = task.begin(start)
    assert task.reset_info(episode)["fault_thrust_loss_time_s"] == t0
    infos, termination = _fly(task, episode, CLIMB)
    assert termination == "propellant_exhausted"
    m0, mdot, thrust = start.state[4], start.mass_flow_kg_s, start.thrust_n
    for info in infos[:-1]:
        t = info["time_s"]
        want = m0 - mdot * t if t <= t0 else m0 - mdot * t0 - mdot * (1 - f) * (t - t0)
        assert info["mass_kg"] == pytest.approx(want, rel=1e-12, abs=1e-6), t
    dry = task.scenario.vehicle.dry_mass_kg
    burn = t0 + (m0 - mdot * t0 - dry) / (mdot * (1 - f))
    assert episode.time_s == pytest.approx(burn, rel=1e-12)
    assert burn > task.scenario.vehicle.burn_time_s + 100.0  # the loss is what made it longer
    assert episode.thrust_n == pytest.approx(thrust * (1 - f), rel=1e-15)
    # the sensed thrust acceleration after the loss is the reduced thrust's
    again = task.begin(start)
    for _ in range(45):
        obs, _, _ = task.advance(again, CLIMB, None)
    s = again.state
    want = task.codec.encode(
        s[0], s[2], s[3], s[4], thrust * (1 - f) / s[4], again.command_rad, 45.0
    )
    assert np.array_equal(obs, want)


def test_an_isp_bias_scales_the_burn_time_and_holds_the_thrust():
    task = _task(Dispersions.none(), exhaust_velocity_sigma_fraction=0.03)
    nominal = task.scenario.vehicle
    for seed in (1, 2):
        start = task.start(sample_generator(0, seed))
        factor = start.faults.exhaust_velocity_factor
        assert abs(factor - 1.0) > 1e-3
        assert start.thrust_n == nominal.engine.thrust_n
        assert start.exhaust_velocity_m_s == pytest.approx(
            nominal.engine.exhaust_velocity_m_s * factor, rel=1e-14
        )
        episode = task.begin(start)
        _, termination = _fly(task, episode, CLIMB)
        assert termination == "propellant_exhausted"
        assert episode.time_s == pytest.approx(nominal.burn_time_s * factor, rel=1e-12)


def test_a_dry_mass_error_moves_the_mass_at_ignition_and_at_exhaustion():
    task = _task(Dispersions.none(), mass_sigma_kg=800.0)
    vehicle = task.scenario.vehicle
    start = task.start(sample_generator(0, 4))
    offset = start.faults.mass_offset_kg
    assert abs(offset) > 10.0
    episode = task.begin(start)
    info = task.reset_info(episode)
    assert info["fault_mass_offset_kg"] == offset
    assert info["mass_kg"] == vehicle.gross_mass_kg + offset
    _, termination = _fly(task, episode, CLIMB)
    assert termination == "propellant_exhausted"
    assert episode.state[4] == vehicle.dry_mass_kg + offset
    _, end = task.outcome(episode, termination)
    assert end["propellant_used_kg"] == pytest.approx(vehicle.propellant_mass_kg, rel=1e-12)
    assert episode.time_s == pytest.approx(vehicle.burn_time_s, rel=1e-12)  # propellant unchanged


def test_a_rate_limit_bounds_the_flown_pitch_rate():
    rate = 0.01
    task = _task(Dispersions.none(), pitch_rate_limit_rad_s=rate)
    episode = task.begin(task.start(sample_generator(0, 0)))
    pitches = [episode.pitch_rad]
    for k in range(30):
        task.advance(episode, 1.0 if k % 10 < 5 else -1.0, None)
        pitches.append(episode.pitch_rad)
    steps = np.abs(np.diff(pitches))
    dt = task.control_interval_s
    assert steps.max() <= rate * dt * (1 + 1e-12)
    assert steps.max() == pytest.approx(rate * dt, rel=1e-9)  # the limit is what binds
    assert episode.command_rad != episode.pitch_rad


def test_a_lag_gives_the_first_order_response():
    tau = 3.0
    task = _task(Dispersions.none(), attitude_lag_s=tau)
    episode = task.begin(task.start(sample_generator(0, 0)))
    p0 = episode.pitch_rad
    command = 0.5 * task.config.pitch_limit_rad
    for k in range(1, 16):
        task.advance(episode, 0.5, None)
        t = k * task.control_interval_s
        want = command + (p0 - command) * math.exp(-t / tau)
        assert episode.pitch_rad == pytest.approx(want, rel=1e-12, abs=1e-12), t
    # the discretisation: the exact response over each sub-step, then the rate clip
    assert actuate((0.0,), (1.0,), 0.5, 2.0, (0.0,))[0] == pytest.approx(1 - math.exp(-0.25))
    assert actuate((0.0,), (1.0,), 0.5, 2.0, (0.1,))[0] == pytest.approx(0.05)
    assert actuate((0.0, 0.0), (1.0, -1.0), 0.5, 0.0, (0.0, 0.2)) == (1.0, -0.1)


# ---- the flight computer's mass: no fault in the observation -------------------------------
BASES = pytest.mark.parametrize(
    ("cls", "base", "action"),
    [(AscentTask, "falcon9-leo200", 0.3), (Ascent3DTask, "falcon9-iss", (0.3, 0.05))],
    ids=["planar", "3d"],
)


@BASES
def test_with_a_mass_error_the_observation_starts_from_the_nominal_mass(cls, base, action):
    task = _task(Dispersions.none(), cls=cls, base=base, mass_sigma_kg=800.0)
    vehicle = task.scenario.vehicle
    start = task.start(sample_generator(0, 4))
    offset = start.faults.mass_offset_kg
    assert abs(offset) > 10.0
    episode = task.begin(start)
    obs = task.observe(episode, np.random.default_rng(0))
    nominal = (vehicle.gross_mass_kg - vehicle.dry_mass_kg) / vehicle.propellant_mass_kg
    assert obs[3] == np.float32(nominal)  # the nominal propellant fraction, not the drawn one
    assert task.reset_info(episode)["mass_kg"] == vehicle.gross_mass_kg + offset  # info: true
    # the sensed acceleration stays the true one; the thrust ratio is the computer's F / F_nom
    accel = float(obs[4]) * 9.80665
    assert accel == pytest.approx(start.thrust_n / (vehicle.gross_mass_kg + offset), rel=1e-7)
    # later the computer's mass keeps its ratio to the true one (it integrates the sensed
    # acceleration, F / m, over its own mass: same Isp, so the same relative flow)
    m0 = start.state[-1]
    for _ in range(20):
        obs, _, info = task.advance(episode, action, None)
    m = info["mass_kg"]
    assert m == episode.state[-1]  # info: the true mass
    believed = (m0 - offset) * m / m0
    assert float(obs[3]) == pytest.approx(
        (believed - vehicle.dry_mass_kg) / vehicle.propellant_mass_kg, abs=1e-7
    )


@BASES
def test_with_an_isp_bias_the_observed_mass_follows_the_closed_form_not_the_true_mass(
    cls, base, action
):
    task = _task(
        Dispersions.none(),
        cls=cls,
        base=base,
        exhaust_velocity_sigma_fraction=0.03,
        mass_sigma_kg=500.0,
    )
    vehicle = task.scenario.vehicle
    start = task.start(sample_generator(0, 2))
    f, offset = start.faults.exhaust_velocity_factor, start.faults.mass_offset_kg
    assert abs(f - 1.0) > 1e-3
    m0 = start.state[-1]
    c_nom = vehicle.engine.exhaust_velocity_m_s
    episode = task.begin(start)
    obs = task.observe(episode, None)

    def mass_of(o):
        return vehicle.dry_mass_kg + float(o[3]) * vehicle.propellant_mass_kg

    def accel_of(o):
        return float(o[4]) * 9.80665

    log_est = math.log(mass_of(obs))
    assert log_est == pytest.approx(math.log(m0 - offset), abs=1e-7)
    biggest = 0.0
    for _ in range(150):
        a0 = accel_of(obs)
        obs, termination, info = task.advance(episode, action, None)
        assert termination is None
        m, est = info["mass_kg"], mass_of(obs)
        assert est == pytest.approx((m0 - offset) * (m / m0) ** f, rel=1e-7)
        # the computer's integration, dm_est/dt = -a m_est / c_nom, by the trapezoid rule
        log_est -= 0.5 * (a0 + accel_of(obs)) / c_nom
        assert math.log(est) == pytest.approx(log_est, abs=1e-6)
        biggest = max(biggest, abs(est - (m - offset)))
    assert biggest > 100.0  # kg: the computer's mass drifts from the true one
    estimate = mass_estimate(m0, start.faults)
    assert estimate is not None and estimate.exponent == f


def test_without_an_isp_bias_or_a_mass_error_the_observation_keeps_the_true_mass():
    task = _task(
        None,
        thrust_loss_probability=1.0,
        thrust_loss_fraction=0.3,
        thrust_loss_earliest_s=10.0,
        thrust_loss_latest_s=20.0,
    )
    start = task.start(sample_generator(0, 1))
    assert mass_estimate(start.state[4], start.faults) is None
    assert mass_estimate(start.state[4], None) is None
    episode = task.begin(start)
    for _ in range(30):
        obs, _, _ = task.advance(episode, 0.3, None)
    s = episode.state
    want = task.codec.encode(
        s[0], s[2], s[3], s[4], episode.thrust_n / s[4], episode.command_rad, episode.time_s
    )
    assert np.array_equal(obs, want)


def test_the_mass_laws_commands_at_reset_do_not_depend_on_the_mass_error():
    """Two draws that differ only in the dry-mass error (the same normals, scaled) steer alike."""
    commands, offsets = [], []
    for sigma in (300.0, 900.0):
        task = _task(None, base="centaur-leo185", mass_sigma_kg=sigma)
        start = task.start(sample_generator(5, 3))
        offsets.append(start.faults.mass_offset_kg)
        obs = task.observe(task.begin(start), None)
        commands.append(MassLawGuidance(task)(obs))
    assert abs(offsets[1] - offsets[0]) > 10.0
    assert np.array_equal(commands[0], commands[1])


def test_actuate_rows_is_actuate_on_each_row():
    rng = np.random.default_rng(3)
    flown, command = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    for lag, rates in ((0.0, (0.0, 0.0)), (1.5, (0.02, 0.0)), (0.0, (0.3, 0.01))):
        rows = actuate_rows(flown, command, 0.5, lag, rates)
        for i in range(50):
            want = actuate(tuple(flown[i]), tuple(command[i]), 0.5, lag, rates)
            assert tuple(rows[i].tolist()) == want


# ---- float and array paths -------------------------------------------------------------------
ALL_MODELS = {
    "thrust_loss_probability": 0.7,
    "thrust_loss_fraction": 0.3,
    "thrust_loss_earliest_s": 20.0,
    "thrust_loss_latest_s": 200.0,
    "exhaust_velocity_sigma_fraction": 0.01,
    "mass_sigma_kg": 200.0,
    "pitch_rate_limit_rad_s": 0.02,
    "yaw_rate_limit_rad_s": 0.01,
    "attitude_lag_s": 1.5,
}


def _actions(k, i, size):
    """A deterministic, varied action of row ``i`` at step ``k`` (both paths fly the same)."""
    base = math.sin(0.07 * k + i) * 0.9
    return (base, 0.2 * math.cos(0.05 * k + i)) if size == 2 else base


ENGINE_MODELS = {k: v for k, v in ALL_MODELS.items() if "rate" not in k and "lag" not in k}


@pytest.mark.parametrize(
    ("navigation", "models"),
    [(False, ALL_MODELS), (True, ALL_MODELS), (True, ENGINE_MODELS)],
    ids=["faults", "faults-navigation", "engine-faults-navigation"],
)
@pytest.mark.parametrize("cls", [AscentTask, Ascent3DTask])
def test_row_i_of_a_batch_is_the_faulted_episode_flown_alone(cls, navigation, models, tmp_path):
    """Fault models on (with the navigation preset's error or without): a row is the episode.

    Without an actuator model a row whose thrust loss falls inside an interval is flown sub-step
    by sub-step while the others take the interval whole. The scenario is read from a file, as
    a user's fault-and-navigation track would be.
    """
    base = "falcon9-iss" if cls is Ascent3DTask else "falcon9-leo200"
    sc = dataclasses.replace(
        (SCENARIOS_3D if cls is Ascent3DTask else SCENARIOS)[base],
        name="faults-test",
        faults=FaultModels(**models),
        navigation=SCENARIOS["falcon9-leo200-navigation"].navigation if navigation else None,
    )
    path = tmp_path / "faults-and-navigation.toml"
    path.write_text(dumps_scenario(sc))
    assert load_scenario(path) == sc
    task = cls.from_options(scenario=str(path), observation_noise=0.01, control_interval_s=2.0)
    assert task.scenario.faults.on and (task.scenario.navigation is not None) == navigation
    size = 2 if cls is Ascent3DTask else 1
    seeds = (11, 12, 13, 14, 15, 16)
    n = len(seeds)
    starts = [task.start(sample_generator(9, s)) for s in seeds]
    lost = [s.faults.thrust_loss_time_s < math.inf for s in starts]
    assert any(lost) and not all(lost)
    alone, ends = [], []
    for i, start in enumerate(starts):
        rng = np.random.default_rng(i)
        episode = task.begin(start)
        trace = [(task.observe(episode, rng), task.reset_info(episode))]
        k = 0
        while True:
            obs, termination, info = task.advance(episode, _actions(k, i, size), rng)
            trace.append((obs, info))
            k += 1
            if termination is not None:
                alone.append(trace)
                ends.append(task.outcome(episode, termination))
                break
    batch = task.batch(n)
    rngs = [np.random.default_rng(i) for i in range(n)]
    for i, start in enumerate(starts):
        task.begin_row(batch, i, start)
    obs = task.observe_rows(batch, rngs)
    for i in range(n):
        assert np.array_equal(obs[i], alone[i][0][0])
        assert {**task.row_info(batch, i), **task.start_info(starts[i])} == alone[i][0][1]
    active = np.ones(n, dtype=bool)
    k = 0
    while active.any():
        rows = np.flatnonzero(active)
        actions = np.array([_actions(k, i, size) for i in range(n)], dtype=np.float64)
        report = task.step_rows(batch, actions.reshape(n, -1)[:, 0] if size == 1 else actions, rows)
        obs = task.observe_rows(batch, rngs)
        k += 1
        for i in rows:
            assert np.array_equal(obs[i], alone[i][k][0]), (i, k)
            assert task.row_info(batch, i) == {
                key: alone[i][k][1][key] for key in task.row_info(batch, i)
            }, (i, k)
        ended = dict(zip(report.ended.tolist(), report.terminations, strict=True))
        for i, termination in ended.items():
            assert task.row_outcome(batch, i, termination) == ends[i], i
            active[i] = False
    assert len({len(t) for t in alone}) >= 2


def test_the_vector_env_reports_each_rows_faults_at_reset():
    name = "falcon9-leo200-thrust-loss"
    venv = AscentVectorEnv(num_envs=3, scenario=name)
    _, info = venv.reset(seed=[1, 2, 3])
    for i, seed in enumerate((1, 2, 3)):
        _, alone = AscentEnv(scenario=name).reset(seed=seed)
        assert info["fault_thrust_loss_time_s"][i] == alone["fault_thrust_loss_time_s"]
        assert 10.0 <= alone["fault_thrust_loss_time_s"] <= 250.0
