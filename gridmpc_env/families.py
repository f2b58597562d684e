"""Scenario families: every episode seed draws its own road, EV and traffic within ranges.

A preset fixes the road at construction; a family varies it between episodes (lanes,
straight or curved, EV model, number of TVs, told maneuver probabilities), which the
safety campaign needs. ``ScenarioFamily.sample(seed)`` returns env config overrides for
the family's base scenario, drawn from a generator of its own (the env's reset seed
then draws the traffic), so an episode is fully determined by its seed.

Families live in ``configs/families/<name>.yaml``; the benchmark runner takes them as
scenario ``family:<name>``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gridmpc_env._validation import as_dict, build, check, check_interval
from gridmpc_env.config import TVBehaviourConfig
from gridmpc_env.scenarios import load_scenario, read_yaml, resolve_config

FAMILY_PREFIX = "family:"
ARC_SWEEP = 2.8
"""Largest heading change of a curved road [rad] (the road config allows < 3)."""


@dataclass(frozen=True)
class ScenarioFamily:
    """Ranges of the per-episode draws (all inclusive)."""

    base: str = "random_two_lane"
    """Scenario the draws override (its traffic section must be random)."""
    duration: float = 20.0
    """Episode length [s]; short enough that a sharp arc (< 2.8 rad) outlasts it."""
    lanes: tuple[int, int] = (2, 4)
    """Number of lanes [-]."""
    curved_fraction: float = 0.5
    """Share of the episodes on a curved road [-]."""
    curvature: tuple[float, float] = (0.001, 0.004)
    """|K| of a curved road's right edge [1/m]."""
    turn: Literal["left", "both"] = "both"
    """Curve direction: always left, or left or right with equal chance."""
    curve_start: tuple[float, float] = (50.0, 200.0)
    """Where the arc begins [m]."""
    ego_models: tuple[Literal["point_mass", "bicycle"], ...] = ("point_mass", "bicycle")
    """EV models, drawn with equal chance."""
    tvs: tuple[int, int] = (1, 6)
    """Number of TVs [-]."""
    p_lc: tuple[float, float] = (0.0, 0.5)
    """Told LC probability of each TV; its actual maneuver is drawn from it [-]."""
    s_ahead: tuple[float, float] = (25.0, 150.0)
    """Initial distance of the TVs ahead of the EV [m]."""
    tv_behaviour: TVBehaviourConfig = field(default_factory=TVBehaviourConfig)
    """How the TVs really drive (responsible or not, assumption stress), for every draw."""
    observation_noise: bool = False
    """Measure the TVs with the bounded noise of ``tv_model`` (eq. 3.15)."""

    def __post_init__(self) -> None:
        check(self.duration > 0, "duration", f"must be > 0 s, got {self.duration}")
        check(1 <= self.lanes[0] <= self.lanes[1], "lanes", f"must be 1 <= low <= high, got {self.lanes}")
        check(0.0 <= self.curved_fraction <= 1.0, "curved_fraction", f"must lie in [0, 1], got {self.curved_fraction}")
        check_interval(self.curvature, "curvature", strict=False)
        check(self.curvature[0] > 0, "curvature", f"|K| of a curved road must be > 0, got {self.curvature}")
        check_interval(self.curve_start, "curve_start", strict=False)
        check(self.curve_start[0] >= 0, "curve_start", f"must be >= 0 m, got {self.curve_start}")
        check(len(self.ego_models) >= 1, "ego_models", "give at least one EV model")
        check(1 <= self.tvs[0] <= self.tvs[1], "tvs", f"must be 1 <= low <= high, got {self.tvs}")
        check_interval(self.p_lc, "p_lc", strict=False)
        check(self.p_lc[0] >= 0.0 and self.p_lc[1] <= 1.0, "p_lc", f"must lie in [0, 1], got {self.p_lc}")
        check_interval(self.s_ahead, "s_ahead")

    def sample(self, seed: int) -> dict[str, Any]:
        """Env config overrides of episode ``seed`` (for ``gym.make(base, config=...)``)."""
        rng = np.random.default_rng([seed, 0x5AFE])  # independent of the env's own stream
        lanes = int(rng.integers(self.lanes[0], self.lanes[1] + 1))
        road: dict[str, Any] = {"lanes": lanes, "curvature": 0.0, "curve_start": 0.0, "length": 2000.0}
        if rng.random() < self.curved_fraction:
            k = float(rng.uniform(*self.curvature))
            if self.turn == "both" and rng.random() < 0.5:
                k = -k
            start = float(rng.uniform(*self.curve_start))
            road.update(curvature=k, curve_start=start, length=start + ARC_SWEEP / abs(k))
        model = str(self.ego_models[int(rng.integers(len(self.ego_models)))])
        ev_lane = int(rng.integers(lanes))
        lane_width = float(load_scenario(self.base)["road"]["lane_width"])
        count = int(rng.integers(self.tvs[0], self.tvs[1] + 1))
        overrides: dict[str, Any] = {
            "duration": self.duration,
            "road": road,
            "ego": {"model": model, "d": (ev_lane + 0.5) * lane_width},
            "traffic": {"count": [count, count], "p_lc": list(self.p_lc), "s_ahead": list(self.s_ahead)},
            "tv_behaviour": as_dict(self.tv_behaviour),
        }
        if self.observation_noise:
            overrides["tv_model"] = {"observation_noise": True}
        return overrides

    @staticmethod
    def describe(overrides: dict[str, Any]) -> dict[str, Any]:
        """The drawn variant in a few CSV-friendly fields."""
        return {
            "lanes": overrides["road"]["lanes"],
            "curvature": overrides["road"]["curvature"],
            "ego_model": overrides["ego"]["model"],
            "tvs": overrides["traffic"]["count"][0],
        }


def is_family(name: str) -> bool:
    return name.startswith(FAMILY_PREFIX)


def load_family(name_or_path: str | Path) -> ScenarioFamily:
    """A family by name (``configs/families``, with or without ``family:``) or YAML path."""
    name = str(name_or_path)
    name = name[len(FAMILY_PREFIX) :] if is_family(name) else name
    path = resolve_config("families", name, "family")
    return build(ScenarioFamily, read_yaml(path), path.stem)
