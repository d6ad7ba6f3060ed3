"""Ascent ignition planning and episode starts (nominal and dispersed)."""

import dataclasses
import math

import numpy as np
import pytest

from ascent_gym.envs.physics.orbits import kepler_propagate, state_to_elements
from ascent_gym.envs.targeting.attitude import attitude_frame
from ascent_gym.envs.targeting.dispersions import Dispersions, apply_state_offset, draw
from ascent_gym.envs.task.ignition import (
    MAX_COAST_S,
    draw_episode_start,
    is_ascent,
    plan_ignition,
)
from ascent_gym.envs.task.scenarios import SCENARIOS

ASCENTS = ("falcon9-leo200", "sivb-parking185")  # centaur-leo185 plans in ~3 s: left out


def _no_dispersion(sc):
    return dataclasses.replace(sc, dispersions=Dispersions.none())


@pytest.mark.parametrize("name", ASCENTS)
def test_plan_converges_to_target_within_propellant(name):
    sc = SCENARIOS[name]
    plan = plan_ignition(sc)
    res = plan.result
    assert res.converged, res.reason
    assert 0.0 <= plan.ignition_time_s <= MAX_COAST_S
    assert plan.ignition_time_s == res.ignition_time_s
    # Propellant margin: the cutoff comes before the tanks are empty.
    assert 0.0 < plan.burn_time_s < sc.vehicle.burn_time_s
    assert plan.burn_time_s == res.integrated.burn_duration_s
    # Targeted orbit = target: burnout at r_p (10 m) with v_r = 0 (1 cm/s), the constraint
    # tolerances; with the cutoff speed that is the target orbit to tens of metres.
    body, target = sc.body, sc.target
    el = res.integrated.elements
    rp, ra = target.periapsis_radius_m(body), target.apoapsis_radius_m(body)
    tol = {c.name: c.scale for c in plan.problem.constraints}
    assert tol["radius_m"] == 10.0 and tol["radial_speed_m_s"] == 0.01
    for key in ("radius_m", "radial_speed_m_s"):
        assert abs(res.residuals[key]) <= tol[key]
    assert abs(el.periapsis_radius_m - rp) <= 30.0
    assert abs(el.semi_major_axis_m - 0.5 * (rp + ra)) <= 30.0
    # Circular targets: r_p = r_a within the same metres, e ~ 0.
    assert abs(el.apoapsis_radius_m - ra) <= 30.0
    assert el.eccentricity < 1e-5
    # The cutoff ends the burn at insertion: at burnout the radius is the periapsis radius.
    rf = np.linalg.norm(res.integrated.final_state[:3])
    assert rf == pytest.approx(rp, abs=20.0)
    # The mass at cutoff is the gross mass less mdot * t_burn, above the dry mass.
    burn = plan.problem.burn
    m_final = res.integrated.final_state.mass_kg
    assert m_final == pytest.approx(
        sc.vehicle.gross_mass_kg - burn.mass_flow_kg_s * plan.burn_time_s
    )
    assert m_final > sc.vehicle.dry_mass_kg


@pytest.mark.parametrize("name", ASCENTS)
def test_plan_ignition_state_is_kepler_coast(name):
    sc = SCENARIOS[name]
    plan = plan_ignition(sc)
    s0 = sc.initial_cartesian_state()
    r, v = kepler_propagate(
        np.array(s0[:3]), np.array(s0[3:6]), plan.ignition_time_s, sc.body.mu_m3_s2
    )
    st = plan.ignition_state
    assert st.radius_m == pytest.approx(np.linalg.norm(r), rel=1e-14)
    assert st.downrange_rad == 0.0
    assert st.radial_speed_m_s == pytest.approx(r @ v / np.linalg.norm(r), rel=1e-12)
    assert st.horizontal_speed_m_s == pytest.approx(
        np.linalg.norm(np.cross(r, v)) / np.linalg.norm(r), rel=1e-14
    )
    assert st.mass_kg == sc.vehicle.gross_mass_kg
    # Initial pitch above the horizontal = flight-path angle + the targeter's pitch from v.
    gamma = math.atan2(st.radial_speed_m_s, st.horizontal_speed_m_s)
    assert plan.initial_pitch_rad == pytest.approx(gamma + plan.result.pitch_rad, abs=1e-15)
    assert plan.pitch_rate_rad_s == plan.result.pitch_rate_rad_s
    assert plan.result.yaw_rad == 0.0  # planar: yaw is not free


@pytest.mark.parametrize("name", ASCENTS)
def test_plan_is_cached(name):
    sc = SCENARIOS[name]
    assert plan_ignition(sc) is plan_ignition(sc)
    assert draw_episode_start(sc).plan is plan_ignition(sc)


def test_lunar_insertion_is_not_an_ascent():
    sc = SCENARIOS["loi-tmx66180"]
    assert not is_ascent(sc)
    assert all(is_ascent(SCENARIOS[n]) for n in ASCENTS)
    with pytest.raises(ValueError, match="not an ascent"):
        plan_ignition(sc)
    with pytest.raises(ValueError, match="not an ascent"):
        draw_episode_start(sc, np.random.default_rng(0))


# --- episode starts --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ASCENTS)
def test_nominal_start(name):
    sc = SCENARIOS[name]
    start = draw_episode_start(sc)
    plan = plan_ignition(sc)
    engine = sc.vehicle.engine
    assert start.state == plan.ignition_state
    assert start.sample is None
    assert start.thrust_n == engine.thrust_n
    assert start.mass_flow_kg_s == engine.mass_flow_kg_s
    assert start.exhaust_velocity_m_s == pytest.approx(engine.exhaust_velocity_m_s, rel=1e-15)
    assert start.pointing_error_rad == 0.0 and start.yaw_error_rad == 0.0
    assert start.ignition_time_s == plan.ignition_time_s


@pytest.mark.parametrize("name", ASCENTS)
def test_seeded_starts_reproducible_and_distinct(name):
    sc = SCENARIOS[name]
    a = draw_episode_start(sc, np.random.default_rng(123))
    b = draw_episode_start(sc, np.random.default_rng(123))
    c = draw_episode_start(sc, np.random.default_rng(124))
    assert a == b
    assert a.state != c.state
    assert a.thrust_n != c.thrust_n
    assert a.sample != c.sample
    assert a.state != draw_episode_start(sc).state


@pytest.mark.parametrize("name", ASCENTS)
def test_zero_dispersion_start_is_nominal(name):
    sc = SCENARIOS[name]
    quiet = _no_dispersion(sc)
    p, q = plan_ignition(sc), plan_ignition(quiet)
    # A new scenario object, so a new cache entry; but dispersions do not enter the plan.
    assert q is not p
    assert q.ignition_state == p.ignition_state
    for field in ("ignition_time_s", "initial_pitch_rad", "pitch_rate_rad_s", "burn_time_s"):
        assert getattr(q, field) == getattr(p, field)
    assert q.problem == p.problem
    assert q.result.integrated.final_state == p.result.integrated.final_state
    nominal = draw_episode_start(sc)
    for seed in (0, 1, 99):
        s = draw_episode_start(quiet, np.random.default_rng(seed))
        assert s.state == nominal.state == p.ignition_state
        assert s.thrust_n == nominal.thrust_n
        assert s.mass_flow_kg_s == nominal.mass_flow_kg_s
        assert s.exhaust_velocity_m_s == nominal.exhaust_velocity_m_s
        assert s.pointing_error_rad == 0.0 and s.yaw_error_rad == 0.0
        assert s.sample is not None and s.sample.state_offset == (0.0,) * 6


@pytest.mark.parametrize("name", ASCENTS)
def test_engine_errors_reach_start(name):
    sc = SCENARIOS[name]
    engine = sc.vehicle.engine
    for seed in range(10):
        s = draw_episode_start(sc, np.random.default_rng(seed))
        # The sample is the documented draw from the generator handed in.
        assert s.sample == draw(sc.dispersions, np.random.default_rng(seed))
        e = s.sample.engine
        assert e.thrust_factor != 1.0 and e.pitch_error_rad != 0.0 and e.yaw_error_rad != 0.0
        assert s.thrust_n == pytest.approx(
            engine.thrust_n * e.thrust_factor * math.cos(e.yaw_error_rad), rel=1e-15
        )
        assert s.mass_flow_kg_s == pytest.approx(engine.mass_flow_kg_s * e.thrust_factor, rel=1e-15)
        assert s.exhaust_velocity_m_s == pytest.approx(engine.exhaust_velocity_m_s, rel=1e-14)
        assert s.pointing_error_rad == e.pitch_error_rad
        assert s.yaw_error_rad == e.yaw_error_rad
        assert s.state.mass_kg == sc.vehicle.gross_mass_kg
        assert s.ignition_time_s == plan_ignition(sc).ignition_time_s


@pytest.mark.parametrize("name", ASCENTS)
def test_dispersed_start_state_is_coasted_staging_error(name):
    sc = SCENARIOS[name]
    plan = plan_ignition(sc)
    mu = sc.body.mu_m3_s2
    s = draw_episode_start(sc, np.random.default_rng(7))
    coast = apply_state_offset(sc.initial_cartesian_state(), s.sample.state_offset)
    r, v = kepler_propagate(np.array(coast[:3]), np.array(coast[3:6]), plan.ignition_time_s, mu)
    rn = np.linalg.norm(r)
    assert s.state.radius_m == pytest.approx(rn, rel=1e-14)
    assert s.state.downrange_rad == 0.0
    assert s.state.radial_speed_m_s == pytest.approx(r @ v / rn, rel=1e-12)
    # Planar reduction keeps |h| / r: the cross-track velocity only tilts the plane.
    assert s.state.horizontal_speed_m_s == pytest.approx(np.linalg.norm(np.cross(r, v)) / rn)
    # Energy is preserved by the reduction (v_r^2 + v_h^2 = |v|^2).
    assert math.hypot(s.state.radial_speed_m_s, s.state.horizontal_speed_m_s) == pytest.approx(
        np.linalg.norm(v), rel=1e-14
    )


def _radius_gradient(sc, t):
    """d|r(t)| / d(local offset at staging), by central differences of the exact coast."""
    s0 = sc.initial_cartesian_state()
    mu = sc.body.mu_m3_s2
    steps = (1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3)
    g = np.empty(6)
    for k, h in enumerate(steps):
        rad = []
        for sign in (1.0, -1.0):
            d = np.zeros(6)
            d[k] = sign * h
            c = apply_state_offset(s0, d)
            r, _ = kepler_propagate(np.array(c[:3]), np.array(c[3:6]), t, mu)
            rad.append(np.linalg.norm(r))
        g[k] = (rad[0] - rad[1]) / (2 * h)
    return g


@pytest.mark.parametrize("name", ASCENTS)
def test_dispersed_radius_spread_matches_propagated_covariance(name):
    """Staging errors (1-sigma 100 m radial, 1 m/s radial speed, ...) coasted to ignition.

    Linear propagation: sigma_r = sqrt(g^T C g), g = d r(t0) / d offset (about 100 m for these
    short coasts: the radial error itself plus ~1 m/s x t0). 50 seeds estimate a std with a
    relative standard error 1 / sqrt(98) = 10 %; the band below is 4 of those.
    """
    sc = SCENARIOS[name]
    plan = plan_ignition(sc)
    g = _radius_gradient(sc, plan.ignition_time_s)
    predicted = math.sqrt(g @ np.array(sc.dispersions.state_covariance) @ g)
    # >= the 100 m radial sigma itself; a coast of t0 adds ~1 m/s x t0 in quadrature.
    assert 99.0 <= predicted < 1000.0  # 100 m radial 1-sigma, grown by the coast (if any)
    dr = [
        draw_episode_start(sc, np.random.default_rng(seed)).state.radius_m
        - plan.ignition_state.radius_m
        for seed in range(50)
    ]
    std = float(np.std(dr, ddof=1))
    assert 50.0 < std < 1000.0
    assert 0.6 * predicted < std < 1.4 * predicted
    assert abs(np.mean(dr)) < 4.0 * predicted / math.sqrt(50)


@pytest.mark.parametrize("name", ASCENTS)
def test_open_loop_pitch(name):
    plan = plan_ignition(SCENARIOS[name])
    for t, phi in ((0.0, 0.0), (10.0, 0.0), (0.0, 0.02), (37.5, 0.013), (plan.burn_time_s, 0.1)):
        assert plan.open_loop_pitch_rad(t, phi) == pytest.approx(
            plan.initial_pitch_rad + plan.pitch_rate_rad_s * t + phi, abs=1e-15
        )
    assert plan.open_loop_pitch_rad(0.0, 0.0) == plan.initial_pitch_rad


@pytest.mark.parametrize("name", ASCENTS)
def test_open_loop_pitch_is_the_planned_inertial_attitude(name):
    """Geometric check: the targeter's inertial thrust vector, seen from a later position.

    The targeter turns the thrust at ``pitch_rate`` from ``pitch`` in the ignition velocity
    frame. Placed at downrange angle phi (position rotated about h by phi), the local horizontal
    has turned by phi, so the pitch above it is the plan's formula.
    """
    plan = plan_ignition(SCENARIOS[name])
    ign = plan.result.integrated.ignition_state
    r0, v0 = np.array(ign[:3]), np.array(ign[3:6])
    v_hat, up, h_hat = attitude_frame(r0, v0)
    r_hat0 = r0 / np.linalg.norm(r0)
    t_hat0 = np.cross(h_hat, r_hat0)
    for t, phi in ((0.0, 0.0), (40.0, 0.01), (plan.burn_time_s, 0.05)):
        p = plan.result.pitch_rad + plan.pitch_rate_rad_s * t
        d = math.cos(p) * v_hat + math.sin(p) * up
        r_hat = math.cos(phi) * r_hat0 + math.sin(phi) * t_hat0
        horizontal = np.cross(h_hat, r_hat)
        pitch_above = math.atan2(d @ r_hat, d @ horizontal)
        assert pitch_above == pytest.approx(plan.open_loop_pitch_rad(t, phi), abs=1e-12)


@pytest.mark.parametrize("name", ASCENTS)
def test_open_loop_plan_reaches_orbit_insertion_condition(name):
    """The plan's burnout is on the target: the horizontal-speed cutoff at r_p gives v_p."""
    sc = SCENARIOS[name]
    plan = plan_ignition(sc)
    fs = plan.result.integrated.final_state
    el = state_to_elements(np.array(fs[:3]), np.array(fs[3:6]), sc.body.mu_m3_s2)
    r = np.linalg.norm(fs[:3])
    v_h = np.linalg.norm(np.cross(fs[:3], fs[3:6])) / r
    v_r = np.dot(fs[:3], fs[3:6]) / r
    assert abs(v_r) < 0.05  # at periapsis: flight-path angle ~ 0
    assert v_h == pytest.approx(sc.target.periapsis_speed_m_s(sc.body), abs=0.05)
    assert el.periapsis_radius_m == pytest.approx(
        plan.result.integrated.elements.periapsis_radius_m
    )


def test_equal_plans_compare_equal():
    sc = SCENARIOS["sivb-parking185"]
    assert plan_ignition(_no_dispersion(sc)) == plan_ignition(sc)
