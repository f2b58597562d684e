"""Bad input is refused with an error that names the key or value."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import gridmpc_env
from gridmpc_env import EnvConfig, load_scenario


def _make(**config):
    return gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk", config=config)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"roads": {}}, "unknown config key 'roads'"),
        ({"road": {"lane": 3}}, "unknown config key 'road.lane'"),
        ({"tvs": [{"s": 60.0, "speeed": 27.0}]}, "unknown config key 'tvs[0].speeed'"),
        ({"road": {"lanes": -1}}, "road.lanes: must be >= 1"),
        ({"road": {"lane_width": 0.0}}, "road.lane_width: must be > 0"),
        ({"road": {"lanes": "two"}}, "road.lanes: expected an integer"),
        ({"duration": "long"}, "duration: expected a number"),
        ({"ego": {"model": "unicycle"}}, "ego.model: 'unicycle' is not one of"),
        ({"ego": {"accel": [3.0, -6.0]}}, "ego.accel: lower bound must be < upper bound"),
        ({"tvs": [{"s": 60.0, "d": 9.0}]}, "tvs[0].d: TV 0 is off the road"),
        ({"tvs": [{"s": 60.0, "d": 0.5}]}, "tvs[0].d: TV 0 is off the road"),
        ({"tvs": [{"s": 12.0, "d": 1.75}]}, "tvs[0]: TV 0 at (s=12.0, d=1.75) overlaps the EV"),
        ({"tvs": [{"s": 60.0}, {"s": 63.0, "d": 2.5}]}, "tvs[1]: TV 1 at (s=63.0, d=2.5) overlaps TV 0"),
        ({"tvs": [{"s": 60.0, "p_lk": 0.5, "p_lc": 0.6}]}, "tvs[0].p_lc: p_lk + p_lc must be 1"),
        ({"tvs": [{"s": 60.0, "p_lk": 0.0, "p_lc": 1.0, "lc_direction": "right"}]}, "tvs[0].lc_direction"),
        ({"simulation_frequency": 7}, "simulation_frequency: must be a multiple of policy_frequency"),
        ({"observation": {"grid": {"cell_s": 0.3}}}, "observation.grid.cell_s: 1 / cell_s must be a whole number"),
        ({"observation": {"max_tvs": 0}}, "observation.max_tvs: must be >= 1"),
        ({"traffic": {"count": [1, 9]}}, "observation.max_tvs: must be >= the number of TVs (10)"),
        ({"tv_model": {"noise_std": [0.3, -1.0]}}, "tv_model.noise_std: must be >= 0"),
        ({"road": {"curvature": 0.1}}, "road.curvature"),
    ],
)
def test_bad_config_names_the_problem(config, message: str) -> None:
    with pytest.raises(ValueError) as err:
        _make(**config)
    assert message in str(err.value)


def test_unknown_scenario_lists_available_names() -> None:
    with pytest.raises(ValueError, match=r"unknown scenario 'thesis_lineer'.*thesis_linear_lk"):
        load_scenario("thesis_lineer")


def test_scenario_yaml_path_and_bad_yaml(tmp_path: Path) -> None:
    good = tmp_path / "mine.yaml"
    good.write_text("duration: 12.0\ntraffic: {count: [2, 2]}\n")
    config = load_scenario(good)
    assert config["name"] == "mine" and config["duration"] == 12.0 and config["traffic"]["count"] == [2, 2]
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_scenario(bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        load_scenario(top)
    with pytest.raises(ValueError, match="scenario file not found"):
        load_scenario(tmp_path / "missing.yaml")


def test_full_config_round_trips() -> None:
    for name in gridmpc_env.available_scenarios():
        config = load_scenario(name)
        assert EnvConfig.from_dict(config).to_dict() == config


def test_thesis_tables_are_the_presets() -> None:
    lk, lc, curved = (load_scenario(n) for n in ("thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv"))
    for cfg in (lk, lc, curved):
        ego = cfg["ego"]
        assert (ego["s"], ego["speed"], ego["d"], ego["reference_speed"]) == (10.0, 26.0, 1.75, 30.0)
        assert cfg["tvs"][0]["s"] == 40.0 and cfg["tvs"][0]["speed"] == 27.0 and cfg["tvs"][0]["d"] == 1.75
    assert lk["ego"]["model"] == "point_mass" and lk["tvs"][0]["p_lk"] == 1.0 and lk["ego"]["reference_lane"] == 0
    assert lc["ego"]["model"] == "bicycle" and lc["tvs"][0]["p_lc"] == 1.0 and lc["ego"]["reference_lane"] == 1
    assert curved["road"]["curve_start"] == 200.0 and curved["road"]["curvature"] == 0.002
    assert [tv["p_lk"] for tv in curved["tvs"]] == [0.8, 0.8]
    assert curved["tvs"][1]["s"] == 90.0 and curved["tvs"][1]["d"] == 5.25


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([np.nan, 0.0]), "action must be finite"),
        (np.array([0.0, np.inf]), "action must be finite"),
        (np.zeros(3), "action must have shape (2,)"),
        (np.zeros((1, 2)), "action must have shape (2,)"),
        ("fast", "action must be numeric"),
    ],
)
def test_bad_action_names_the_problem(action, message: str) -> None:
    env = _make()
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert message in str(err.value)


def test_bad_render_mode() -> None:
    with pytest.raises(ValueError, match="render_mode"), pytest.warns(UserWarning, match="render_mode"):
        gym.make("gridmpc-highway-v0", render_mode="video")


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_an_integer_key_refuses_nan_and_infinity_by_name(value: float) -> None:
    with pytest.raises(ValueError, match=r"policy_frequency: expected an integer"):
        EnvConfig.from_dict({"policy_frequency": value})


def test_a_yaml_file_is_parsed_once_per_version_and_every_reader_gets_its_own_copy(tmp_path) -> None:
    import os

    from gridmpc_env.scenarios import read_yaml

    path = tmp_path / "s.yaml"
    path.write_text("road: {lanes: 3}\n")
    first = read_yaml(path)
    first["road"]["lanes"] = 99  # a caller's change stays its own
    assert read_yaml(path) == {"road": {"lanes": 3}}
    path.write_text("road: {lanes: 4, curvature: 0.001}\n")
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 1_000_000))
    assert read_yaml(path) == {"road": {"lanes": 4, "curvature": 0.001}}  # a new version is read anew


def test_a_second_checkout_reads_its_own_configs(tmp_path) -> None:
    """A git worktree put first on the path (``bench_planner --baseline``) must read its own
    configs, not the installed checkout's, or an old revision reads new keys."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    shutil.copytree(root / "gridmpc_env", tmp_path / "gridmpc_env", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(root / "configs", tmp_path / "configs")
    code = "from gridmpc_env.scenarios import config_dir; print(config_dir('agents'))"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True,
                         env={"PATH": "", "PYTHONPATH": str(tmp_path)})  # fmt: skip
    assert Path(out.stdout.strip()) == tmp_path / "configs" / "agents"
