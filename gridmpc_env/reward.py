"""The RL reward (the planner ignores it): speed tracking, lane centring, comfort, penalties."""

from __future__ import annotations

import numpy as np

from gridmpc_env.config import RewardConfig


def reward_terms(
    config: RewardConfig,
    *,
    speed: float,
    reference_speed: float,
    lane_offset: float,
    lane_width: float,
    action: np.ndarray,
    crashed: bool,
    offroad: bool,
) -> dict[str, float]:
    """Weighted, normalized reward terms of one step; their sum is the reward."""
    tracking = float(np.clip(1.0 - abs(speed - reference_speed) / reference_speed, 0.0, 1.0))
    centring = float(min(abs(lane_offset) / (lane_width / 2), 1.0))
    effort = float(np.mean(np.square(np.clip(action, -1.0, 1.0))))
    return {
        "speed": config.speed * tracking,
        "lane_centre": -config.lane_centre * centring,
        "comfort": -config.comfort * effort,
        "collision": -config.collision * float(crashed),
        "offroad": -config.offroad * float(offroad),
    }
