"""Headless rendering through highway-env's own viewer (pygame, offscreen surfaces)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
from highway_env.envs.common.graphics import EnvViewer
from highway_env.road.road import Road

from gridmpc_env.config import RenderConfig
from gridmpc_env.vehicles import RoadFrameVehicle


class Renderer:
    """Draws the road and vehicles; ``frame()`` returns an RGB array (H, W, 3).

    highway-env's ``EnvViewer`` only reads a few config keys and ``road`` / ``vehicle``
    from the env, so a small namespace stands in for highway-env's AbstractEnv.
    Do not set SDL_VIDEODRIVER=dummy: highway-env then disables drawing (black frames).
    """

    def __init__(self, config: RenderConfig, render_mode: str, simulation_frequency: int) -> None:
        self.view_config: dict[str, Any] = {
            "screen_width": config.screen_width,
            "screen_height": config.screen_height,
            "scaling": config.scaling,
            "centering_position": list(config.centering),
            "offscreen_rendering": render_mode != "human",
            "render_agent": render_mode == "human",
            "real_time_rendering": False,
            "simulation_frequency": simulation_frequency,
            "show_trajectories": False,
        }
        self.scene = SimpleNamespace(
            config=self.view_config, road=None, vehicle=None, action_type=None, observation_type=None
        )
        self.scene.close = lambda: None
        self.viewer: EnvViewer | None = None

    def frame(self, road: Road, ego: RoadFrameVehicle) -> np.ndarray:
        self.scene.road = road
        self.scene.vehicle = ego
        if self.viewer is None:
            self.viewer = EnvViewer(self.scene, config=self.view_config)
        self.viewer.display()
        if not self.viewer.offscreen:
            self.viewer.handle_events()
        return self.viewer.get_image()

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
