"""The 3-D minimum-time optimum (``ascent_gym.baselines.optimal3d``) against what it must equal.

References: the planar optimum of ``ascent_gym.baselines.optimal`` (in the plane the problems
are the same), the direct method on the RK4 core (an independent discretisation and solver),
the extremal's own invariant and the orbital elements of its cutoff state. Each test says what
it measured.
"""

import math

import numpy as np
import pytest
from test_upfg_physics import INCLINATION, NODE, _staging  # tests/baselines
from test_yaw_law import MU, NORMAL, SCENARIO, optimum, target_orbit

from ascent_gym.baselines.optimal import solve_optimal
from ascent_gym.baselines.optimal3d import Target3D, solve_direct3d
from ascent_gym.envs.physics.bodies import EARTH
from ascent_gym.envs.physics.dynamics import PlanarState
from ascent_gym.envs.physics.orbits import state_to_elements

ENGINE = SCENARIO.vehicle.engine

#: ``(out of plane deg, dog-leg yaw deg)`` with the measured burn time of the optimum (s) and
#: its propellant over the in-plane optimum's (kg).
CASES = [
    pytest.param(0.0, 0.0, 355.032814, 0.0, id="in-plane"),
    pytest.param(0.3, 0.0, 355.273138, 69.08, id="0.3deg-out"),
    pytest.param(0.0, 1.5, 355.088628, 16.04, id="1.5deg-dog-leg"),
]
#: The in-plane optimum's burn time (s), the first case's.
IN_PLANE_BURN_S = 355.032814


def test_in_plane_the_optimum_is_the_planar_optimum():
    """From the falcon9-leo200 staging state in the target plane the 3-D shooting finds the
    planar optimum: burn times differ by 1.9e-11 s (1e-6 asserted), the initial pitch and
    radial costate by 7.5e-13 relative, and the yaw and cross costate stay at 3e-15 rad and
    1e-17 1/s."""
    state = _staging(0.0, 0.0)
    solution = optimum(state)
    r, v = np.array(state[:3]), np.array(state[3:6])
    radius = float(np.linalg.norm(r))
    radial_speed = float(r @ v) / radius
    planar_start = PlanarState(
        radius, 0.0, radial_speed, math.sqrt(v @ v - radial_speed**2), state[6]
    )
    pitch, yaw, radial, cross, burn = solution.unknowns
    target = target_orbit()
    planar = solve_optimal(
        planar_start,
        ENGINE.thrust_n,
        ENGINE.mass_flow_kg_s,
        MU,
        target.periapsis_radius_m,
        target.periapsis_speed_m_s,
        (pitch, radial, burn),
    )
    assert abs(solution.burn_time_s - planar.burn_time_s) < 1e-6
    assert pitch == pytest.approx(planar.initial_pitch_rad, rel=1e-9)
    assert radial == pytest.approx(planar.radial_costate, rel=1e-9)
    assert abs(yaw) < 1e-12 and abs(cross) < 1e-14


@pytest.mark.parametrize(("out_of_plane_deg", "yaw_deg", "burn_s", "extra_kg"), CASES)
def test_the_optimum_meets_the_target_plane_and_orbit_and_is_a_minimum(
    out_of_plane_deg, yaw_deg, burn_s, extra_kg
):
    """Cutoff state on the 200 km circle in the 51.6 deg plane (inclination and node to 1e-9
    rad, radius to 1 mm), ``lambda_0 > 0``. The plane change costs 0.2403 s (69.08 kg) from
    0.3 deg out of the plane and 0.0558 s (16.04 kg) for the 1.5 deg dog-leg over the in-plane
    optimum (355.0328 s); the optimal yaw starts at -7.8 and -3.4 deg."""
    state = _staging(math.radians(out_of_plane_deg), math.radians(yaw_deg))
    solution = optimum(state)
    assert solution.burn_time_s == pytest.approx(burn_s, abs=1e-5)
    assert solution.cost_multiplier > 0.0
    final = solution.final_state
    elements = state_to_elements(final[:3], final[3:6], MU)
    radius = target_orbit().periapsis_radius_m
    assert abs(elements.periapsis_radius_m - radius) < 1e-3
    assert abs(elements.apoapsis_radius_m - radius) < 1e-3
    assert elements.inclination_rad == pytest.approx(INCLINATION, abs=1e-9)
    assert elements.raan_rad == pytest.approx(NODE, abs=1e-9)
    extra = (solution.burn_time_s - IN_PLANE_BURN_S) * ENGINE.mass_flow_kg_s
    assert extra == pytest.approx(extra_kg, abs=0.01)


def test_the_costate_angular_momentum_is_conserved_along_the_extremal():
    """``r x lambda_r + v x lambda_v`` at 51 times of the 0.3 deg extremal: constant to 1e-10
    of its size and normal to ``n`` to 1e-10 (measured 1.9e-12 and 1.9e-12), the conservation
    that lets transversality be imposed at ``t = 0``."""
    y = optimum(_staging(math.radians(0.3), 0.0)).extremal[::40]
    moment = np.cross(y[:, 0:3], y[:, 6:9]) + np.cross(y[:, 3:6], y[:, 9:12])
    size = np.linalg.norm(moment[0])
    assert np.max(np.linalg.norm(moment - moment[0], axis=1)) < 1e-10 * size
    assert np.max(np.abs(moment @ np.array(NORMAL))) < 1e-10 * size


@pytest.mark.slow
@pytest.mark.parametrize(("out_of_plane_deg", "yaw_deg", "burn_s", "extra_kg"), CASES)
def test_direct_method_agrees_with_the_indirect(out_of_plane_deg, yaw_deg, burn_s, extra_kg):
    """Pitch and yaw piecewise linear on 20 segments, SLSQP on the RK4 core (256 steps), from
    the yaw law's first update: burn times above the indirect by 2.5e-5 s (in the plane),
    2.8e-5 s (0.3 deg) and 2.6e-5 s (1.5 deg dog-leg) (1e-2 s asserted), the cost of holding
    the angles over each RK4 step (it falls as the step squared); the directions at the nodes
    within 0.05 deg of the primer's (measured 0.012 deg). 8 to 15 s each."""
    state = _staging(math.radians(out_of_plane_deg), math.radians(yaw_deg))
    indirect = optimum(state)
    t_direct, times, pitch, yaw = solve_direct3d(
        state,
        ENGINE.thrust_n,
        ENGINE.mass_flow_kg_s,
        ENGINE.exhaust_velocity_m_s,
        MU,
        EARTH.radius_m,
        target_orbit(),
    )
    assert abs(t_direct - indirect.burn_time_s) < 1e-2
    assert t_direct >= indirect.burn_time_s - 1e-6
    for t, p, q in zip(times, pitch, yaw, strict=True):
        # The direct angles are against the local frame of the flown state; the indirect
        # trajectory's state at ``t`` stands in for it (they differ by metres).
        i = int(np.argmin(np.abs(indirect.times_s - t)))
        r, v = indirect.extremal[i, 0:3], indirect.extremal[i, 3:6]
        u_r = r / np.linalg.norm(r)
        normal = np.cross(r, v) / np.linalg.norm(np.cross(r, v))
        along = np.cross(normal, u_r)
        d = math.sin(p) * u_r + math.cos(p) * (math.cos(q) * along + math.sin(q) * normal)
        angle = math.acos(min(1.0, float(d @ indirect.direction_at(float(indirect.times_s[i])))))
        assert angle < math.radians(0.05)


@pytest.mark.parametrize(
    ("radius", "speed", "normal", "field"),
    [
        (0.0, 7.8e3, (0.0, 0.0, 1.0), "periapsis_radius_m"),
        (6.571e6, math.nan, (0.0, 0.0, 1.0), "periapsis_speed_m_s"),
        (6.571e6, 7.8e3, (0.0, 0.0, 2.0), "normal"),
    ],
)
def test_target_is_validated_naming_the_field(radius, speed, normal, field):
    with pytest.raises(ValueError, match=field):
        Target3D(radius, speed, normal)
