"""The mass-law pitch with a linear yaw program (``ascent_gym.baselines.yaw_law``) in 3-D flight.

References independent of the law: quadrature of the out-of-plane equation under the solved
program, the Cartesian RK4 core, orbital elements of the state at cutoff, the indirect 3-D
optimum (``ascent_gym.baselines.optimal3d``). Each test says what it measured.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_upfg_physics import INCLINATION, NODE, _staging, _wedge_rad  # tests/baselines

from ascent_gym.baselines.arithmetic import ARRAY, FLOAT
from ascent_gym.baselines.mass_law import TERMINAL_SWITCH_S
from ascent_gym.baselines.optimal3d import Target3D, guess_from_yaw_law, solve_optimal3d
from ascent_gym.baselines.upfg_solver import plane_normal
from ascent_gym.baselines.yaw_law import (
    plane_coordinates,
    thrust_direction,
    yaw_law_update,
    yaw_program,
)
from ascent_gym.envs.physics.bodies import EARTH
from ascent_gym.envs.physics.dynamics import propagate_cartesian
from ascent_gym.envs.physics.orbits import state_to_elements
from ascent_gym.envs.task.scenarios import SCENARIOS

MU = EARTH.mu_m3_s2
SCENARIO = SCENARIOS["falcon9-leo200"]
NORMAL = plane_normal(INCLINATION, NODE)


def _update(r, v, m, xp=FLOAT):
    sc, engine = SCENARIO, SCENARIO.vehicle.engine
    return yaw_law_update(
        r,
        v,
        m,
        engine.mass_flow_kg_s,
        engine.exhaust_velocity_m_s,
        NORMAL,
        sc.target.periapsis_altitude_m,
        sc.target.apoapsis_altitude_m,
        EARTH.radius_m,
        MU,
        xp,
    )


def fly_yaw_law(state):
    """Fly the law from ``state`` at 1 Hz through the Cartesian core to the scenario's cutoff.

    The inner loop runs once a second until ``t_b`` < 10 s, then holds ``thbar`` and flies the
    last yaw program on, as the mass-law policy does. Each 1 s step holds the thrust direction
    of the step's mid-point (pitch at the mid-point mass, the direction built at the predicted
    mid-point position ``r + v dt / 2``: built at the step's start it lags the local horizontal
    by ``omega dt / 2`` = 0.03 deg and the orbit misses by 190 m). Returns the state at cutoff
    and the burn time.
    """
    engine, vehicle = SCENARIO.vehicle.engine, SCENARIO.vehicle
    mdot = engine.mass_flow_kg_s
    st, t, next_update, terminal = tuple(float(x) for x in state), 0.0, 0.0, False
    thbar = theta0 = theta1 = psi0 = psi1 = t_update = 0.0
    while True:
        r, v, m = st[:3], st[3:6], st[6]
        if not terminal and t >= next_update - 1e-9:
            u = _update(r, v, m)
            terminal = u.t_b < TERMINAL_SWITCH_S
            thbar = u.thbar if (not terminal or u.t_b > 0.0) else thbar
            theta0, theta1, psi0, psi1, t_update = u.theta0, u.theta1, u.psi0, u.psi1, t
            next_update = math.floor(t + 1e-9) + 1.0
        pitch = thbar if terminal else thbar + theta0 + theta1 * (m - 0.5 * mdot)
        yaw = psi0 + psi1 * (t + 0.5 - t_update)
        mid = tuple(r[k] + 0.5 * v[k] for k in range(3))
        step = propagate_cartesian(
            st,
            1.0,
            thrust_n=engine.thrust_n,
            mass_flow_kg_s=mdot,
            dry_mass_kg=vehicle.dry_mass_kg,
            direction=thrust_direction(mid, NORMAL, pitch, yaw),
            local_frame=False,
            mu_m3_s2=MU,
            cutoff=SCENARIO.cutoff_rule,
        )
        st, t = tuple(step.state), t + step.elapsed_s
        if step.event:
            return st, t


def target_orbit():
    sc = SCENARIO
    return Target3D(
        sc.target.periapsis_radius_m(sc.body), sc.target.periapsis_speed_m_s(sc.body), NORMAL
    )


def optimum(state):
    engine = SCENARIO.vehicle.engine
    guess = guess_from_yaw_law(
        state,
        engine.mass_flow_kg_s,
        engine.exhaust_velocity_m_s,
        MU,
        EARTH.radius_m,
        target_orbit(),
    )
    return solve_optimal3d(state, engine.thrust_n, engine.mass_flow_kg_s, MU, target_orbit(), guess)


#: ``(out of plane deg, dog-leg yaw deg)`` with the measured wedge angle at cutoff (deg), and
#: the burn time over the in-plane flight of the law and of the optimum (s).
CASES = [
    pytest.param(0.0, 0.0, {"wedge": 0.0, "law": 0.0, "optimum": 0.0}, id="in-plane"),
    pytest.param(0.3, 0.0, {"wedge": 3.3e-4, "law": 0.2418, "optimum": 0.2403}, id="0.3deg-out"),
    pytest.param(
        0.0, 1.5, {"wedge": 3.4e-6, "law": 0.0559, "optimum": 0.0558}, id="1.5deg-dog-leg"
    ),
]


@pytest.fixture(scope="module")
def in_plane():
    """The law's and the optimum's burn times in the plane (s)."""
    state = _staging(0.0, 0.0)
    return fly_yaw_law(state)[1], optimum(state).burn_time_s


@pytest.mark.parametrize(("out_of_plane_deg", "yaw_deg", "measured"), CASES)
def test_flight_reaches_the_target_plane_and_orbit(out_of_plane_deg, yaw_deg, measured, in_plane):
    """The Falcon-9-like stage from staging beside a 51.6 deg plane into 200 km circular.

    Measured: wedge angle at cutoff 3.3e-4 deg (0.3 deg out of plane), 3.4e-6 deg (1.5 deg
    dog-leg), 0 in the plane (0.01 deg asserted); periapsis and apoapsis heights -18 / -3 m,
    -15 / -5 m, -14 / -5 m (the planar mass law's own -14 / -5 m; 0.1 km asserted). The plane
    change costs the law 0.2418 s (69.5 kg) and 0.0559 s (16.1 kg) of burn over its in-plane
    flight, the optimum 0.2403 s (69.1 kg) and 0.0558 s (16.0 kg) over its own: the linear yaw
    program pays within 0.7 % of the optimal plane change; the law's burn stays 0.0115 to
    0.0130 s (3.3 to 3.7 kg, 0.0036 %) above the optimum's in every case.
    """
    law_plane, optimum_plane = in_plane
    sc = SCENARIO
    state = _staging(math.radians(out_of_plane_deg), math.radians(yaw_deg))
    final, burn = fly_yaw_law(state)
    assert final[6] > sc.vehicle.dry_mass_kg
    wedge = math.degrees(_wedge_rad(final[:3], final[3:6], NORMAL))
    assert wedge < 0.01
    assert wedge <= 2.0 * measured["wedge"] + 1e-6
    radius = sc.target.periapsis_radius_m(sc.body)
    elements = state_to_elements(final[:3], final[3:6], MU)
    assert abs(elements.periapsis_radius_m - radius) < 100.0
    assert abs(elements.apoapsis_radius_m - radius) < 100.0
    best = optimum(state).burn_time_s
    law_cost, optimum_cost = burn - law_plane, best - optimum_plane
    assert law_cost == pytest.approx(measured["law"], abs=2e-3)
    assert optimum_cost == pytest.approx(measured["optimum"], abs=2e-3)
    assert optimum_cost - 1e-4 <= law_cost <= 1.01 * optimum_cost + 1e-3
    assert 0.0 < burn - best < 0.015


def test_the_program_nulls_the_out_of_plane_motion_it_models():
    """Integrating ``z'' = g_z + a(s) (psi0 + psi1 s)`` (constant ``g_z``, the law's mean
    gravity) over ``T`` with the solved program ends at ``z = v_z = 0`` (measured 1.6e-10 m and
    2.4e-12 m/s, 1e-6 asserted), on a whole burn and on its last 12 s."""
    ve, mu = 3412.7, MU
    for z, vz, radius, t_go, tau in (
        (33e3, 5.0, 6.45e6, 355.0, 430.0),
        (-40.0, 0.3, 6.57e6, 12.0, 80.0),
    ):
        psi0, psi1 = yaw_program(z, vz, radius, t_go, tau, ve, mu)
        g = -0.5 * mu * z / radius**3

        def rhs(s, y, psi0=psi0, psi1=psi1, g=g, tau=tau):
            return [y[1], g + ve / (tau - s) * (psi0 + psi1 * s)]

        end = solve_ivp(rhs, (0.0, t_go), [z, vz], rtol=1e-13, atol=1e-12).y[:, -1]
        assert abs(end[0]) < 1e-6 and abs(end[1]) < 1e-6
    assert yaw_program(10.0, 1.0, 6.5e6, 0.0, 400.0, ve, mu) == (0.0, 0.0)


def test_thrust_direction_has_the_pitch_and_the_out_of_plane_part_asked_for():
    """Unit length, ``asin(i_F . u_r)`` the pitch and ``i_F . n`` the sine of the yaw, to 1e-15,
    also 0.5 deg out of the plane."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        state = _staging(math.radians(rng.uniform(-0.5, 0.5)), 0.0, rng.uniform(0.0, 6.28))
        r = state[:3]
        pitch, yaw = rng.uniform(-0.5, 1.0), rng.uniform(-0.1, 0.1)
        d = np.array(thrust_direction(r, NORMAL, pitch, yaw))
        assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-15)
        assert d @ np.asarray(r) / np.linalg.norm(r) == pytest.approx(math.sin(pitch), abs=1e-15)
        assert d @ np.asarray(NORMAL) == pytest.approx(math.sin(yaw), abs=1e-15)


def test_a_batch_row_equals_the_state_solved_alone_bit_for_bit():
    """16 staging-like states (0 to 0.5 deg out of the plane, 0 to 2 deg of yaw, 200 s of
    mass spread): every field of the update, and the plane coordinates, equal as rows and as
    floats."""
    rng = np.random.default_rng(0)
    states = [
        _staging(math.radians(rng.uniform(-0.5, 0.5)), math.radians(rng.uniform(-2.0, 2.0)))
        for _ in range(16)
    ]
    mass = SCENARIO.vehicle.gross_mass_kg - rng.uniform(0.0, 200.0, 16) * 287.0
    r = tuple(np.array([s[k] for s in states]) for k in range(3))
    v = tuple(np.array([s[k + 3] for s in states]) for k in range(3))
    batch = _update(r, v, mass, ARRAY)
    coords = plane_coordinates(r, v, NORMAL, ARRAY)
    for i, s in enumerate(states):
        alone = _update(s[:3], s[3:6], float(mass[i]))
        assert list(alone) == [field[i] for field in batch]
        assert list(plane_coordinates(s[:3], s[3:6], NORMAL)) == [c[i] for c in coords]
