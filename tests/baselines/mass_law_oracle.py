"""Test-only oracle: the mass-law ascent guidance document, flown at high precision.

Written from the document alone, apart from ``ascent_gym.baselines.mass_law`` (nothing of it is
imported): no observation codec, no environment, no float32. The exact planar equations of
"Powered orbital motion" (polar form, which is what the document's flat-Earth equations with
their pseudo-forces are) are integrated by scipy's DOP853 at ``rtol = 1e-12``. The inner loop
runs at the document's 1 Hz, at t = 0, 1, 2, ... s from ignition, on the exact state; between
updates the pitch law ``theta = thbar + theta0 + theta1 m`` is evaluated continuously with the
current mass. Terminal guidance holds ``thbar`` from the update that found ``t_b < 10 s`` until
``v_h >= sqrt(mu k)``, where the engine is cut off (the event is located by the integrator).
The pitch is limited to +-90 deg, as the environment's actuator is.

The integrals are the document's 3-point Gauss-Legendre rules (its Implementation section), so
the oracle and the policy differ only in what the environment adds: the float32 observation,
RK4 steps and a pitch held over each control interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

_X = (-math.sqrt(0.6), 0.0, math.sqrt(0.6))
_W = (5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0)


def _gl3(f, a: float, b: float) -> float:
    """``int_a^b f`` by the document's 3-point rule."""
    half, mid = 0.5 * (b - a), 0.5 * (a + b)
    return half * sum(w * f(half * x + mid) for x, w in zip(_X, _W, strict=True))


def _gl3_double(f, a: float) -> float:
    """``int_0^a int_0^s f dt ds`` by the document's formula: a/2 (2 I_1 + 13/9 I_2 + 5/9 I_3)."""
    s1, s2, s3 = (0.5 * a * (x + 1.0) for x in _X)
    return (
        0.5
        * a
        * (2.0 * _gl3(f, 0.0, s1) + 13.0 / 9.0 * _gl3(f, s1, s2) + 5.0 / 9.0 * _gl3(f, s2, s3))
    )


def document_update(
    m0: float,
    mdot: float,
    ce: float,
    vh0: float,
    vv0: float,
    h0: float,
    hpe: float,
    hap: float,
    big_r: float,
    mu: float,
    burn_time: str = "final-pitch",
) -> tuple[float, float, float, float] | None:
    """``(t_b, thbar, theta0, theta1)`` by [1]-[6]; ``None`` once the target speed is reached."""
    rpe = big_r + hpe
    k = 2.0 / rpe - 2.0 / (2.0 * big_r + hpe + hap)
    dvh = math.sqrt(mu * k) - vh0
    if dvh <= 0.0:
        return None
    thbar, tb = 0.0, 0.0
    for _ in range(3):  # "three iterations of [1] and [2]"
        tb = m0 / mdot * (1.0 - math.exp(-dvh / (ce * math.cos(thbar))))  # [1]
        cth = math.cos(thbar)

        def centrifugal(t: float, cth: float = cth) -> float:
            vh = vh0 + ce * cth * math.log(m0 / (m0 - mdot * t))
            return vh * vh / rpe

        rhs2 = tb * mu / rpe**2 - vv0 - _gl3(centrifugal, 0.0, tb)
        thbar = math.atan(rhs2 / dvh)  # [2]
    cth, sth = math.cos(thbar), math.sin(thbar)
    if burn_time == "final-pitch":
        tb = m0 / mdot * (1.0 - math.exp(-dvh / (ce * cth)))

    def centrifugal_final(t: float) -> float:
        vh = vh0 + ce * cth * math.log(m0 / (m0 - mdot * t))
        return vh * vh / rpe

    rhs6 = (
        hpe
        - h0
        - tb * (vv0 + ce * sth)
        + tb * tb * mu / (2.0 * rpe**2)
        - dvh * math.tan(thbar) * (tb - m0 / mdot)
        - _gl3_double(centrifugal_final, tb)
    )
    theta0 = rhs6 / (0.5 * tb * dvh + ce * tb * cth - m0 / mdot * dvh)  # [6]
    theta1 = -theta0 * dvh / (mdot * ce * tb * cth)  # [5]
    return tb, thbar, theta0, theta1


@dataclass(frozen=True)
class OracleFlight:
    """End of an oracle flight (SI units)."""

    time_s: float
    radius_m: float
    radial_speed_m_s: float
    horizontal_speed_m_s: float
    mass_kg: float
    periapsis_error_m: float
    apoapsis_error_m: float
    updates: int
    termination: str


def fly_document(
    scenario,
    state: tuple[float, float, float, float, float],
    switch_s: float = 10.0,
    burn_time: str = "final-pitch",
    rtol: float = 1e-12,
) -> OracleFlight:
    """Fly ``scenario``'s vehicle (nominal engine) from the ignition ``state`` ``(r, phi, v_r, v_h,
    m)`` under the document's guidance; the height errors of the orbit at cutoff."""
    body, target, vehicle = scenario.body, scenario.target, scenario.vehicle
    mu, big_r = body.mu_m3_s2, body.radius_m
    thrust = vehicle.engine.thrust_n
    ce = vehicle.engine.exhaust_velocity_m_s
    mdot = thrust / ce
    hpe, hap = target.periapsis_altitude_m, target.apoapsis_altitude_m
    rpe, rap = big_r + hpe, big_r + hap
    v_target = math.sqrt(mu * (2.0 / rpe - 2.0 / (rpe + rap)))
    limit = 0.5 * math.pi
    r, _, vr, vh, m = state
    y = np.array([r, vr, vh, m])
    t, updates, terminal = 0.0, 0, False
    law = (0.0, 0.0, 0.0)

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        rr, vv, hh, mm = s
        thbar, th0, th1 = law
        theta = thbar if terminal else thbar + th0 + th1 * mm
        theta = min(max(theta, -limit), limit)
        a = thrust / mm
        return [
            vv,
            a * math.sin(theta) + hh * hh / rr - mu / (rr * rr),
            a * math.cos(theta) - hh * vv / rr,
            -mdot,
        ]

    def cutoff(_t: float, s: np.ndarray) -> float:
        return s[2] - v_target

    def empty(_t: float, s: np.ndarray) -> float:
        return s[3] - vehicle.dry_mass_kg

    cutoff.terminal, cutoff.direction = True, 1.0
    empty.terminal, empty.direction = True, -1.0
    termination = "running"
    while termination == "running":
        if not terminal:
            out = document_update(
                y[3], mdot, ce, y[2], y[1], y[0] - big_r, hpe, hap, big_r, mu, burn_time
            )
            updates += 1
            if out is None:
                terminal = True  # target speed already reached: hold the last thbar
            else:
                tb, thbar, th0, th1 = out
                terminal = tb < switch_s
                law = (thbar, th0, th1)
        end = t + 1.0 if not terminal else t + 1e5
        sol = solve_ivp(
            rhs,
            (t, end),
            y,
            method="DOP853",
            rtol=rtol,
            atol=[1e-6, 1e-9, 1e-9, 1e-9],
            events=(cutoff, empty),
        )
        t, y = float(sol.t[-1]), sol.y[:, -1]
        if sol.status == 1:
            termination = "cutoff" if sol.t_events[0].size else "propellant_exhausted"
        elif y[0] - big_r < 0.0:
            termination = "reentry"
    r, vr, vh = y[0], y[1], y[2]
    energy = 0.5 * (vr * vr + vh * vh) - mu / r
    a = -mu / (2.0 * energy)
    p = (r * vh) ** 2 / mu
    e = math.sqrt(max(1.0 - p / a, 0.0))
    return OracleFlight(
        time_s=t,
        radius_m=r,
        radial_speed_m_s=vr,
        horizontal_speed_m_s=vh,
        mass_kg=y[3],
        periapsis_error_m=a * (1.0 - e) - rpe,
        apoapsis_error_m=a * (1.0 + e) - rap,
        updates=updates,
        termination=termination,
    )
