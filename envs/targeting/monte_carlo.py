"""Monte Carlo campaigns of a targeted burn: the report's Monte Carlo mode.

The targeting iteration runs once; every sample is integrated with that nominal plan (ignition time,
inertial attitude, pitch rate) from a dispersed coast state, with its own thrust and pointing
errors (:mod:`ascent_gym.envs.targeting.dispersions`). Samples are independent and individually
seeded, so
``indices=`` re-runs any subset exactly.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ascent_gym.envs.physics.validation import require_positive_int
from ascent_gym.envs.targeting.attitude import attitude_frame
from ascent_gym.envs.targeting.dispersions import (
    Dispersions,
    DispersionSample,
    apply_state_offset,
    draw,
    sample_generator,
)
from ascent_gym.envs.targeting.flight import IntegratedBurn, integrate_burn
from ascent_gym.envs.targeting.problem import TargetingProblem, TargetingResult

#: Achieved quantities recorded per sample (SI units).
ELEMENTS = (
    "periapsis_radius_m",
    "apoapsis_radius_m",
    "eccentricity",
    "inclination_rad",
    "semi_major_axis_m",
)


def achieved_elements(integrated: IntegratedBurn) -> dict[str, float]:
    """The :data:`ELEMENTS` of an integrated burn (NaN if it has no orbit)."""
    el = integrated.elements
    if el is None:
        return dict.fromkeys(ELEMENTS, math.nan)
    return {
        "periapsis_radius_m": el.periapsis_radius_m,
        "apoapsis_radius_m": el.apoapsis_radius_m,
        "eccentricity": el.eccentricity,
        "inclination_rad": el.inclination_rad,
        "semi_major_axis_m": el.semi_major_axis_m,
    }


@dataclass(frozen=True)
class SampleRecord:
    """One integrated sample: index, ``"ok"`` / ``"escape"`` / a failure reason, elements, draw."""

    index: int
    status: str
    elements: dict[str, float]
    sample: DispersionSample


@dataclass(frozen=True)
class MonteCarloResult:
    """Per-sample records and the nominal (undispersed) outcome."""

    base_seed: int
    records: tuple[SampleRecord, ...]
    nominal: dict[str, float]
    dispersions: Dispersions = field(repr=False)

    @property
    def bound_count(self) -> int:
        """Samples that ended in a closed orbit."""
        return sum(r.status == "ok" for r in self.records)

    def values(self, name: str) -> np.ndarray:
        """Achieved ``name`` over the samples that ended in a closed orbit."""
        return np.array([r.elements[name] for r in self.records if r.status == "ok"])

    def statistics(self) -> dict[str, dict[str, float]]:
        """Summary statistics per element.

        Mean, standard deviation, 5th/50th/95th percentiles, min, max, and the 95th percentile
        of the absolute deviation from the nominal value.
        """
        out: dict[str, dict[str, float]] = {}
        for name in ELEMENTS:
            x = self.values(name)
            if x.size == 0:
                out[name] = dict.fromkeys(
                    ("mean", "std", "p05", "p50", "p95", "min", "max", "p95_abs_dev"), math.nan
                )
                continue
            out[name] = {
                "mean": float(x.mean()),
                "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
                "p05": float(np.percentile(x, 5)),
                "p50": float(np.percentile(x, 50)),
                "p95": float(np.percentile(x, 95)),
                "min": float(x.min()),
                "max": float(x.max()),
                "p95_abs_dev": float(np.percentile(np.abs(x - self.nominal[name]), 95)),
            }
        return out

    def covariance(self, names: tuple[str, ...] = ELEMENTS) -> np.ndarray:
        """Sample covariance of the achieved ``names`` (closed orbits only)."""
        data = np.array([self.values(n) for n in names])
        return np.atleast_2d(np.cov(data))


def run_monte_carlo(
    problem: TargetingProblem,
    solution: TargetingResult,
    dispersions: Dispersions,
    n_samples: int,
    base_seed: int = 0,
    indices: Iterable[int] | None = None,
) -> MonteCarloResult:
    """Fly ``n_samples`` dispersed samples (or just ``indices``) with the nominal plan.

    Raises
    ------
    ValueError
        If the solution did not converge (a Monte Carlo run about an unconverged plan would
        report dispersions about the wrong point), or the sample count is not positive.
    """
    if not solution.converged:
        raise ValueError(f"Monte Carlo needs a converged plan; targeting says: {solution.reason}")
    require_positive_int("n_samples", n_samples)
    ign = solution.integrated.ignition_state
    frame = attitude_frame(np.array(ign[:3]), np.array(ign[3:6]))
    controls = np.array(
        [solution.ignition_time_s, solution.pitch_rad, solution.yaw_rad, solution.pitch_rate_rad_s]
    )
    chosen = range(n_samples) if indices is None else sorted(set(indices))
    records = []
    for i in chosen:
        if not 0 <= i < n_samples:
            raise ValueError(f"sample index {i} outside 0..{n_samples - 1}")
        smp = draw(dispersions, sample_generator(base_seed, i))
        coast = apply_state_offset(problem.coast_state, smp.state_offset)
        integrated = integrate_burn(
            problem,
            controls,
            coast_state=coast,
            frame=frame,
            thrust_factor=smp.engine.thrust_factor,
            pointing_error_rad=(smp.engine.pitch_error_rad, smp.engine.yaw_error_rad),
        )
        elements = achieved_elements(integrated)
        if not integrated.feasible:
            status = integrated.reason
        elif elements["eccentricity"] >= 1.0:
            status = "escape"
        else:
            status = "ok"
        records.append(SampleRecord(i, status, elements, smp))
    return MonteCarloResult(
        base_seed, tuple(records), achieved_elements(solution.integrated), dispersions
    )
