"""Dispersions: the Monte Carlo mode of NASA TM-X-66180 (Barbieri & Wyatt 1972).

"The covariance matrix associated with an estimate of the state of the spacecraft is assumed to
be available and furthermore ... the standard deviations associated with the thrust magnitude
error and two pointing errors are known. [The algorithm] diagonalizes the state covariance
matrix and then samples from this matrix and the diagonal covariance matrix associated with the
engine." Each sample is flown with the nominal targeted attitude, never re-targeted.

Conventions
-----------
* The state covariance is 6 x 6, of the coast state (the scenario's initial state), in the local
  frame there: position along (radial, along-track, cross-track), m, then velocity along the
  same axes, m/s. Along-track is ``h_hat x r_hat`` (prograde horizontal), cross-track ``h_hat``.
* It is diagonalised once (``numpy.linalg.eigh``); a sample is ``V diag(sqrt(lambda)) z`` with
  ``z`` standard normal, i.e. drawn in the principal axes and rotated back.
* Engine errors: thrust factor ``1 + sigma_F z`` (mass flow scales with it, exhaust velocity
  fixed), and pitch and yaw pointing errors ``sigma z`` added to the commanded attitude.
* Draw order per sample, always all nine normals (so a zero sigma leaves the other draws
  unchanged): six state, then thrust, pitch, yaw.
* Seeding, the one scheme of the project: sample ``i`` of a run with base seed ``s`` draws from
  the generator that ``env.reset(seed=episode_seed(s, i))`` gives the environment
  (:func:`sample_generator`), so the Monte Carlo's sample ``i``, the evaluation protocol's
  episode ``i`` and an env reset with that seed draw the same dispersions. A run of N samples
  is reproducible and any subset can be re-run alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ascent_gym.envs.physics.dynamics import CartesianState
from ascent_gym.envs.physics.validation import require_range

STATE_AXES = (
    "radial_m",
    "along_track_m",
    "cross_track_m",
    "radial_m_s",
    "along_track_m_s",
    "cross_track_m_s",
)


@dataclass(frozen=True)
class Dispersions:
    """Error model of one scenario.

    Parameters
    ----------
    state_covariance : tuple of tuple of float
        6 x 6 covariance of the coast state in the local frame (see the module docstring),
        units m^2, m^2/s, m^2/s^2. Must be symmetric positive semi-definite.
    thrust_sigma_fraction : float
        1-sigma relative error of the thrust magnitude.
    pitch_sigma_rad, yaw_sigma_rad : float
        1-sigma pointing errors, rad.
    """

    state_covariance: tuple[tuple[float, ...], ...]
    thrust_sigma_fraction: float
    pitch_sigma_rad: float
    yaw_sigma_rad: float

    def __post_init__(self) -> None:
        try:  # numbers only: np.array(..., dtype=float) would also parse "1e4" or take True
            numeric = all(
                isinstance(x, int | float | np.integer | np.floating)
                and not isinstance(x, bool | np.bool_)
                for row in self.state_covariance
                for x in row
            )
            cov = np.array(self.state_covariance, dtype=float)
        except (TypeError, ValueError, OverflowError):
            numeric = False
        if not numeric:
            text = " ".join(repr(self.state_covariance).split())
            raise ValueError(
                f"Dispersions.state_covariance must be a 6 x 6 table of numbers, got {text[:120]}"
            )
        if cov.shape != (6, 6):
            raise ValueError(f"Dispersions.state_covariance must be 6 x 6, got shape {cov.shape}")
        if not np.all(np.isfinite(cov)):
            raise ValueError("Dispersions.state_covariance must be finite")
        scale = max(float(np.max(np.abs(cov))), 1e-300)
        if not np.allclose(cov, cov.T, rtol=1e-12, atol=1e-12 * scale):
            raise ValueError(
                "Dispersions.state_covariance is not symmetric positive semi-definite: it is "
                f"not symmetric (max |C - C^T| = {float(np.max(np.abs(cov - cov.T))):.3g})"
            )
        smallest = float(np.linalg.eigvalsh(cov).min())
        if smallest < -1e-12 * scale:
            raise ValueError(
                "Dispersions.state_covariance is not symmetric positive semi-definite: smallest "
                f"eigenvalue {smallest:.3g}"
            )
        # Sequences become tuples of floats (lists, numpy arrays, ints are accepted), so the
        # dataclass hashes and the ignition-plan cache can key on a scenario built in Python.
        object.__setattr__(self, "state_covariance", tuple(map(tuple, cov.tolist())))
        require_range("Dispersions", "thrust_sigma_fraction", self.thrust_sigma_fraction, 0.0, 0.2)
        require_range("Dispersions", "pitch_sigma_rad", self.pitch_sigma_rad, 0.0, 0.2)
        require_range("Dispersions", "yaw_sigma_rad", self.yaw_sigma_rad, 0.0, 0.2)

    @classmethod
    def from_sigmas(
        cls,
        position_sigma_m: tuple[float, float, float],
        velocity_sigma_m_s: tuple[float, float, float],
        thrust_sigma_fraction: float,
        pitch_sigma_rad: float,
        yaw_sigma_rad: float,
    ) -> Dispersions:
        """Uncorrelated state errors given as 1-sigma values per local axis."""
        sig = [float(s) for s in (*position_sigma_m, *velocity_sigma_m_s)]
        cov = tuple(tuple(sig[i] ** 2 if i == j else 0.0 for j in range(6)) for i in range(6))
        return cls(cov, float(thrust_sigma_fraction), float(pitch_sigma_rad), float(yaw_sigma_rad))

    @classmethod
    def none(cls) -> Dispersions:
        """No dispersion at all."""
        return cls.from_sigmas((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)

    @cached_property
    def principal_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Standard deviations along the principal axes and the axes (columns), from ``eigh``."""
        values, vectors = np.linalg.eigh(np.array(self.state_covariance, dtype=float))
        return np.sqrt(np.clip(values, 0.0, None)), vectors


@dataclass(frozen=True)
class EngineErrors:
    """One realisation of the engine errors."""

    thrust_factor: float = 1.0
    pitch_error_rad: float = 0.0
    yaw_error_rad: float = 0.0


@dataclass(frozen=True)
class DispersionSample:
    """One Monte Carlo draw: state offset in the local frame (6,) and engine errors."""

    state_offset: tuple[float, float, float, float, float, float]
    engine: EngineErrors


def episode_seed(base_seed: int, index: int) -> int:
    """The reset seed of episode (or sample) ``index`` of a run seeded ``base_seed``.

    It depends on the base seed and the index only, so a campaign that grows keeps its old
    episodes and any one of them can be flown alone.
    """
    return int(np.random.SeedSequence(base_seed, spawn_key=(index,)).generate_state(1)[0])


def seeded_generator(seed: int) -> np.random.Generator:
    """The generator an environment reset with ``seed`` draws from (Gymnasium's ``np_random``)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))


def sample_generator(base_seed: int, index: int) -> np.random.Generator:
    """Generator of sample ``index`` of a run seeded with ``base_seed`` (the one scheme)."""
    return seeded_generator(episode_seed(base_seed, index))


def draw(dispersions: Dispersions, rng: np.random.Generator) -> DispersionSample:
    """Draw one sample (nine standard normals, in the documented order)."""
    z = rng.standard_normal(9)
    sigma, axes = dispersions.principal_axes
    offset = axes @ (sigma * z[:6])
    engine = EngineErrors(
        thrust_factor=1.0 + dispersions.thrust_sigma_fraction * float(z[6]),
        pitch_error_rad=dispersions.pitch_sigma_rad * float(z[7]),
        yaw_error_rad=dispersions.yaw_sigma_rad * float(z[8]),
    )
    return DispersionSample(tuple(float(x) for x in offset), engine)  # type: ignore[arg-type]


def local_frame(state: CartesianState | tuple[float, ...]) -> np.ndarray:
    """Rows: unit radial, along-track and cross-track vectors of a state (3 x 3)."""
    r = np.array(state[:3], dtype=float)
    v = np.array(state[3:6], dtype=float)
    r_hat = r / np.linalg.norm(r)
    h = np.cross(r, v)
    n_hat = h / np.linalg.norm(h)
    return np.array([r_hat, np.cross(n_hat, r_hat), n_hat])


def apply_state_offset(
    state: CartesianState, offset: tuple[float, ...] | np.ndarray
) -> CartesianState:
    """Add a local-frame offset (6,) to a Cartesian state."""
    frame = local_frame(state)
    d = np.asarray(offset, dtype=float)
    if d.shape != (6,) or not np.all(np.isfinite(d)):
        raise ValueError(f"state offset must be 6 finite numbers, got {offset!r}")
    r = np.array(state[:3]) + frame.T @ d[:3]
    v = np.array(state[3:6]) + frame.T @ d[3:]
    return CartesianState(*r, *v, state[6])
