"""Monte Carlo campaigns: reproducibility, per-source physics, statistics, an ascent run."""

import dataclasses
import math

import numpy as np
import pytest

from ascent_gym.envs.physics.orbits import kepler_propagate, state_to_elements
from ascent_gym.envs.targeting.attitude import attitude_frame
from ascent_gym.envs.targeting.constraints import eccentricity_components
from ascent_gym.envs.targeting.dispersions import (
    Dispersions,
    DispersionSample,
    EngineErrors,
    apply_state_offset,
)
from ascent_gym.envs.targeting.flight import integrate_burn
from ascent_gym.envs.targeting.monte_carlo import (
    ELEMENTS,
    MonteCarloResult,
    SampleRecord,
    run_monte_carlo,
)
from ascent_gym.envs.task.ignition import plan_ignition
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.experiments.targeting.loi import nominal_solution

LOI_DISPERSIONS = SCENARIOS["loi-tmx66180"].dispersions


@pytest.fixture(scope="module")
def loi():
    """The 60 s lunar-orbit-insertion problem, its converged plan and derived figures."""
    problem, solution = nominal_solution(60.0)
    burn = problem.burn
    m0 = problem.coast_state.mass_kg
    c_e = burn.thrust_n / burn.mass_flow_kg_s
    propellant = burn.mass_flow_kg_s * burn.duration_s
    ign = solution.integrated.ignition_state
    return {
        "problem": problem,
        "solution": solution,
        "nominal": solution.integrated.elements,
        "mu": problem.mu_m3_s2,
        "c_e": c_e,
        "m0": m0,
        "propellant": propellant,
        # Ideal delta-v of the sized burn (754.7 m/s) and its derivative with respect to the
        # thrust factor at fixed duration: the propellant scales with the factor, so
        # d(dv)/df = c_e m_p / (m0 - m_p) = 864 m/s.
        "dv": c_e * math.log(m0 / (m0 - propellant)),
        "ddv_df": c_e * propellant / (m0 - propellant),
        "v_final": float(np.linalg.norm(solution.integrated.final_state[3:6])),
        "frame": attitude_frame(np.array(ign[:3]), np.array(ign[3:6])),
        "controls": np.array(
            [
                solution.ignition_time_s,
                solution.pitch_rad,
                solution.yaw_rad,
                solution.pitch_rate_rad_s,
            ]
        ),
    }


def _only(**kw) -> Dispersions:
    """Dispersions with only the named sources non-zero."""
    return Dispersions.from_sigmas(
        kw.get("position", (0.0, 0.0, 0.0)),
        kw.get("velocity", (0.0, 0.0, 0.0)),
        kw.get("thrust", 0.0),
        kw.get("pitch", 0.0),
        kw.get("yaw", 0.0),
    )


def _mc(loi, dispersions, n, seed=0, **kw):
    return run_monte_carlo(loi["problem"], loi["solution"], dispersions, n, seed, **kw)


# --- reproducibility -------------------------------------------------------------------------


def test_same_seed_reproduces_records(loi):
    a = _mc(loi, LOI_DISPERSIONS, 12, seed=5)
    b = _mc(loi, LOI_DISPERSIONS, 12, seed=5)
    assert a.records == b.records
    assert a.nominal == b.nominal
    assert [r.index for r in a.records] == list(range(12))
    assert a.bound_count == 12


def test_subset_rerun_matches_full_run(loi):
    full = _mc(loi, LOI_DISPERSIONS, 10, seed=5)
    sub = _mc(loi, LOI_DISPERSIONS, 10, seed=5, indices=[7, 3, 3])
    assert [r.index for r in sub.records] == [3, 7]
    assert sub.records[0] == full.records[3]
    assert sub.records[1] == full.records[7]
    # The draw of sample i does not depend on n_samples either.
    assert _mc(loi, LOI_DISPERSIONS, 50, seed=5, indices=[7]).records[0] == full.records[7]


def test_different_seeds_differ(loi):
    a = _mc(loi, LOI_DISPERSIONS, 5, seed=1)
    b = _mc(loi, LOI_DISPERSIONS, 5, seed=2)
    for ra, rb in zip(a.records, b.records, strict=True):
        assert ra.sample != rb.sample
        assert ra.elements["periapsis_radius_m"] != rb.elements["periapsis_radius_m"]
    # Samples within one run differ from each other as well.
    assert len({r.elements["semi_major_axis_m"] for r in a.records}) == 5


def test_zero_dispersion_equals_nominal_exactly(loi):
    mc = _mc(loi, Dispersions.none(), 8, seed=3)
    assert mc.bound_count == 8
    for rec in mc.records:
        assert rec.status == "ok"
        assert rec.elements == mc.nominal
    nominal = loi["nominal"]
    assert mc.nominal["periapsis_radius_m"] == nominal.periapsis_radius_m
    assert mc.nominal["inclination_rad"] == nominal.inclination_rad
    for stats in mc.statistics().values():
        assert stats["std"] == 0.0 and stats["p95_abs_dev"] == 0.0


# --- each error source alone -----------------------------------------------------------------


def test_thrust_factor_alone_changes_semi_major_axis_by_vis_viva(loi):
    """More thrust at fixed duration = more braking delta-v = lower orbit.

    dv changes by (f - 1) * 864 m/s (rocket equation); vis-viva at the final speed v gives
    da = 2 a^2 v d(v) / mu, with d(v) = -d(dv) for this retrograde burn.
    """
    mc = _mc(loi, _only(thrust=0.01), 20, seed=0)
    a0 = loi["nominal"].semi_major_axis_m
    expected_slope = -2.0 * a0**2 * loi["v_final"] / loi["mu"] * loi["ddv_df"]  # -2.96e6 m
    f = np.array([r.sample.engine.thrust_factor for r in mc.records])
    a = mc.values("semi_major_axis_m")
    assert mc.bound_count == 20
    assert np.ptp(f) > 0.02  # the draw spans several sigma of thrust
    # Sign: ordering by thrust factor is exactly reverse ordering by semi-major axis.
    np.testing.assert_array_equal(np.argsort(f), np.argsort(-a))
    hi, lo = int(np.argmax(f)), int(np.argmin(f))
    assert f[hi] > 1.0 > f[lo] and a[hi] < a0 < a[lo]
    # Magnitude: each sample's slope within 15 % of the vis-viva estimate (measured: 1-3 %; the
    # curvature of vis-viva over +-3 % thrust and the finite-burn geometry make the rest).
    slope = (a - a0) / (f - 1.0)
    np.testing.assert_allclose(slope, expected_slope, rtol=0.15)
    # In-plane burn (nominal yaw ~ 0): no inclination change.
    assert np.max(np.abs(mc.values("inclination_rad") - loi["nominal"].inclination_rad)) < 1e-9


def test_yaw_error_alone_tilts_plane_by_dv_over_v(loi):
    """The out-of-plane velocity dv sin(yaw) against the final in-plane speed v tilts the plane.

    The burn is 28 s after periapsis and the argument of periapsis is 0: it sits at the node,
    where the tilt is all inclination (cos of the argument of latitude ~ 1), so the estimate
    should hold to a few per cent, far inside the factor of 2 of an order-of-magnitude check.
    """
    mc = _mc(loi, _only(yaw=math.radians(0.2)), 20, seed=0)
    i0 = loi["nominal"].inclination_rad
    a0 = loi["nominal"].semi_major_axis_m
    yaw = np.array([r.sample.engine.yaw_error_rad for r in mc.records])
    di = mc.values("inclination_rad") - i0
    predicted = loi["dv"] * np.sin(yaw) / loi["v_final"]
    ratio = di / predicted
    assert np.all((ratio > 0.5) & (ratio < 2.0))
    np.testing.assert_allclose(ratio, 1.0, rtol=0.05)
    # Semi-major axis: only the in-plane cosine loss dv (1 - cos yaw), second order; allow 3x
    # its vis-viva effect (measured ~1.5x: the tilted plane also changes the burn geometry).
    da = mc.values("semi_major_axis_m") - a0
    quadratic = 2.0 * a0**2 * loi["v_final"] / loi["mu"] * loi["dv"] * (1.0 - np.cos(yaw))
    assert np.all(np.abs(da) <= 3.0 * quadratic + 1.0)
    # ...which is ~1e-3 of what 1 % of thrust does (30 km).
    assert (
        np.max(np.abs(da))
        < 1e-2 * 0.01 * abs(2.0 * a0**2 * loi["v_final"] / loi["mu"]) * (loi["ddv_df"])
    )
    # No engine draw other than yaw reached the flight.
    assert all(r.sample.engine.thrust_factor == 1.0 for r in mc.records)
    assert all(r.sample.engine.pitch_error_rad == 0.0 for r in mc.records)


def test_pitch_error_alone_changes_eccentricity_not_inclination(loi):
    """A pitch error tilts the ~retrograde thrust radially: dv_r = dv sin(dpitch).

    The transverse eccentricity component e_t = -r v_r v_t / mu then moves by ~dv sin / v; the
    radial component (the 0.43 m/s under-sizing of the budget, e_r = 6.6e-4) barely moves.
    """
    mc = _mc(loi, _only(pitch=math.radians(0.2)), 20, seed=0)
    nominal = loi["nominal"]
    fs = loi["solution"].integrated.final_state
    e_r0, e_t0 = eccentricity_components(np.array(fs[:3]), np.array(fs[3:6]), loi["mu"])
    pitch = np.array([r.sample.engine.pitch_error_rad for r in mc.records])
    assert mc.bound_count == 20
    di = mc.values("inclination_rad") - nominal.inclination_rad
    assert np.max(np.abs(di)) < 1e-6
    # |e| from the rotated radial kick; 25 % covers the small e_r shift (measured 5 %).
    e_pred = np.hypot(e_r0, e_t0 + loi["dv"] * np.sin(pitch) / loi["v_final"])
    np.testing.assert_allclose(mc.values("eccentricity"), e_pred, rtol=0.25)
    assert mc.values("eccentricity").max() > 2.0 * nominal.eccentricity
    # Periapsis moves by kilometres (a de with a = 2430 km), far beyond the 10 m tolerance.
    drp = mc.values("periapsis_radius_m") - nominal.periapsis_radius_m
    assert np.max(np.abs(drp)) > 1000.0


@pytest.mark.parametrize("dpitch", [1e-3, -3e-3])
def test_pitch_error_moves_transverse_eccentricity(loi, dpitch):
    """Same check, component-wise, on ``fly`` as ``run_monte_carlo`` calls it."""
    mu = loi["mu"]
    nominal = loi["solution"].integrated.final_state
    e_r0, e_t0 = eccentricity_components(np.array(nominal[:3]), np.array(nominal[3:6]), mu)
    integrated = integrate_burn(
        loi["problem"], loi["controls"], frame=loi["frame"], pointing_error_rad=(dpitch, 0.0)
    )
    fs = integrated.final_state
    e_r, e_t = eccentricity_components(np.array(fs[:3]), np.array(fs[3:6]), mu)
    # Nominal pitch 180.9 deg: a positive error turns the thrust down, v_r falls, e_t rises.
    assert e_t - e_t0 == pytest.approx(loi["dv"] * math.sin(dpitch) / loi["v_final"], rel=0.1)
    assert abs(e_r - e_r0) < 0.2 * abs(e_t - e_t0)
    assert integrated.elements.inclination_rad == pytest.approx(
        loi["nominal"].inclination_rad, abs=1e-9
    )


def test_radial_position_error_alone_moves_periapsis(loi):
    """A radial staging error reaches ignition through the coast and shifts the final periapsis.

    Reference: the same burn translated to the dispersed ignition state (the nominal burn's
    position and velocity changes added to the dispersed coast's ignition state), whose orbit
    is computed independently here. It ignores only the gravity-gradient difference over the
    60 s burn: agreement within 25 % (measured ~5 %), same sign (+0.8 m of periapsis per m).
    """
    problem, solution, mu = loi["problem"], loi["solution"], loi["mu"]
    mc = _mc(loi, _only(position=(1000.0, 0.0, 0.0)), 20, seed=0)
    ign = solution.integrated.ignition_state
    dr_burn = np.array(solution.integrated.final_state[:3]) - np.array(ign[:3])
    dv_burn = np.array(solution.integrated.final_state[3:6]) - np.array(ign[3:6])
    rp0 = loi["nominal"].periapsis_radius_m
    radial = []
    for rec in mc.records:
        off = np.array(rec.sample.state_offset)
        assert np.all(np.abs(off[1:]) < 1e-9)  # nothing but the radial axis is dispersed
        assert rec.sample.engine == EngineErrors()
        radial.append(off[0])
        coast = apply_state_offset(problem.coast_state, off)
        r, v = kepler_propagate(
            np.array(coast[:3]), np.array(coast[3:6]), solution.ignition_time_s, mu
        )
        pred = state_to_elements(r + dr_burn, v + dv_burn, mu).periapsis_radius_m - rp0
        got = rec.elements["periapsis_radius_m"] - rp0
        assert np.sign(got) == np.sign(pred) == np.sign(off[0])
        assert got == pytest.approx(pred, rel=0.25)
    assert np.std(radial, ddof=1) == pytest.approx(1000.0, rel=0.4)  # 20 samples of sigma 1 km
    # Position errors alone leave the inclination alone (radial stays in the plane).
    assert np.max(np.abs(mc.values("inclination_rad") - loi["nominal"].inclination_rad)) < 1e-9


# --- statistics ------------------------------------------------------------------------------


def test_statistics_match_numpy(loi):
    mc = _mc(loi, LOI_DISPERSIONS, 25, seed=9)
    stats = mc.statistics()
    assert set(stats) == set(ELEMENTS)
    for name in ELEMENTS:
        x = mc.values(name)
        assert x.shape == (25,)
        s = stats[name]
        assert s["mean"] == pytest.approx(np.mean(x), rel=1e-15)
        assert s["std"] == pytest.approx(np.std(x, ddof=1), rel=1e-12)
        for key, q in (("p05", 5), ("p50", 50), ("p95", 95)):
            assert s[key] == pytest.approx(np.percentile(x, q), rel=1e-15)
        assert s["min"] == x.min() and s["max"] == x.max()
        dev = np.abs(x - mc.nominal[name])
        assert s["p95_abs_dev"] == pytest.approx(np.percentile(dev, 95), rel=1e-12)
        # Relative to the nominal, not to the sample mean.
        assert s["p95_abs_dev"] != pytest.approx(np.percentile(np.abs(x - x.mean()), 95), rel=1e-9)
    cov = mc.covariance()
    assert cov.shape == (5, 5)
    np.testing.assert_allclose(
        np.sqrt(np.diag(cov)), [stats[n]["std"] for n in ELEMENTS], rtol=1e-10
    )
    sub = mc.covariance(("periapsis_radius_m", "apoapsis_radius_m"))
    assert sub.shape == (2, 2)
    assert mc.covariance(("eccentricity",)).shape == (1, 1)
    # r_p + r_a = 2a exactly, so their covariance sums to 4 var(a).
    assert sub.sum() == pytest.approx(4.0 * stats["semi_major_axis_m"]["std"] ** 2, rel=1e-6)


def _record(i, status, value):
    elements = dict.fromkeys(ELEMENTS, value)
    return SampleRecord(i, status, elements, DispersionSample((0.0,) * 6, EngineErrors()))


def test_values_and_statistics_use_bound_samples_only():
    nominal = dict.fromkeys(ELEMENTS, 1.0)
    recs = (
        _record(0, "ok", 2.0),
        _record(1, "escape", 50.0),
        _record(2, "ok", 4.0),
        _record(3, "trajectory falls below the surface", math.nan),
    )
    mc = MonteCarloResult(0, recs, nominal, Dispersions.none())
    assert mc.bound_count == 2
    np.testing.assert_array_equal(mc.values("eccentricity"), [2.0, 4.0])
    s = mc.statistics()["eccentricity"]
    assert s["mean"] == 3.0 and s["std"] == pytest.approx(math.sqrt(2.0))
    assert s["p95_abs_dev"] == pytest.approx(np.percentile([1.0, 3.0], 95))
    one = MonteCarloResult(0, recs[:1], nominal, Dispersions.none()).statistics()
    assert one["eccentricity"]["std"] == 0.0 and one["eccentricity"]["mean"] == 2.0
    empty = MonteCarloResult(0, recs[1:2], nominal, Dispersions.none()).statistics()
    assert all(math.isnan(v) for v in empty["eccentricity"].values())


def test_unconverged_plan_and_bad_counts_rejected(loi):
    problem, solution = loi["problem"], loi["solution"]
    bad = dataclasses.replace(solution, converged=False, reason="maximum iterations reached")
    with pytest.raises(ValueError, match="converged"):
        run_monte_carlo(problem, bad, LOI_DISPERSIONS, 5)
    for n in (0, -3):
        with pytest.raises(ValueError, match="n_samples"):
            run_monte_carlo(problem, solution, LOI_DISPERSIONS, n)
    for idx in ([10], [-1], [2, 11]):
        with pytest.raises(ValueError, match=r"outside 0\.\.9"):
            run_monte_carlo(problem, solution, LOI_DISPERSIONS, 10, indices=idx)


# --- an ascent campaign ----------------------------------------------------------------------


def test_sivb_ascent_campaign_spread():
    """S-IVB-like first burn with the preset's staging and engine dispersions, 30 samples.

    Expected periapsis spread: the 0.1 deg pitch error on the ~850 m/s burn gives a radial
    velocity error of ~1.5 m/s at cutoff, the 1 m/s radial staging error adds in quadrature; the
    horizontal-speed cutoff absorbs the thrust and along-track errors. With e = dv_r / v and
    r_p = a (1 - e), sigma(r_p) ~ a sigma(e) ~ 1.5 km (measured 1.4 km): accepted within a
    factor of 3 either way. A near-circular orbit's periapsis can only fall when e grows, so the
    mean shift is negative.
    """
    sc = SCENARIOS["sivb-parking185"]
    plan = plan_ignition(sc)
    mc = run_monte_carlo(plan.problem, plan.result, sc.dispersions, 30, base_seed=0)
    assert mc.bound_count == 30
    assert all(r.status == "ok" for r in mc.records)
    burn = plan.problem.burn
    m0 = plan.problem.coast_state.mass_kg
    c_e = burn.thrust_n / burn.mass_flow_kg_s
    dv = c_e * math.log(m0 / (m0 - burn.mass_flow_kg_s * plan.burn_time_s))
    assert 700.0 < dv < 1000.0
    a = mc.nominal["semi_major_axis_m"]
    v_circ = math.sqrt(sc.body.mu_m3_s2 / a)
    sigma_vr = math.hypot(dv * sc.dispersions.pitch_sigma_rad, 1.0)
    estimate = a * sigma_vr / v_circ
    stats = mc.statistics()["periapsis_radius_m"]
    assert estimate / 3.0 < stats["std"] < 3.0 * estimate
    assert stats["p95_abs_dev"] < 3.0 * 3.0 * estimate
    assert np.mean(mc.values("periapsis_radius_m")) < mc.nominal["periapsis_radius_m"]
    # The eccentricity spread is the same figure seen directly.
    assert sigma_vr / v_circ / 3.0 < mc.statistics()["eccentricity"]["std"] < 3 * sigma_vr / v_circ


# --- bug isolation ---------------------------------------------------------------------------


def test_low_thrust_sample_limited_by_propellant_not_by_nominal_burn_time():
    """A 7 % low-thrust Falcon-9-like sample needs ~380 s of burn, within its propellant.

    ``max_duration_s`` is the propellant load at the *nominal* mass flow (374 s). At a mass
    flow 0.93x the load lasts 374 / 0.93 = 402 s; the cutoff is reached at ~380 s with ~7 t
    still in the tanks. ``fly`` keeps the 374 s limit and reports "cutoff rule not met within the
    available propellant" after burning only 100 of 107.5 t. (Conversely a high-thrust sample
    could burn past its load.)
    """
    sc = SCENARIOS["falcon9-leo200"]
    plan = plan_ignition(sc)
    res = plan.result
    ign = res.integrated.ignition_state
    frame = attitude_frame(np.array(ign[:3]), np.array(ign[3:6]))
    controls = np.array([res.ignition_time_s, res.pitch_rad, res.yaw_rad, res.pitch_rate_rad_s])
    factor = 0.93
    integrated = integrate_burn(plan.problem, controls, frame=frame, thrust_factor=factor)
    burned = plan.problem.burn.mass_flow_kg_s * factor * integrated.burn_duration_s
    loaded = sc.vehicle.gross_mass_kg - sc.vehicle.dry_mass_kg
    assert integrated.feasible or burned >= loaded * (1.0 - 1e-9), (
        integrated.reason,
        burned,
        loaded,
    )
