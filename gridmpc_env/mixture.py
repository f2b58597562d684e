"""Episodes drawn from several scenario families at one EV model: a training env.

``FamilyMixture(["family:safety", "family:cut_in", ...], ego_model="point_mass")`` draws,
per episode, a family (and a TV behaviour and bound preset among those given) with equal
chance, then that family's variant for the episode's seed, with the EV model fixed: a
policy's action means one model's inputs. The road (2-4 lanes, straight or curved) and the
traffic vary, so the policy needs an observation that does not depend on them
(:class:`gridmpc_env.wrappers.RoadObservation`). Every draw comes from the seed given to
``reset`` (or, with none, from the stream the last seeded reset started).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from gridmpc_env._validation import ConfigError, deep_merge
from gridmpc_env.families import is_family, load_family, parse_family

EGO_MODELS = ("point_mass", "bicycle")
HARD_FAMILIES = ("cut_in", "braking", "jam_tail", "dense", "mixed")
TRAINING_MIXTURE = (
    "family:safety",
    *(f"family:{name}:tv_bounds={bounds}" for bounds in ("thesis", "realistic") for name in HARD_FAMILIES),
)
"""What the RL baselines train on (``--scenario mixture``): the ``safety`` family and the five
hard families with both TV bound presets, each with the TV behaviours it sweeps."""
TRAINING_ENV = {"observation": {"occupancy": False}, "distance_metrics": False}
"""Env overrides of RL training with the ``road`` observation: it reads neither the occupancy
channel nor the body distances, and the episodes stay the same without them."""
MIXTURE_ALIAS = "mixture"
TRAINING_SEEDS = 10_000_000
"""Unseeded resets draw episode seeds from [TRAINING_SEEDS, 2^31): training episodes stay
apart from every benchmark, development and validation seed (all below)."""


class FamilyMixture(gym.Wrapper):
    """A ``gridmpc-highway-v0`` env rebuilt at every reset from a family draw."""

    def __init__(self, families: Sequence[str], ego_model: str = "point_mass", render_mode: str | None = None,
                 config: Mapping[str, Any] | None = None) -> None:  # fmt: skip
        """``config``: env overrides put on every draw (for example RL training's
        :data:`gridmpc_env.mixture.TRAINING_ENV`); they must not touch what the families draw."""
        if not families:
            raise ConfigError("FamilyMixture needs at least one family")
        for name in families:
            if not is_family(name):
                raise ConfigError(f"'{name}' is not a family (family:<name>[:tv_behaviour=..][:tv_bounds=..])")
        if ego_model not in EGO_MODELS:
            raise ConfigError(f"ego_model: '{ego_model}' is not one of {', '.join(EGO_MODELS)}")
        self.names = list(families)
        self.families = [(load_family(n), parse_family(n)) for n in self.names]
        self.ego_model = ego_model
        self.overrides = dict(config or {})
        self.render_mode_ = render_mode
        self.drawn: dict[str, Any] = {}
        """What the current episode drew: family name, seed, lanes, curvature."""
        self._stream = np.random.default_rng(0)
        super().__init__(self._build(0))

    def _build(self, seed: int) -> gym.Env:
        from gridmpc_env.registration import make_env

        pick = np.random.default_rng([seed, 0x313]).integers(len(self.families))
        family, options = self.families[int(pick)]
        behaviours: list[str | None] = [options.behaviour] if options.behaviour else [*family.tv_behaviours]
        behaviours = behaviours or [None]
        behaviour = behaviours[int(np.random.default_rng([seed, 0x314]).integers(len(behaviours)))]
        overrides = family.sample(seed, behaviour, options.bounds)
        overrides["ego"] = {**overrides["ego"], "model": self.ego_model}
        overrides = deep_merge(overrides, self.overrides)
        self.drawn = {"family": self.names[int(pick)], "behaviour": behaviour, "seed": seed,
                      "lanes": overrides["road"]["lanes"], "curvature": overrides["road"]["curvature"]}  # fmt: skip
        return make_env(family.base, overrides, render_mode=self.render_mode_)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._stream = np.random.default_rng(seed)
        episode_seed = int(self._stream.integers(TRAINING_SEEDS, 2**31 - 1)) if seed is None else int(seed)
        self.env.close()
        self.env = self._build(episode_seed)
        obs, info = self.env.reset(seed=episode_seed, options=options)
        return obs, {**info, "mixture": dict(self.drawn)}
