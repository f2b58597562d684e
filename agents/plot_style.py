"""One colour, marker, line style and name per agent, the same in every panel of every figure.

An agent derived from another keeps its colour, so that a figure reads as families:
``shield:sac`` is SAC's colour with a square marker (hatched bars), a name with planner
settings (``shield:sac:shield_search=2``, ``smpc_fmpc:acceptance_margin=1.5``) a lighter tint
of it with a diamond (cross-hatched bars)."""

from __future__ import annotations

AGENT_LABELS = {"smpc": "SMPC", "smpc_fmpc": "SMPC + FMPC", "idm": "IDM / MOBIL", "ppo": "PPO", "sac": "SAC"}
"""How figures and tables name the agents."""
AGENT_COLORS = {"smpc": "#1f77b4", "smpc_fmpc": "#ff7f0e", "idm": "#2ca02c", "ppo": "#d62728", "sac": "#9467bd"}
"""matplotlib's first five colours, fixed per agent (not per position in a list)."""
AGENT_STYLES = {"smpc": "-", "smpc_fmpc": "--", "idm": ":"}
_SPARE = ("#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
"""Colours for base agents not listed (an ``sb3:<model.zip>``), in the order they are first asked for."""
_assigned: dict[str, str] = {}
_TINT = 0.45
"""Share of white mixed into the base colour for a variant with settings."""


def _family(agent: str) -> tuple[str, bool, bool]:
    """``(base agent, shielded, has settings)``: ``shield:sac:shield_search=2`` is
    ``("sac", True, True)``."""
    from agents import SHIELD_PREFIX, split_settings

    name, settings = split_settings(agent)
    return name.removeprefix(SHIELD_PREFIX), name.startswith(SHIELD_PREFIX), bool(settings)


def _lighter(color: str, share: float = _TINT) -> str:
    from matplotlib.colors import to_hex, to_rgb

    r, g, b = (c + (1.0 - c) * share for c in to_rgb(color))
    return to_hex((r, g, b))


def agent_color(agent: str) -> str:
    base, _, varied = _family(agent)
    if base in AGENT_COLORS:
        color = AGENT_COLORS[base]
    else:
        if base not in _assigned:
            _assigned[base] = _SPARE[len(_assigned) % len(_SPARE)]
        color = _assigned[base]
    return _lighter(color) if varied else color


def agent_marker(agent: str) -> str:
    """``o`` for an agent as it is, ``s`` behind the shield, ``D`` with planner settings."""
    _, shielded, varied = _family(agent)
    return "D" if varied else ("s" if shielded else "o")


def agent_hatch(agent: str) -> str | None:
    """Bar hatching that tells a shielded agent (``//``) and one with settings (``xx``) from its base."""
    _, shielded, varied = _family(agent)
    return "xx" if varied else ("//" if shielded else None)


def agent_label(agent: str) -> str:
    return AGENT_LABELS.get(agent, agent)


def agent_style(agent: str) -> str:
    return AGENT_STYLES.get(_family(agent)[0], "-")
