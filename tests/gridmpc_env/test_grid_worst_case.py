"""Worst-case occupancy (thesis 3.3): sampled TV behaviour inside the modelled bounds
never leaves the worst-case occupied cells."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gridmpc_env.config import TVModelConfig
from gridmpc_env.grid import GridSettings, window_around
from gridmpc_env.grid.geometry import GridStrips
from gridmpc_env.grid.worst_case import across_steps, first_overlap, reachable_boxes, worst_case_grid
from gridmpc_env.tv_model import TVDynamics

H = 13
GRID = GridSettings()


def _footprint_cells(window, s, d, length, width):
    """Cells the rectangle overlaps (open intervals), as a boolean grid."""
    se, de = window.s_edges(), window.d_edges()
    hit_s = (se[:-1] < s + length / 2) & (se[1:] > s - length / 2)
    hit_d = (de[:-1] < d + width / 2) & (de[1:] > d - width / 2)
    return hit_s[:, None] & hit_d[None, :]


@settings(max_examples=60, deadline=None)
@given(
    v_s=st.floats(15.0, 35.0),
    v_d=st.floats(-0.8, 0.8),
    d=st.floats(1.0, 6.0),
    seed=st.integers(0, 2**31 - 1),
    noise_scale=st.floats(0.5, 10.0),
    observation_noise=st.booleans(),
)
def test_sampled_trajectories_stay_in_worst_case_cells(v_s, v_d, d, seed, noise_scale, observation_noise) -> None:
    cfg = TVModelConfig(noise_std=(0.3 * noise_scale, 0.05 * noise_scale), observation_noise=observation_noise)
    dyn = TVDynamics.from_config(cfg, 0.2)
    rng = np.random.default_rng(seed)
    true = np.array([100.0, v_s, d, v_d])
    w_max = np.array(cfg.observation_noise_bound)
    observed = true + rng.uniform(-1.0, 1.0, 4) * w_max  # any error within the bound
    boxes = reachable_boxes(observed[None], dyn, H, w_max)
    window = window_around(100.0, GRID, 7.0)
    worst = worst_case_grid(window, boxes, np.array([5.0]), np.array([2.0]))
    xi = true.copy()
    reference = np.array([0.0, rng.uniform(0, 40), rng.uniform(0, 7), 0.0])
    for h in range(H + 1):
        assert boxes[0, h, 0, 0] - 1e-9 <= xi[0] <= boxes[0, h, 0, 1] + 1e-9
        assert boxes[0, h, 1, 0] - 1e-9 <= xi[2] <= boxes[0, h, 1, 1] + 1e-9
        cells = _footprint_cells(window, xi[0], xi[2], 5.0, 2.0)
        assert not np.any(cells & ~worst[h]), f"step {h}: the TV left its worst-case cells"
        if rng.random() < 0.3:  # change maneuver / speed target at random times
            reference = np.array([0.0, rng.uniform(0, 40), rng.uniform(0, 7), 0.0])
        xi = dyn.step(xi, dyn.control(xi, reference, dyn.sample_noise(rng)))


def test_reachable_box_grows_and_obeys_velocity_limits() -> None:
    dyn = TVDynamics.from_config(TVModelConfig(), 0.2)
    boxes = reachable_boxes(np.array([[50.0, 39.5, 1.75, 0.9]]), dyn, 12)
    width_s = boxes[0, :, 0, 1] - boxes[0, :, 0, 0]
    assert np.all(np.diff(width_s) > 0)
    # s_max can gain at most 40 m/s: the speed limit caps u_max
    assert boxes[0, -1, 0, 1] <= 50.0 + 40.0 * 2.4 + 1e-9
    # lateral: v_d is capped at 1 m/s, so d_max grows at most 1 m/s
    assert boxes[0, -1, 1, 1] <= 1.75 + 1.0 * 2.4 + 1e-9
    # a TV at rest cannot reverse
    rest = reachable_boxes(np.array([[50.0, 0.0, 1.75, 0.0]]), dyn, 12)
    assert rest[0, -1, 0, 0] == 50.0


def test_worst_case_grid_ors_the_tvs() -> None:
    dyn = TVDynamics.from_config(TVModelConfig(), 0.2)
    window = window_around(60.0, GRID, 7.0)
    states = np.array([[80.0, 27.0, 1.75, 0.0], [110.0, 25.0, 5.25, 0.0]])
    size = np.array([5.0, 5.0]), np.array([2.0, 2.0])
    both = worst_case_grid(window, reachable_boxes(states, dyn, 12), *size)
    one = worst_case_grid(window, reachable_boxes(states[:1], dyn, 12), size[0][:1], size[1][:1])
    two = worst_case_grid(window, reachable_boxes(states[1:], dyn, 12), size[0][1:], size[1][1:])
    assert np.array_equal(both, one | two)


@settings(max_examples=40, deadline=None)
@given(v_s=st.floats(2.0, 35.0), v_d=st.floats(-0.9, 0.9), d=st.floats(1.0, 6.0))
def test_boxes_across_steps_hold_the_tv_between_samples(v_s, v_d, d) -> None:
    """Between two samples the TV's reach across the road (the monitor's closed form, in
    continuous time) stays inside the box of either sample made to span its neighbours."""
    from gridmpc_env.safety import reach

    dyn = TVDynamics.from_config(TVModelConfig(), 0.2)
    state = np.array([[100.0, v_s, d, v_d]])
    boxes = reachable_boxes(state, dyn, 14)
    spanning = across_steps(boxes, 0.0)  # steps 1..13
    lat = (float(dyn.u_min[1]), float(dyn.u_max[1]), float(dyn.v_min[1]), float(dyn.v_max[1]))
    for k in range(1, 14):
        t = np.linspace(0.2 * (k - 1), 0.2 * (k + 1), 41)
        d_lo, d_hi, _, _ = reach.bounds(d, v_d, t, *lat)
        # to 2 mm: the discrete extremes reach the speed bound at a step's end, not within it
        assert spanning[0, k - 1, 1, 0] <= d_lo.min() + 2e-3 and d_hi.max() - 2e-3 <= spanning[0, k - 1, 1, 1]
    assert np.array_equal(spanning[..., 0, :], boxes[:, 1:-1, 0, :])  # along the road: the step's own
    padded = across_steps(boxes, 0.4)
    assert np.allclose(padded[..., 1, 0], spanning[..., 1, 0] - 0.4) and np.allclose(
        padded[..., 1, 1], spanning[..., 1, 1] + 0.4
    )


def test_first_overlap_finds_the_step_whose_box_meets_an_occupied_cell() -> None:
    strips = GridStrips(np.array([0, 0, 0]), 0, 20, 8, 0.5, 0.25)  # 10 m x 2 m per step
    occupied = np.zeros((3, 20, 8), dtype=bool)
    occupied[1, 10, 4] = True  # s in [5, 5.5], d in [1, 1.25]
    half = np.full(3, 0.5)
    s, d = np.array([2.0, 2.0, 2.0]), np.array([1.1, 1.1, 1.1])
    assert first_overlap(occupied, strips, s, d, half, half) == -1
    assert first_overlap(occupied, strips, s + 3.0, d, half, half) == 1  # box [4.5, 5.5] x [0.6, 1.6]
    assert first_overlap(occupied, strips, s + 2.5, d, half, half) == -1  # [4, 5]: touches the cell's edge only
    assert first_overlap(occupied, strips, np.array([2.0, 2.0, 9.8]), d, half, half) == 2  # leaves the strip
