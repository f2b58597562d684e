"""Headless rgb_array frames show the road, the EV (blue) and the TVs (red / orange)."""

from __future__ import annotations

import numpy as np
import pytest

from gridmpc_env.vehicles import EV_COLOR, TV_COLORS

THESIS = ["thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv"]


def _pixels_of(frame: np.ndarray, color: tuple[int, int, int]) -> int:
    return int(np.all(np.abs(frame.astype(int) - np.array(color)) <= 10, axis=-1).sum())


@pytest.mark.parametrize("scenario", THESIS)
def test_frame_shows_ev_and_tvs(make_env, scenario: str) -> None:
    env = make_env(scenario, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.67, 0.0]))
    frame = env.render()
    cfg = env.unwrapped.config.render
    assert frame.shape == (cfg.screen_height, cfg.screen_width, 3) and frame.dtype == np.uint8
    assert frame.mean() > 40  # not black
    assert _pixels_of(frame, EV_COLOR) > 50
    assert _pixels_of(frame, TV_COLORS[0]) > 50
    if scenario == "thesis_curved_two_tv":
        assert _pixels_of(frame, TV_COLORS[1]) > 50


def test_render_without_mode_warns_and_returns_none(make_env) -> None:
    env = make_env("thesis_linear_lk")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
