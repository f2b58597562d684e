"""Figures read as families of agents, and their legends and labels stay on the page."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents import benchmark
from agents.bench_plots import _tick_labels, _wrap, bar_charts, speed_vs_collision
from agents.plot_style import AGENT_COLORS, agent_color, agent_hatch, agent_marker


def test_a_derived_agent_keeps_its_base_agents_colour_and_differs_by_marker() -> None:
    assert agent_color("shield:sac") == AGENT_COLORS["sac"]
    assert agent_color("shield:sac:shield_search=2") not in (AGENT_COLORS["sac"], *AGENT_COLORS.values())
    assert agent_color("shield:sb3:models/x.zip") == agent_color("sb3:models/x.zip")
    looks = {(agent_marker(a), agent_hatch(a)) for a in ("sac", "shield:sac", "shield:sac:shield_search=2")}
    assert len(looks) == 3


def test_long_scenario_names_wrap_at_option_boundaries_and_drop_the_shared_prefix() -> None:
    assert _wrap("family:cut_in:tv_behaviour=responsible", 12).splitlines() == [
        "family", "cut_in", "tv_", "behaviour=", "responsible"]  # fmt: skip
    assert "lanes_count=3" in _wrap("highway-v0:lanes_count=3", 12).splitlines()
    assert _tick_labels(["family:a:x=1", "family:b"], 12) == ["a\nx=1", "b"]
    assert _tick_labels(["thesis_linear_lk"], 20) == ["thesis_linear_lk"]


@pytest.mark.parametrize("draw", [bar_charts, speed_vs_collision])
def test_the_legend_of_eleven_agents_stays_inside_the_figure(draw, tmp_path: Path, monkeypatch) -> None:
    """rl_hard runs 11 agents: one legend row of their names ran off both sides of the page."""
    import matplotlib.pyplot as plt

    agents = ["ppo", "shield:ppo", "shield:ppo:shield_search=2", "sac", "shield:sac", "shield:sac:shield_search=2",
              "shield:idm", "shield:idm:shield_search=2", "smpc_fmpc", "smpc", "idm"]  # fmt: skip
    scenarios = [f"family:cut_in:tv_behaviour={b}" for b in ("responsible", "non_reactive")]
    rows = [{"scenario": s, "agent": a, "status": "ok", "collision": float(i % 2), "mean_speed": 20.0 + i,
             "rms_jerk": 1.0, "min_gap": 10.0, "failsafe_rate": 0.1, "planner_ms_p50": 1.0}
            for s in scenarios for a in agents for i in range(3)]  # fmt: skip
    figures = []
    monkeypatch.setattr("agents.bench_plots.save_figure", lambda fig, path: figures.append(fig))
    draw(benchmark.summarize(rows), tmp_path / "plot.png")
    (fig,) = figures
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    (legend,) = fig.legends
    assert len(legend.get_texts()) == len(agents)
    for text in legend.get_texts():
        box = text.get_window_extent(renderer)
        assert page.x0 <= box.x0 and box.x1 <= page.x1, text.get_text()
    plt.close(fig)
