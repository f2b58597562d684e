"""FamilyMixture: a family draw per episode at one EV model, reproducible from the seed."""

from __future__ import annotations

import numpy as np
import pytest

from gridmpc_env import ConfigError
from gridmpc_env.env import unwrap
from gridmpc_env.mixture import TRAINING_SEEDS, FamilyMixture
from gridmpc_env.wrappers import RoadObservation

FAMILIES = ["family:safety", "family:cut_in", "family:braking:tv_bounds=realistic", "family:dense"]


def test_each_episode_draws_a_family_at_the_fixed_ev_model_and_the_seed_repeats_it() -> None:
    env = RoadObservation(FamilyMixture(FAMILIES, "bicycle"))
    drawn, first = [], {}
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs) and unwrap(env).config.ego.model == "bicycle"
        drawn.append(info["mixture"]["family"])
        first[seed] = obs
    assert len(set(drawn)) >= 3  # the families take turns
    again, info = env.reset(seed=5)
    assert np.array_equal(again, first[5]) and info["mixture"]["seed"] == 5
    _, a = env.reset()  # unseeded: the stream the last seeded reset started
    env.reset(seed=5)
    _, b = env.reset()
    assert a["mixture"] == b["mixture"]
    # unseeded episodes (training) stay apart from every benchmark and validation seed
    assert all(env.reset()[1]["mixture"]["seed"] >= TRAINING_SEEDS for _ in range(20))
    lanes = {env.reset(seed=s)[1]["mixture"]["lanes"] for s in range(20)}
    assert len(lanes) > 1  # the road changes under one observation


@pytest.mark.parametrize(("families", "model", "message"), [([], "point_mass", "at least one family"),
                                                              (["random_two_lane"], "point_mass", "is not a family"),
                                                              (["family:cut_in"], "tank", "ego_model")])  # fmt: skip
def test_bad_mixtures_are_refused(families, model, message) -> None:
    with pytest.raises(ConfigError, match=message):
        FamilyMixture(families, model)
