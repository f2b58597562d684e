"""TV prediction over the horizon per maneuver: mean (eq. 3.5) and covariance (eq. 3.8)."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:  # tv_model imports config, which imports this package
    from gridmpc_env.tv_model import TVDynamics

MANEUVERS = ("lk", "lc")
"""The maneuver set the EV considers: lane keeping, lane change (thesis chapter 4)."""


class TVPrediction(NamedTuple):
    """Predicted TV states; step 0 is the observed state."""

    mean: np.ndarray
    """Mean states [s, v_s, d, v_d], shape (n_tv, n_maneuver, H + 1, 4)."""
    cov: np.ndarray
    """Prediction-error covariance (eq. 3.8), shape (H + 1, 4, 4), the same for every TV."""
    weights: np.ndarray
    """Maneuver probabilities epsilon, shape (n_tv, n_maneuver)."""

    @property
    def std_s(self) -> np.ndarray:
        """Std of s along the horizon, shape (H + 1,)."""
        return np.sqrt(self.cov[:, 0, 0])

    @property
    def std_d(self) -> np.ndarray:
        """Std of d along the horizon, shape (H + 1,)."""
        return np.sqrt(self.cov[:, 2, 2])


def covariance_sequence(dynamics: TVDynamics, horizon: int, sigma0: np.ndarray | None = None) -> np.ndarray:
    """Sigma_h, h = 0..horizon, of eq. 3.8: Sigma_{h+1} = Acl Sigma_h Acl^T + G Sigma_w G^T.

    The noise is an acceleration, so G Sigma_w G^T = B diag(std^2) B^T. Sigma_0 is the
    measurement covariance (zero without observation noise).
    """
    acl = dynamics.closed_loop
    q = dynamics.b @ np.diag(dynamics.noise_std**2) @ dynamics.b.T
    cov = np.zeros((horizon + 1, 4, 4))
    cov[0] = np.zeros((4, 4)) if sigma0 is None else sigma0
    for h in range(horizon):
        cov[h + 1] = acl @ cov[h] @ acl.T + q
    return cov


def maneuver_references(states: np.ndarray, lc_d: np.ndarray, lane_width: float, lanes: int) -> np.ndarray:
    """xi_ref per TV and maneuver, shape (n_tv, 2, 4).

    LK tracks the centre of the lane the TV is in now, LC the lane it was told it may
    change to (``lc_d``); both keep the observed speed (TVs cruise, thesis 4.1).
    """
    lane = np.clip(np.floor(states[:, 2] / lane_width), 0, lanes - 1)
    refs = np.zeros((len(states), 2, 4))
    refs[:, :, 1] = states[:, None, 1]
    refs[:, 0, 2] = (lane + 0.5) * lane_width
    refs[:, 1, 2] = lc_d
    return refs


def predict_tvs(
    states: np.ndarray,
    references: np.ndarray,
    weights: np.ndarray,
    dynamics: TVDynamics,
    horizon: int,
    sigma0: np.ndarray | None = None,
) -> TVPrediction:
    """Predict every TV under every maneuver (eq. 3.5), noise-free, with saturated inputs.

    The mean follows the TV model as the env runs it: u = K (xi - xi_ref) clipped to the
    acceleration and velocity bounds. Without the clip an LC would be predicted several
    times faster than any TV can drive it. The covariance is that of the linear closed
    loop (eq. 3.8), which the thesis uses.

    Args:
        states: observed [s, v_s, d, v_d], shape (n_tv, 4).
        references: xi_ref per maneuver, shape (n_tv, n_maneuver, 4).
        weights: maneuver probabilities, shape (n_tv, n_maneuver).
        dynamics: the TV model.
        horizon: number of prediction steps H.
        sigma0: initial covariance (4, 4), e.g. the measurement noise.
    """
    n_tv, n_m = references.shape[:2]
    starts = np.repeat(np.asarray(states, dtype=float), n_m, axis=0)
    mean = dynamics.rollout(starts, horizon, references.reshape(-1, 4)).reshape(n_tv, n_m, horizon + 1, 4)
    return TVPrediction(mean, covariance_sequence(dynamics, horizon, sigma0), np.asarray(weights, dtype=float))
