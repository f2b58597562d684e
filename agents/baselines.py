"""Non-learning baseline: highway-env's IDM (longitudinal) and MOBIL (lane changes)
driving the EV, the controller of highway-env's own traffic.

A shadow ``IDMVehicle`` takes the EV's pose every step, sees the TVs on the env's road
(their true states, as highway-env's IDM does), and its decision becomes the EV's input:
for the bicycle its acceleration and steering directly; for the point mass its
acceleration and a lateral PD toward the lane MOBIL chose.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle

from gridmpc_env.env import GridMPCHighwayEnv


class IDMAgent:
    """SB3-style PolicyPredictor for the IDM / MOBIL baseline."""

    LATERAL_GAINS = (0.4, 1.2)
    """PD gains (position [1/s^2], velocity [1/s]) of the point mass toward MOBIL's lane."""

    def __init__(self, env: GridMPCHighwayEnv) -> None:
        self.env = env
        self.road = Road(network=env.road.network, np_random=None, record_history=False)
        self.road.neighbour_vehicles_connected_lanes = True
        self.shadow: IDMVehicle | None = None
        self.last_step_info: dict[str, Any] = {}

    def reset(self) -> None:
        self.shadow = None

    def predict(
        self, observation: dict[str, np.ndarray], state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:  # fmt: skip
        batched = np.ndim(observation["ego"]) == 2
        if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
            self.reset()
        env = self.env
        ego = env.ego
        if self.shadow is None:
            self.shadow = IDMVehicle(self.road, ego.position.copy(), ego.heading, ego.speed,
                                     target_speed=env.config.ego.reference_speed)  # fmt: skip
            self.shadow.target_lane_index = ego.lane_index
        shadow = self.shadow
        shadow.position, shadow.heading, shadow.speed = ego.position.copy(), ego.heading, ego.speed
        shadow.lane_index, shadow.lane = ego.lane_index, ego.lane
        if shadow.target_lane_index[:2] != ego.lane_index[:2]:  # crossed onto the arc segment
            shadow.target_lane_index = (*ego.lane_index[:2], shadow.target_lane_index[2])
        self.road.vehicles = list(env.tvs)  # the TVs, not the EV itself
        shadow.act()
        shadow.timer += env.config.dt  # MOBIL decides every LANE_CHANGE_DELAY seconds
        accel = float(shadow.action["acceleration"])
        if env.config.ego.model == "bicycle":
            u = np.array([accel, -float(shadow.action["steering"])])  # highway-env's y points down
        else:
            target_lane = env.geometry.lanes - 1 - shadow.target_lane_index[2]
            d_target = float(env.geometry.lane_centre(target_lane))
            _, d, _, v_d = (float(x) for x in (observation["ego"][0] if batched else observation["ego"])[:4])
            kp, kv = self.LATERAL_GAINS
            u = np.array([accel, -kp * (d - d_target) - kv * v_d])
        action = env.actions.to_normalized(u).astype(np.float32)
        self.last_step_info = {"applied": "idm", "target_lane": shadow.target_lane_index[2]}
        return (action[None] if batched else action), state
