"""``mrac-output``: output-feedback model-reference adaptive yaw control (thesis chapter 5).

Uses only the heading psi and the reference information of the ``"output"`` observation.
Filters (5.6)-(5.7) with ``A_0`` the 2x2 shift (``Lambda(z) = z^2``): ``w_1(k) = (u(k-2),
u(k-1))``, ``w_2a(k) = (y(k-2), y(k-1))``. Law (5.14) ``beta(k) = theta(k)^T omega(k)`` with
``omega(k) = (w_1, w_2a, y(k), y_m[(k+1)T] = r_cmd(k), 1)`` (5.15); augmented error
(5.19)-(5.20) and normalized-gradient update (5.22) with ``m^2 = 1 + omega(k-1)^T omega(k-1) +
xi(k)^2`` (:func:`baselines.adaptive_common.mrac_gradient_step`).

Ideal parameters ``theta* = (theta1* (2), theta2* (3), theta3*, theta4*)`` (thesis order,
:attr:`theta_star`) from the env's *nominal* sampled-data model by (5.9)-(5.13)
(:func:`baselines.adaptive_common.output_feedback_matching`); ``theta(0) = (1 - u) theta*``,
``rho(0) = (1 - u) rho*``, ``rho* = k_p``. Defaults of section 5.3: ``Gamma = 0.0001 (2/k_p°)
I_7``, ``gamma = 0.002``, ``k_p° = 0.08``.

The bias is returned as ``beta / max_bias``; the *applied* (clipped) bias feeds the filter
``w_1`` and the error signal ``xi``, so controller and plant agree when saturated.

Diagnostics after an episode: ``policy.history`` -> ``{key: (steps, n, ...)}`` with keys
``theta`` (7), ``rho``, ``epsilon``, ``xi``, ``error`` (psi - y_m), ``beta`` (computed, rad),
``saturated``, ``step``; ``policy.diagnostics`` counts ``saturation_events``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from auv_envs.models.bauv import SampledDataModel
from baselines.adaptive_common import (
    OUTPUT_FIELDS,
    DirectMRAC,
    output_feedback_matching,
)
from baselines.base import ControllerState

__all__ = ["MRACOutput"]


class MRACOutput(DirectMRAC):
    """Output-feedback MRAC (ch. 5); design keywords below, SI units / radians.

    Args:
        uncertainty: ``u`` in (-1, 1): ``theta(0) = (1 - u) theta*``, ``rho(0) = (1 - u) rho*``.
        gain_fraction: ``c`` in ``Gamma = c (2 / kp_bound) I_7`` (section 5.3: 0.0001).
        kp_bound: ``k_p°`` >= the nominal ``|k_p|``.
        rho_gain: ``gamma`` in (0, 2) (section 5.3: 0.002).
        record_history: keep :attr:`history`.
    """

    required_fields = OUTPUT_FIELDS
    name = "mrac-output"
    #: Environment keywords this policy needs (read by baselines.evaluate when it builds the env).
    env_kwargs = {"observation": "output"}

    def __init__(
        self,
        env: gym.Env,
        uncertainty: float = 0.0,
        gain_fraction: float = 0.0001,
        kp_bound: float = 0.08,
        rho_gain: float = 0.002,
        record_history: bool = True,
    ) -> None:
        super().__init__(env, uncertainty, gain_fraction, kp_bound, rho_gain, record_history)

    def ideal_parameters(self, sd: SampledDataModel) -> np.ndarray:
        """(theta1* (2), theta2* (3), theta3*, theta4*) by model matching, (5.9)-(5.13)."""
        return output_feedback_matching(sd)

    def initial_state(self, n: int) -> ControllerState:
        scale = 1.0 - self.uncertainty
        return {
            "theta": np.tile(scale * self.theta_star, (n, 1)),
            "rho": np.full(n, scale * self.rho_star),
            # omega(k-1) = (u(k-3), u(k-2), y(k-3), y(k-2), y(k-1), r(k-1), 1), zero before k = 0; the
            # filter states (5.6)-(5.7) of omega(k) are shifted out of it (applied biases).
            "omega_prev": np.zeros((n, 7)),
            "beta_prev": np.zeros(n),
            "step": np.zeros(n),
        }

    regressor_key = "omega_prev"

    def tracking_error(self, observation: np.ndarray) -> np.ndarray:
        return observation[:, 0] - observation[:, 2]  # e(k) = y - y_m

    def regressor(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        previous = state["omega_prev"]
        omega = np.empty((observation.shape[0], 7))
        omega[:, 0] = previous[:, 1]  # w_1(k) = (u(k-2), u(k-1)), (5.6)
        omega[:, 1] = state["beta_prev"]
        omega[:, 2:4] = previous[:, 3:5]  # w_2a(k) = (y(k-2), y(k-1)), (5.7)
        omega[:, 4] = observation[:, 0]  # y(k)
        omega[:, 5] = observation[:, 1]  # y_m[(k+1)T] = r(kT)
        omega[:, 6] = 1.0
        return omega
