"""The open-loop targeted burn: the finite-burn targeter's plan played back as steering.

The plan (:func:`ascent_gym.envs.ignition.plan_ignition`) holds the thrust vector at an attitude
that turns at a constant rate in inertial space (NASA TM-X-66180's options (iii)/(iv)), chosen
once from the nominal state. Played back, it ignores everything the vehicle senses except where
it is: measured from the local horizontal, the planned inertial direction gains the downrange
angle travelled. Under dispersions it shows what closed-loop guidance buys. The environment's
policy wrapper (observation in, action out) is added with the environment; this module owns the
steering law in physical units.
"""

from __future__ import annotations

from ascent_gym.envs.ignition import IgnitionPlan, plan_ignition
from ascent_gym.envs.scenarios import Scenario


class OpenLoopBurn:
    """Pitch command of the planned open-loop burn of a scenario.

    Parameters
    ----------
    scenario : Scenario
        An ascent scenario; its plan is targeted once (cached).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.plan: IgnitionPlan = plan_ignition(scenario)

    def pitch_rad(
        self,
        time_since_ignition_s: float,
        downrange_since_ignition_rad: float,
        angular_rate_rad_s: float,
        interval_s: float,
    ) -> float:
        """Pitch above the local horizontal to hold over the interval starting now.

        The planned direction is evaluated at the interval's mid-point, the zero-order hold the
        targeter itself integrated: the downrange angle there is extrapolated with the current
        angular rate ``v_h / r``.
        """
        mid = 0.5 * interval_s
        return self.plan.open_loop_pitch_rad(
            time_since_ignition_s + mid, downrange_since_ignition_rad + angular_rate_rad_s * mid
        )
