"""One colour, line style and name per agent, the same in every panel of every figure."""

from __future__ import annotations

AGENT_LABELS = {"smpc": "SMPC", "smpc_fmpc": "SMPC + FMPC", "idm": "IDM / MOBIL", "ppo": "PPO", "sac": "SAC"}
"""How figures and tables name the agents."""
AGENT_COLORS = {"smpc": "#1f77b4", "smpc_fmpc": "#ff7f0e", "idm": "#2ca02c", "ppo": "#d62728", "sac": "#9467bd"}
"""matplotlib's first five colours, fixed per agent (not per position in a list)."""
AGENT_STYLES = {"smpc": "-", "smpc_fmpc": "--", "idm": ":"}
_SPARE = ("#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
"""Colours for agents not listed (an ``sb3:<model.zip>``), in the order they are first asked for."""
_assigned: dict[str, str] = {}


def agent_color(agent: str) -> str:
    if agent in AGENT_COLORS:
        return AGENT_COLORS[agent]
    if agent not in _assigned:
        _assigned[agent] = _SPARE[len(_assigned) % len(_SPARE)]
    return _assigned[agent]


def agent_label(agent: str) -> str:
    return AGENT_LABELS.get(agent, agent)


def agent_style(agent: str) -> str:
    return AGENT_STYLES.get(agent, "-")
