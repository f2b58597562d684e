"""Property tests on the input paths: config loading and observation building (issue 6).

Bounded example counts keep them in the default run."""

from __future__ import annotations

import math
import re
from typing import Any

import gymnasium as gym
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridmpc_env import ConfigError
from gridmpc_env.config import EnvConfig
from gridmpc_env.env import unwrap
from gridmpc_env.observation import TV_FEATURES
from gridmpc_env.scenarios import load_scenario


def _leaves(tree: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for key, value in tree.items():
        path = (*prefix, key)
        out += _leaves(value, path) if isinstance(value, dict) and value else [path]
    return out


BASE = load_scenario("random_two_lane")
PATHS = _leaves(BASE)
FIELD_NAMES = {p[-1] for p in _leaves(EnvConfig().to_dict())} | {p[-1] for p in PATHS}
JUNK = st.one_of(
    st.none(), st.booleans(), st.text(max_size=5), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.lists(st.floats(-1e3, 1e3), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)  # fmt: skip


def _set(tree: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    for key in path[:-1]:
        node = tree.get(key)
        if not isinstance(node, dict):
            tree[key] = node = {}
        tree = node
    tree[path[-1]] = value


@settings(max_examples=150, deadline=None)
@given(
    mutations=st.lists(st.tuples(st.sampled_from(PATHS), JUNK), min_size=1, max_size=3),
    unknown=st.booleans(),
)
def test_any_bad_config_is_refused_by_a_config_error_naming_a_key(mutations, unknown: bool) -> None:
    data = load_scenario("random_two_lane")
    for path, value in mutations:
        _set(data, path, value)
    if unknown:
        _set(data, (mutations[0][0][0], "no_such_key"), 1)
    try:
        config = EnvConfig.from_dict(data)
    except ConfigError as err:  # any other exception type fails the test
        named = set(re.findall(r"[A-Za-z_]+", str(err)))
        assert named & (FIELD_NAMES | {"no_such_key", "tvs", "config"}), str(err)
        return
    assert not unknown
    assert EnvConfig.from_dict(config.to_dict()) == config  # what loads also round-trips


@st.composite
def _traffic(draw) -> list[tuple[float, float, float, float]]:
    n = draw(st.integers(0, 4))
    return [
        (draw(st.floats(-100.0, 400.0)), draw(st.floats(1.0, 6.0)), draw(st.floats(0.0, 40.0)),
         draw(st.floats(-1.0, 1.0)))
        for _ in range(n)
    ]  # fmt: skip


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ego=st.tuples(st.floats(0.0, 300.0), st.floats(1.0, 6.0), st.floats(0.0, 40.0)),
    traffic=_traffic(),
    noise=st.booleans(),
)
def test_any_road_state_gives_an_observation_inside_the_space(ego, traffic, noise: bool) -> None:
    tvs = [{"s": 500.0 + 20 * i, "d": 1.75} for i in range(len(traffic))]  # placed below, after reset
    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk",
                   config={"tvs": tvs, "tv_model": {"observation_noise": noise}})  # fmt: skip
    base = unwrap(env)
    env.reset(seed=0)
    base.ego.state = np.array([ego[0], ego[2], ego[1], 0.0])
    base.ego.sync_world()
    for tv, (s, d, v, vd) in zip(base.tvs, traffic, strict=True):
        tv.state = np.array([s, v, d, vd])
        tv.sync_world()
    obs = base._observe()
    assert env.observation_space.contains(obs)
    assert all(np.all(np.isfinite(v)) for v in obs.values())
    table = obs["tvs"]
    present = table[:, TV_FEATURES.index("presence")] > 0
    grid = base.config.observation.grid
    for i, (s, *_rest) in enumerate(traffic):  # seen exactly when within the sensor range
        offset = s - ego[0]
        if -grid.range_back + 1.0 < offset < grid.range_front - 1.0:
            assert present[i]
        elif not (-grid.range_back - 1.0 <= offset <= grid.range_front + 1.0):
            assert not present[i]
    p = table[present][:, [TV_FEATURES.index("p_lk"), TV_FEATURES.index("p_lc")]]
    assert np.allclose(p.sum(axis=1), 1.0) and not math.isnan(float(obs["occupancy"].sum()))
    env.close()
