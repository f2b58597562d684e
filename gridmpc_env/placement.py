"""Per-episode placement of the scripted TVs and queues relative to the EV.

Works on the plain config mapping after its ranges and choices are drawn
(:meth:`gridmpc_env.config.EnvConfig.episode`): lanes given relative to the EV
(``ego``, ``beside_ego``, ...) become lane indices, ``s_ahead`` becomes ``s``, a told
``lc_direction: ego`` becomes left or right, and every queue becomes TVs appended after
the scripted ones. Random draws (``beside_ego``, ``any``) come from ``rng`` in TV order.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gridmpc_env._validation import ConfigError


def place(data: Mapping[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """The concrete config mapping of one episode (no relative placement, no queues)."""
    out = dict(data)
    road, ego = data["road"], data["ego"]
    width, lanes = float(road["lane_width"]), int(road["lanes"])
    ego_lane = int(min(max(np.floor(float(ego["d"]) / width), 0), lanes - 1))
    tvs = []
    for i, tv in enumerate(data.get("tvs") or ()):
        tv = dict(tv)
        if tv.get("lane") is not None:
            lane = resolve_lane(tv["lane"], ego_lane, lanes, rng, f"tvs[{i}].lane")
            tv.update(d=(lane + 0.5) * width, lane=None)
        if tv.get("s_ahead") is not None:
            tv.update(s=float(ego["s"]) + float(tv["s_ahead"]), s_ahead=None)
        tv["lc_direction"] = _told_direction(tv.get("lc_direction", "auto"), float(tv.get("d", 1.75)), ego_lane, width)
        tvs.append(tv)
    behaviour = data.get("tv_behaviour") or {}
    for i, queue in enumerate(data.get("queues") or ()):
        tvs += _queue_tvs(queue, ego, ego_lane, lanes, width, behaviour, rng, f"queues[{i}]")
    out.update(tvs=tvs, queues=[])
    return out


def resolve_lane(spec: Any, ego_lane: int, lanes: int, rng: np.random.Generator, key: str) -> int:
    """A lane index from an index or a spec relative to the EV's lane (``LaneSpec``)."""
    if isinstance(spec, int) and not isinstance(spec, bool):
        if not 0 <= spec < lanes:
            raise ConfigError(f"{key}: lane {spec} does not exist on a road of {lanes} lanes")
        return spec
    neighbours = [lane for lane in (ego_lane - 1, ego_lane + 1) if 0 <= lane < lanes]
    if spec == "ego":
        return ego_lane
    if spec == "any":
        return int(rng.integers(lanes))
    if spec == "beside_ego":
        if not neighbours:
            raise ConfigError(f"{key}: the EV's lane has no neighbour on a road of {lanes} lane(s)")
        return neighbours[int(rng.integers(len(neighbours)))]
    side = ego_lane + 1 if spec == "left_of_ego" else ego_lane - 1
    if spec in ("left_of_ego", "right_of_ego") and 0 <= side < lanes:
        return side
    raise ConfigError(f"{key}: no lane '{spec}' with the EV in lane {ego_lane} of {lanes}")


def _told_direction(direction: str, d: float, ego_lane: int, width: float) -> str:
    if direction != "ego":
        return direction
    lane = int(np.floor(d / width))
    if lane == ego_lane:
        return "auto"
    return "right" if ego_lane < lane else "left"


def _queue_tvs(
    queue: Mapping[str, Any], ego: Mapping[str, Any], ego_lane: int, lanes: int, width: float,
    behaviour: Mapping[str, Any], rng: np.random.Generator, key: str,
) -> list[dict[str, Any]]:  # fmt: skip
    """The TVs of one queue, rearmost first; the frontmost carries ``lead_events``."""
    count = int(queue.get("count", 3))
    if count == 0:
        return []
    lane = resolve_lane(queue.get("lane", "ego"), ego_lane, lanes, rng, f"{key}.lane")
    speed = float(queue.get("speed", 0.0))
    length = float(queue.get("length", 5.0))
    gap = queue.get("gap")
    if gap is None:  # IDM's equilibrium gap s* = s_0 + v T: the followers start neither braking nor closing up
        gap = float(behaviour.get("distance", 5.0)) + speed * float(behaviour.get("time_gap", 1.5))
    d = (lane + 0.5) * width
    told = _told_direction(queue.get("lc_direction", "auto"), d, ego_lane, width)
    s_tail = float(ego["s"]) + float(queue.get("s_ahead", 100.0))
    tvs = []
    for k in range(count):
        tvs.append({
            "s": s_tail + k * (length + float(gap)), "d": d, "speed": speed,
            "reference_speed": queue.get("reference_speed"), "length": length,
            "width": float(queue.get("width", 2.0)), "p_lc": float(queue.get("p_lc", 0.0)), "p_lk": None,
            "lc_direction": told, "maneuver": "lk", "follow": True,
            "events": list(queue.get("lead_events") or ()) if k == count - 1 else [],
        })  # fmt: skip
    return tvs
