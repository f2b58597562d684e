"""The normalized continuous action and its physical meaning (highway-env convention)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from gridmpc_env.config import EgoConfig


class ActionMapper:
    """Linear map between the normalized action in [-1, 1]^2 and the EV's physical input.

    point_mass: [a_s, a_d] [m/s^2]; bicycle: [a, delta] [m/s^2, rad].

    Example:
        >>> from gridmpc_env.config import EgoConfig
        >>> m = ActionMapper(EgoConfig(model="point_mass"))
        >>> m.to_physical(np.array([1.0, -1.0])).tolist()
        [3.0, -1.0]
    """

    def __init__(self, ego: EgoConfig) -> None:
        second = ego.lateral_accel if ego.model == "point_mass" else ego.steering
        self.low = np.array([ego.accel[0], second[0]], dtype=float)
        self.high = np.array([ego.accel[1], second[1]], dtype=float)
        self.names = ("a_s", "a_d") if ego.model == "point_mass" else ("a", "delta")

    @staticmethod
    def space() -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """Physical input of a normalized action (clipped to [-1, 1] first)."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self.low + (a + 1.0) * 0.5 * (self.high - self.low)

    def to_normalized(self, physical: np.ndarray) -> np.ndarray:
        """Normalized action of a physical input (clipped to the bounds first).

        Returned in float64 so that the env applies exactly this input; casting it to
        the action space's float32 rounds the input by about 1e-7 relative.
        """
        u = np.clip(np.asarray(physical, dtype=float), self.low, self.high)
        return 2.0 * (u - self.low) / (self.high - self.low) - 1.0


def validate_action(action: object) -> np.ndarray:
    """The action as a float array of shape (2,), or a ValueError naming what is wrong."""
    try:
        arr = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numeric of shape (2,), got {action!r}") from None
    if arr.shape != (2,):
        raise ValueError(f"action must have shape (2,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite, got {arr.tolist()}")
    return arr
