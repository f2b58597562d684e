"""Thesis-style figures of episodes (chapter 4), SMPC vs SMPC+FMPC side by side:
frames with fading past boxes (Fig. 4.1 / 4.5 / 4.9), |dx| and |dy| to each TV
(4.2 / 4.6 / 4.10), control signals (4.3 / 4.7 / 4.11), velocities (4.4 / 4.8 / 4.12),
and an animated GIF with the planned trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.patches import Rectangle

from agents.episode import EpisodeLog
from agents.metrics import FALLBACKS
from agents.plot_style import agent_color, agent_label, agent_style
from gridmpc_env.grid.plotting import EV_COLOR, TV_COLORS, draw_region, draw_road


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)  # atomic
    return path


def _box(ax, s, d, length, width, color, alpha):
    ax.add_patch(Rectangle((s - length / 2, d - width / 2), length, width, facecolor=color, edgecolor=color,
                           alpha=alpha, lw=0.8))  # fmt: skip


def frames(logs: Sequence[EpisodeLog], path: Path, times: Sequence[float]) -> Path:
    """Snapshots at ``times`` (rows) per agent (columns), past boxes fading over 3 s."""
    fig, axes = plt.subplots(len(times), len(logs), figsize=(6.5 * len(logs), 1.5 * len(times)), squeeze=False)
    for col, log in enumerate(logs):
        t = log.array("time")
        ego = log.array("ego")
        tvs = log.tvs
        for row, when in enumerate(times):
            ax = axes[row, col]
            k = int(np.argmin(np.abs(t - when)))
            s_now = ego[k, 0]
            draw_road(ax, (s_now - 30.0, s_now + 70.0), *log.road)
            for back, alpha in ((15, 0.12), (10, 0.22), (5, 0.4), (0, 1.0)):
                j = max(k - back, 0)
                _box(ax, ego[j, 0], ego[j, 1], *log.ev_size, EV_COLOR, alpha)
                for i, tv in enumerate(tvs[j]):
                    _box(ax, tv[0], tv[2], log.tv_sizes[i][0], log.tv_sizes[i][1], TV_COLORS[i % 2], alpha)
            ax.set_title(f"{agent_label(log.agent)}, t = {t[k]:.1f} s", fontsize=8)
            ax.set_xlabel("")
            ax.tick_params(labelsize=7)
    fig.suptitle(f"{logs[0].scenario}: EV blue, TVs red / orange, fading boxes: past 3 s", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def distances(logs: Sequence[EpisodeLog], path: Path) -> Path:
    """|dx| and |dy| between the EV's and each TV's centre over time."""
    n_tv = len(logs[0].tvs[0])
    fig, axes = plt.subplots(2, max(n_tv, 1), figsize=(6 * max(n_tv, 1), 5), squeeze=False)
    for log in logs:
        t, ego = log.array("time"), log.array("ego")
        tvs = np.array(log.tvs)
        for i in range(n_tv):
            look = {"ls": agent_style(log.agent), "color": agent_color(log.agent), "label": agent_label(log.agent)}
            axes[0, i].plot(t, np.abs(ego[:, 0] - tvs[:, i, 0]), **look)
            axes[1, i].plot(t, np.abs(ego[:, 1] - tvs[:, i, 2]), **look)
    for i in range(n_tv):
        axes[0, i].set_title(f"to TV {i + 1}", fontsize=9)
        axes[0, i].set_ylabel("|dx| [m]")
        axes[1, i].set_ylabel("|dy| [m]")
        axes[1, i].set_xlabel("t [s]")
        axes[0, i].legend(fontsize=8)
        for ax in axes[:, i]:
            ax.grid(alpha=0.3)
    fig.suptitle(f"{logs[0].scenario}: longitudinal and lateral distance between the CoGs", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def controls(logs: Sequence[EpisodeLog], path: Path) -> Path:
    """The two inputs over time; failsafe steps marked."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    names = logs[0].input_names
    units = {"a_s": "m/s^2", "a_d": "m/s^2", "a": "m/s^2", "delta": "rad"}
    for log in logs:
        t, u = log.array("time"), log.array("inputs")
        color = agent_color(log.agent)
        for j in range(2):
            axes[j].step(t, u[:, j], agent_style(log.agent), color=color, where="post", label=agent_label(log.agent))
        fallback = [k for k, a in enumerate(log.applied) if a in FALLBACKS]
        if fallback:
            axes[0].plot(t[fallback], u[fallback, 0], "o", ms=5, mfc="none", mec=color,
                         label=f"{agent_label(log.agent)}: failsafe")  # fmt: skip
    for j in range(2):
        axes[j].set_ylabel(f"{names[j]} [{units.get(names[j], '')}]")
        axes[j].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"{logs[0].scenario}: EV control signals", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def velocities(logs: Sequence[EpisodeLog], path: Path) -> Path:
    """Longitudinal and lateral velocity of the EV over time."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for log in logs:
        t, ego = log.array("time"), log.array("ego")
        look = {"ls": agent_style(log.agent), "color": agent_color(log.agent), "label": agent_label(log.agent)}
        axes[0].plot(t, ego[:, 2], **look)
        axes[1].plot(t, ego[:, 3], **look)
    axes[0].set_ylabel("v_x [m/s]")
    axes[1].set_ylabel("v_y [m/s]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{logs[0].scenario}: EV velocities (road frame)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def animation(log: EpisodeLog, path: Path, every: int = 2, window: tuple[float, float] | None = None) -> Path:
    """GIF in the road frame: vehicles, the SMPC plan (blue), the failsafe plan (orange)
    and the current SMPC regions; only the steps in ``window`` [s] if given."""
    t, ego = log.array("time"), log.array("ego")
    fig, ax = plt.subplots(figsize=(9, 2.7))

    def draw(k: int) -> None:
        ax.clear()
        s_now = ego[k, 0]
        draw_road(ax, (s_now - 25.0, s_now + 90.0), *log.road)
        step = log.steps[k]
        regions = step.get("smpc_regions")
        if regions is not None:
            for h in range(0, len(regions["valid"]), 3):
                if regions["valid"][h]:
                    draw_region(ax, regions["vertices"][h])
        _box(ax, ego[k, 0], ego[k, 1], *log.ev_size, EV_COLOR, 1.0)
        for i, tv in enumerate(log.tvs[k]):
            _box(ax, tv[0], tv[2], log.tv_sizes[i][0], log.tv_sizes[i][1], TV_COLORS[i % 2], 1.0)
        for key, color in (("smpc_trajectory", "#1f3fbf"), ("fmpc_trajectory", "#ff8c00")):
            traj = step.get(key)
            if traj is not None and np.all(np.isfinite(traj)):
                ax.plot(traj[:, 0], traj[:, 2], ".-", color=color, ms=3, lw=0.8)
        ax.set_title(f"{log.scenario}, {agent_label(log.agent)}: t = {t[k]:.1f} s, "
                     f"applied: {step.get('applied', '')}", fontsize=9)  # fmt: skip
        ax.set_xlabel("s [m]; dots: SMPC plan (blue), failsafe plan (orange); shaded: the SMPC's regions of "
                      "steps 1, 4, 7, 10 (each where the EV is planned then)", fontsize=7)  # fmt: skip
        fig.subplots_adjust(bottom=0.22)

    frames = [k for k in range(0, len(t), every) if window is None or window[0] <= t[k] <= window[1]]
    anim = FuncAnimation(fig, draw, frames=frames or range(0, len(t), every))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.gif")
    anim.save(tmp, writer=PillowWriter(fps=max(1, int(5 / every))))
    plt.close(fig)
    tmp.replace(path)
    return path
