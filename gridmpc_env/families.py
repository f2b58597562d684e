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
from typing import Any, Literal, NamedTuple

import numpy as np

from gridmpc_env._validation import ConfigError, as_dict, build, check, check_interval, deep_merge
from gridmpc_env.config import TVBehaviourConfig
from gridmpc_env.scenarios import load_scenario, read_yaml, resolve_config

FAMILY_PREFIX = "family:"
ARC_SWEEP = 2.8
"""Largest heading change of a curved road [rad] (the road config allows < 3)."""


TVBehaviour = Literal["responsible", "non_reactive"]
BEHAVIOURS: dict[str, dict[str, bool]] = {
    "responsible": {"responsible": True, "interact": False},
    "non_reactive": {"responsible": False, "interact": True},
}
"""The TV behaviours a family sweeps: responsible road users (IDM / MOBIL toward every
vehicle, the EV included), or non-reactive ones (the thesis' TV model: they ignore the EV,
but still follow and give way to each other)."""
BEHAVIOUR_KEY = "tv_behaviour"
BOUNDS_KEY = "tv_bounds"
"""Family option naming a TV bound preset, ``configs/tv_bounds/<name>.yaml`` (its
``tv_model`` section goes on every draw): ``family:<name>:tv_bounds=realistic``."""


class FamilyName(NamedTuple):
    """``family:<name>[:tv_bounds=<preset>][:tv_behaviour=<b>]`` taken apart."""

    name: str
    behaviour: str | None = None
    bounds: str | None = None


@dataclass(frozen=True)
class ScenarioFamily:
    """Ranges of the per-episode draws (all inclusive)."""

    base: str = "random_two_lane"
    """Scenario the draws override."""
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
    tvs: tuple[int, int] | None = None
    """Number of random TVs [-] (the base's ``traffic.count``); None: as the scenario says."""
    p_lc: tuple[float, float] | None = None
    """Told LC probability of each random TV; its actual maneuver is drawn from it [-]."""
    s_ahead: tuple[float, float] | None = None
    """Initial distance of the random TVs ahead of the EV [m]."""
    tv_behaviour: TVBehaviourConfig = field(default_factory=TVBehaviourConfig)
    """How the TVs really drive (responsible or not, assumption stress), for every draw."""
    tv_behaviours: tuple[TVBehaviour, ...] = ()
    """The TV behaviours the runner sweeps: ``family:<name>`` runs once with each, as
    ``family:<name>:tv_behaviour=<b>`` (which runs that one). Empty: ``tv_behaviour`` only."""
    observation_noise: bool = False
    """Measure the TVs with the bounded noise of ``tv_model`` (eq. 3.15)."""
    scenario: dict[str, Any] = field(default_factory=dict)
    """Overrides of the base scenario in the scenario language (scripted TVs with events,
    queues, random traffic, the EV's start; ranges and choices drawn per episode by the
    env, :mod:`gridmpc_env.tv_config`); the per-seed draws above go on top."""

    def __post_init__(self) -> None:
        check(self.duration > 0, "duration", f"must be > 0 s, got {self.duration}")
        check(1 <= self.lanes[0] <= self.lanes[1], "lanes", f"must be 1 <= low <= high, got {self.lanes}")
        check(0.0 <= self.curved_fraction <= 1.0, "curved_fraction", f"must lie in [0, 1], got {self.curved_fraction}")
        check_interval(self.curvature, "curvature", strict=False)
        check(self.curvature[0] > 0, "curvature", f"|K| of a curved road must be > 0, got {self.curvature}")
        check_interval(self.curve_start, "curve_start", strict=False)
        check(self.curve_start[0] >= 0, "curve_start", f"must be >= 0 m, got {self.curve_start}")
        check(len(self.ego_models) >= 1, "ego_models", "give at least one EV model")
        if self.tvs is not None:
            check(0 <= self.tvs[0] <= self.tvs[1], "tvs", f"must be 0 <= low <= high, got {self.tvs}")
        if self.p_lc is not None:
            check_interval(self.p_lc, "p_lc", strict=False)
            check(self.p_lc[0] >= 0.0 and self.p_lc[1] <= 1.0, "p_lc", f"must lie in [0, 1], got {self.p_lc}")
        if self.s_ahead is not None:
            check_interval(self.s_ahead, "s_ahead")
        check(len(set(self.tv_behaviours)) == len(self.tv_behaviours), "tv_behaviours", "list each behaviour once")
        # Validate the scenario section on the base once, at both ends of its ranges.
        for lanes in sorted({self.lanes[0], self.lanes[1]}):
            try:
                load_scenario(self.base, self._overrides(lanes, "point_mass", 0, None, None))
            except ConfigError as err:
                raise ConfigError(f"scenario: {err} (with {lanes} lanes)") from None

    def sample(self, seed: int, behaviour: str | None = None, bounds: str | None = None) -> dict[str, Any]:
        """Env config overrides of episode ``seed`` (for ``gym.make(base, config=...)``),
        with TV ``behaviour`` (one of ``tv_behaviours``; None: ``tv_behaviour``) and the TV
        bound preset ``bounds`` (``configs/tv_bounds``; None: the scenario's bounds). The
        preset changes the TVs only, never the draws: the same seed, the same episode."""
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
        count = int(rng.integers(self.tvs[0], self.tvs[1] + 1)) if self.tvs is not None else None
        overrides = self._overrides(lanes, model, ev_lane, count, behaviour)
        overrides["road"] = deep_merge(overrides.get("road", {}), road)
        if bounds is not None:
            overrides = deep_merge(overrides, load_tv_bounds(bounds))
        return overrides

    def extremes(self) -> list[tuple[str, int, dict[str, Any]]]:
        """(EV model, lanes, env overrides) of every EV model the family draws at its fewest
        and most lanes, on a straight road: the env interfaces a policy must fit to drive it."""
        lanes_range = sorted({self.lanes[0], self.lanes[1]})
        return [(model, lanes, self._overrides(lanes, model, 0, None, None))
                for model in dict.fromkeys(self.ego_models) for lanes in lanes_range]  # fmt: skip

    def _overrides(self, lanes: int, model: str, ev_lane: int, count: int | None, behaviour: str | None,
                   ) -> dict[str, Any]:  # fmt: skip
        lane_width = float(load_scenario(self.base)["road"]["lane_width"])
        overrides = deep_merge(self.scenario, {
            "duration": self.duration,
            "road": {"lanes": lanes},
            "ego": {"model": model, "d": (ev_lane + 0.5) * lane_width},
            "tv_behaviour": self.behaviour(behaviour),
        })  # fmt: skip
        traffic: dict[str, Any] = {}
        if count is not None:
            traffic["count"] = [count, count]
        if self.p_lc is not None:
            traffic["p_lc"] = list(self.p_lc)
        if self.s_ahead is not None:
            traffic["s_ahead"] = list(self.s_ahead)
        if traffic:
            overrides["traffic"] = deep_merge(overrides.get("traffic") or {}, traffic)
        if self.observation_noise:
            overrides["tv_model"] = deep_merge(overrides.get("tv_model", {}), {"observation_noise": True})
        return overrides

    def behaviour(self, name: str | None) -> dict[str, Any]:
        """The env's ``tv_behaviour`` section for behaviour ``name`` (None: as configured)."""
        data = as_dict(self.tv_behaviour)
        if name is None:
            return data
        check(name in self.tv_behaviours, BEHAVIOUR_KEY,
              f"'{name}' is not one this family sweeps ({', '.join(self.tv_behaviours) or 'none'})")  # fmt: skip
        return {**data, **BEHAVIOURS[name]}

    @staticmethod
    def describe(overrides: dict[str, Any]) -> dict[str, Any]:
        """The drawn variant in a few CSV-friendly fields."""
        traffic = overrides.get("traffic") or {}
        return {
            "lanes": overrides["road"]["lanes"],
            "curvature": overrides["road"]["curvature"],
            "ego_model": overrides["ego"]["model"],
            "tvs": traffic["count"][0] if "count" in traffic else "",
        }


def is_family(name: str) -> bool:
    return name.startswith(FAMILY_PREFIX)


def parse_family(name: str) -> FamilyName:
    """The family name and options of ``family:<name>[:tv_bounds=<p>][:tv_behaviour=<b>]``."""
    name = str(name)
    name = name[len(FAMILY_PREFIX) :] if is_family(name) else name
    base, *options = name.split(":")
    found: dict[str, str] = {}
    for option in options:
        key, sep, value = option.partition("=")
        if sep and key == BEHAVIOUR_KEY and value in BEHAVIOURS:
            found["behaviour"] = value
        elif sep and key == BOUNDS_KEY and value:
            load_tv_bounds(value)  # raises naming the preset if there is none
            found["bounds"] = value
        else:
            raise ConfigError(
                f"'{name}': bad family option '{option}' (use {BEHAVIOUR_KEY}=<{' | '.join(BEHAVIOURS)}> "
                f"or {BOUNDS_KEY}=<a preset in configs/tv_bounds>)"
            )
    return FamilyName(base, found.get("behaviour"), found.get("bounds"))


def load_tv_bounds(name_or_path: str | Path) -> dict[str, Any]:
    """The ``tv_model`` section of a TV bound preset (``configs/tv_bounds/<name>.yaml``)."""
    data = read_yaml(resolve_config("tv_bounds", name_or_path, "TV bound preset"))
    if set(data) != {"tv_model"}:
        raise ConfigError(f"TV bound preset '{name_or_path}' must hold a tv_model section only, got {sorted(data)}")
    return {"tv_model": dict(data["tv_model"])}


def load_family(name_or_path: str | Path) -> ScenarioFamily:
    """A family by name (``configs/families``, with or without ``family:`` and options) or
    YAML path."""
    name, behaviour, _ = parse_family(str(name_or_path))
    path = resolve_config("families", name, "family")
    family = build(ScenarioFamily, read_yaml(path), path.stem)
    if behaviour is not None:
        family.behaviour(behaviour)  # raises naming the behaviour if the family does not sweep it
    return family


def expand_families(scenarios: list[str]) -> list[str]:
    """The runner's scenarios with every family that sweeps TV behaviours written out once
    per behaviour (``family:<name>:tv_behaviour=<b>``); other names as they are.

    Every family is loaded on the way, so a bad name, option or key raises naming it."""
    out: list[str] = []
    for name in scenarios:
        if is_family(name):
            family = load_family(name)
            if parse_family(name).behaviour is None and family.tv_behaviours:
                out += [f"{name}:{BEHAVIOUR_KEY}={b}" for b in family.tv_behaviours]
                continue
        out.append(name)
    return out
