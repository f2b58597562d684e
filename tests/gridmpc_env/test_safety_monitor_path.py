"""The monitor's compiled fallback path against its reference loop through the env's own
EV dynamics (:mod:`gridmpc_env.ev_models`): the same states on random fallbacks, for both
EV models, on a straight and a curved road, lane changes and terminal law included."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from gridmpc_env.env import unwrap
from gridmpc_env.safety import Fallback, SafetyMonitor


@pytest.mark.parametrize(("model", "curvature"), [("point_mass", 0.0), ("bicycle", 0.0), ("bicycle", 0.004)])
def test_compiled_path_equals_the_reference_loop(model: str, curvature: float) -> None:
    road = {"lanes": 3, "curvature": curvature, "curve_start": 150.0, "length": 600.0}
    config = {"traffic": None, "tvs": [], "road": road, "ego": {"model": model, "s": 120.0, "d": 5.25, "speed": 25.0}}
    base = unwrap(gym.make("gridmpc-highway-v0", config=config))
    base.reset(seed=0)
    monitor = SafetyMonitor(base)
    ego = base.config.ego
    second = ego.lateral_accel if model == "point_mass" else ego.steering
    rng = np.random.default_rng(4)
    for _ in range(60):
        base.ego.state[:] = [rng.uniform(100.0, 200.0), rng.uniform(0.0, 35.0), rng.uniform(1.5, 9.0),
                             rng.uniform(-0.6, 0.6) if model == "point_mass" else rng.uniform(-0.05, 0.05)]  # fmt: skip
        inputs = np.column_stack([rng.uniform(*ego.accel, 12), rng.uniform(*second, 12)])[: rng.integers(0, 13)]
        fallback = Fallback(inputs, float(rng.uniform(2.0, 8.0)))
        fast, slow = monitor.rollout(fallback), monitor.rollout_reference(fallback)
        assert len(fast.s) == len(slow.s) > 1
        for name, got, want in zip(fast._fields, fast, slow, strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=name)
