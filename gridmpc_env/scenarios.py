"""Scenario presets (``configs/scenarios/*.yaml``) and the seeded random traffic sampler."""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gridmpc_env._validation import ConfigError, deep_merge
from gridmpc_env.config import EnvConfig, RandomTrafficConfig, TVConfig, lc_target_lane
from gridmpc_env.road import RoadGeometry


def config_dir(kind: str) -> Path:
    """Folder of the shipped YAML configs of ``kind`` (scenarios, agents, benchmarks).

    The configs of the checkout this package is imported from, where there is one (an
    editable install, or a second checkout such as a git worktree put first on the path:
    its own configs, not the installed one's); else the installed package
    ``gridmpc_env.configs`` (``configs/`` under that name, see pyproject).
    """
    checkout = Path(__file__).resolve().parent.parent / "configs"
    root = checkout if (checkout / "agents").is_dir() else Path(str(resources.files("gridmpc_env.configs")))
    folder = root / kind
    if not folder.is_dir():
        raise FileNotFoundError(f"config folder '{kind}' not found under {root}; is gridmpc installed?")
    return folder


def available(kind: str) -> list[str]:
    """Names of the shipped configs of ``kind`` (scenarios, agents, benchmarks)."""
    return sorted(p.stem for p in config_dir(kind).glob("*.yaml"))


def available_scenarios() -> list[str]:
    """Names of the shipped scenario presets."""
    return available("scenarios")


def resolve_config(kind: str, name_or_path: str | Path, what: str) -> Path:
    """The YAML file of a shipped config name of ``kind``, or a given YAML path.

    Raises a ConfigError that lists the available names (``what`` names the thing, e.g.
    "scenario") when a name is unknown, or says the file is missing for a path.
    """
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ConfigError(f"{what} file not found: {path}")
        return path
    path = config_dir(kind) / f"{name_or_path}.yaml"
    if not path.is_file():
        names = ", ".join(available(kind))
        raise ConfigError(f"unknown {what} '{name_or_path}' (available: {names}; or give a YAML path)")
    return path


def read_yaml(path: Path) -> dict[str, Any]:
    """Load a YAML mapping with ``yaml.safe_load``; an empty file is an empty mapping.

    Parsed once per file version (path, modification time, size): a training env rebuilds
    its scenario at every reset, and parsing was a fifth of that. The caller gets a copy."""
    stat = path.stat()
    return copy.deepcopy(_parse_yaml(str(path), stat.st_mtime_ns, stat.st_size))


@functools.lru_cache(maxsize=256)
def _parse_yaml(path: str, mtime_ns: int, size: int) -> dict[str, Any]:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err})") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return dict(data)


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Full, validated env config of a preset name or a YAML path.

    Args:
        name_or_path: a name from :func:`available_scenarios` or a path to a YAML file.
        overrides: optional nested overrides merged on top of the file.

    Returns:
        A plain dict, every key present, usable as ``gym.make(..., config=...)``.

    Raises:
        ValueError: unknown name (the message lists the available ones), unknown key or
            bad value (the message names the key).

    Example:
        >>> load_scenario("thesis_linear_lk")["ego"]["model"]
        'point_mass'
    """
    path = resolve_config("scenarios", name_or_path, "scenario")
    data = read_yaml(path)
    data.setdefault("name", path.stem)
    if overrides:
        data = deep_merge(data, overrides)
    return EnvConfig.from_dict(data).to_dict()


LC_DURATION = 8.0
"""Time a TV needs for a lane change under the default bounds [s] (used to foresee conflicts)."""


def sample_traffic(
    traffic: RandomTrafficConfig,
    config: EnvConfig,
    geometry: RoadGeometry,
    rng: np.random.Generator,
    scripted: Sequence[TVConfig] = (),
) -> tuple[TVConfig, ...]:
    """Draw TVs for one episode: count, lanes, gaps, speeds, probabilities, maneuvers.

    TVs start on lane centres around the EV, at least ``min_gap`` apart (bumper to
    bumper) from every vehicle in the same lane, the ``scripted`` TVs included. TVs
    sharing a lane share its speed, and the actual maneuver is drawn from the told
    probabilities, so TVs sometimes take their low-probability maneuver. TVs that do not
    see each other follow their own LQR, so with ``reject_meeting`` a draw in which two
    random TVs would meet during the episode is redrawn; after many failures the count is
    lowered.
    """
    count = int(rng.integers(traffic.count[0], traffic.count[1] + 1))
    if count == 0:
        return ()
    for attempt in range(400):
        n = max(traffic.count[0], count - attempt // 100, 1)
        tvs = _draw_tvs(n, traffic, config, geometry, rng, scripted)
        if tvs is not None and not (traffic.reject_meeting and _tvs_meet(tvs, geometry, config.duration)):
            return tvs
    raise RuntimeError(f"could not place {count} non-conflicting TVs; widen traffic.s_ahead or lower traffic.count")


def _draw_tvs(
    count: int, traffic: RandomTrafficConfig, config: EnvConfig, geometry: RoadGeometry, rng: np.random.Generator,
    scripted: Sequence[TVConfig] = (),
) -> tuple[TVConfig, ...] | None:  # fmt: skip
    ego = config.ego
    lane_speed = rng.uniform(*traffic.speed, size=geometry.lanes)
    placed: list[tuple[float, int, float]] = [(ego.s, geometry.lane_index(ego.d), ego.length)]
    placed += [(tv.s, geometry.lane_index(tv.d), tv.length) for tv in scripted]
    tvs: list[TVConfig] = []
    length = 5.0
    for _ in range(50 * count):  # rejection sampling of non-overlapping starts
        if len(tvs) == count:
            return tuple(tvs)
        lane = int(rng.integers(geometry.lanes))
        s = ego.s + float(rng.uniform(*traffic.s_ahead))
        if not 0.0 <= s <= geometry.length or any(
            lane == lane_o and abs(s - s_o) < traffic.min_gap + (length + length_o) / 2
            for s_o, lane_o, length_o in placed
        ):
            continue
        direction = _direction(traffic, lane, geometry.lanes, rng)
        can_change = lc_target_lane(lane, direction, geometry.lanes) is not None
        p_lc = float(rng.uniform(*traffic.p_lc)) if can_change else 0.0
        placed.append((s, lane, length))
        tvs.append(
            TVConfig(
                s=s,
                d=float(geometry.lane_centre(lane)),
                speed=float(lane_speed[lane]),
                length=length,
                p_lk=1.0 - p_lc,
                p_lc=p_lc,
                maneuver="lc" if rng.random() < p_lc else "lk",
                maneuver_start=float(rng.uniform(*traffic.maneuver_start)),
                lc_direction=direction,  # type: ignore[arg-type]
            )
        )
    return tuple(tvs) if len(tvs) == count else None


def _direction(traffic: RandomTrafficConfig, lane: int, lanes: int, rng: np.random.Generator) -> str:
    """A random TV's LC direction: auto, or left / right at random among those that exist."""
    if traffic.lc_direction == "auto":
        return "auto"
    options = [side for side, target in (("left", lane + 1), ("right", lane - 1)) if 0 <= target < lanes]
    return options[int(rng.integers(len(options)))] if options else "auto"


def _tvs_meet(tvs: tuple[TVConfig, ...], geometry: RoadGeometry, duration: float, margin: float = 3.0) -> bool:
    """Whether two TVs' nominal paths (constant speed, linear lane change) come within ``margin``."""
    if len(tvs) < 2:
        return False
    t = np.arange(0.0, duration + 1e-9, 0.25)
    s = np.array([tv.s + tv.speed * t for tv in tvs])
    d = np.empty_like(s)
    for k, tv in enumerate(tvs):
        lane = geometry.lane_index(tv.d)
        target = lc_target_lane(lane, tv.lc_direction, geometry.lanes) if tv.maneuver == "lc" else lane
        progress = np.clip((t - tv.maneuver_start) / LC_DURATION, 0.0, 1.0)
        d[k] = tv.d + progress * (float(geometry.lane_centre(target if target is not None else lane)) - tv.d)
    lengths = np.array([tv.length for tv in tvs])
    widths = np.array([tv.width for tv in tvs])
    near_s = np.abs(s[:, None] - s[None]) < (lengths[:, None, None] + lengths[None, :, None]) / 2 + margin
    near_d = np.abs(d[:, None] - d[None]) < (widths[:, None, None] + widths[None, :, None]) / 2 + 0.5
    meet = (near_s & near_d).any(axis=-1)
    np.fill_diagonal(meet, False)
    return bool(meet.any())
