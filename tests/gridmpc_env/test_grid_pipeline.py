"""One planner step of grid work, end to end."""

from __future__ import annotations

import numpy as np

from gridmpc_env.config import TVModelConfig
from gridmpc_env.grid import GridSettings, RegionSettings
from gridmpc_env.grid.pipeline import GridPipeline
from gridmpc_env.tv_model import TVDynamics

DT, N = 0.2, 12


def _pipeline() -> GridPipeline:
    dyn = TVDynamics.from_config(TVModelConfig(), DT)
    return GridPipeline(GridSettings(), RegionSettings(), dyn, 7.0, 3.5, 2, (5.0, 2.0), (N, N))


def _plan(first: int, s0: float = 40.0, d: float = 1.75, v: float = 27.0) -> np.ndarray:
    t = DT * np.arange(first, first + N)
    return np.stack([s0 + v * t, np.full_like(t, d), np.full_like(t, v)], axis=-1)


def test_empty_road_has_full_width_regions() -> None:
    g = _pipeline().compute(np.zeros((8, 10)), _plan(1), _plan(2), DT)
    assert g.smpc_regions.valid.all() and g.fmpc_regions.valid.all()
    assert not g.bog.any() and not g.worst.any() and g.grid_ms > 0 and g.hull_ms > 0
    assert np.allclose(g.smpc_regions.vertices[..., 1].max(axis=1), 7.0)


def test_tv_beside_the_plan_bounds_the_regions() -> None:
    tvs = np.zeros((8, 10))
    tvs[0] = [1, 45.0, 27.0, 5.25, 0.0, 5.0, 2.0, 1.0, 0.0, 1.75]  # alongside on the left, keeps its lane
    g = _pipeline().compute(tvs, _plan(1), _plan(2), DT)
    assert g.smpc_regions.valid.all()
    # no SMPC region reaches into the TV's predicted footprint
    tv_s = g.prediction.mean[0, 0, 1 : N + 1, 0]
    top = g.smpc_regions.vertices[:, :, 1].max(axis=1)
    spans = (g.smpc_regions.vertices[:, :, 0].min(axis=1) < tv_s + 2.5) & (
        g.smpc_regions.vertices[:, :, 0].max(axis=1) > tv_s - 2.5
    )
    assert np.all(top[spans] <= 4.25 + 1e-9)
    # the worst case is larger than the BOG: the FMPC regions are never wider
    assert g.worst.sum() >= g.bog.sum()


def test_fmpc_only_grids_equal_the_fmpc_half_of_the_full_ones() -> None:
    """A re-plan computes only the FMPC's grids and regions: the same bits as in a full step
    (the strips still span both plans), and no SMPC steps."""
    tvs = np.zeros((8, 10))
    tvs[0] = [1, 52.0, 24.0, 5.25, -0.3, 5.0, 2.0, 0.6, 0.4, 1.75]  # ahead on the left, may cut in
    tvs[1] = [1, 30.0, 29.0, 1.75, 0.0, 4.5, 1.9, 1.0, 0.0, 1.75]  # behind in the EV's lane
    for offset in (0, 1):
        full = _pipeline().compute(tvs, _plan(1), _plan(1 + offset, v=22.0), DT, offset)
        fmpc = _pipeline().compute(tvs, _plan(1), _plan(1 + offset, v=22.0), DT, offset, smpc=False)
        for name in ("worst", "boxes", "tv_rows"):
            assert np.array_equal(getattr(full, name), getattr(fmpc, name)), name
        for got, want in zip(fmpc.fmpc_regions, full.fmpc_regions, strict=True):
            assert np.array_equal(got, want)
        assert fmpc.pog.shape[0] == fmpc.bog.shape[0] == len(fmpc.smpc_regions.valid) == 0


def test_a_tv_left_out_from_a_step_on_leaves_the_earlier_steps_as_they_were() -> None:
    """The in-lane failsafe across a lane line holds the TVs behind until the EV's body is
    inside the lane, then leaves them out: per FMPC step, the grid of all TVs before and
    the grid without them after."""
    tvs = np.zeros((8, 10))
    tvs[0] = [1, 52.0, 24.0, 5.25, -0.3, 5.0, 2.0, 0.6, 0.4, 1.75]  # ahead on the left, may cut in
    tvs[1] = [1, 30.0, 29.0, 1.75, 0.0, 4.5, 1.9, 1.0, 0.0, 1.75]  # behind in the EV's lane
    behind = np.zeros(8, dtype=bool)
    behind[1] = True
    plan = _plan(1, v=22.0)
    held = _pipeline().compute(tvs, _plan(1), plan, DT, 1, smpc=False)
    left_out = _pipeline().compute(tvs, _plan(1), plan, DT, 1, behind, smpc=False)
    per_step = np.zeros((8, N), dtype=bool)
    per_step[1, 5:] = True  # from FMPC step 6 on
    mixed = _pipeline().compute(tvs, _plan(1), plan, DT, 1, per_step, smpc=False)
    assert np.array_equal(mixed.worst[:5], held.worst[:5]) and held.worst[:5].sum() > left_out.worst[:5].sum()
    assert np.array_equal(mixed.worst[5:], left_out.worst[5:])


def test_phantom_rows_count_in_the_worst_case_only() -> None:
    """A phantom (a car that may be there unseen) is a worst-case row: its cells are in the
    FMPC's grid, exactly as a TV with its state would put them, and it is in no prediction,
    POG or ``boxes``; a skip mask covers the TV rows, then the phantom rows."""
    tvs = np.zeros((8, 10))
    tvs[0] = [1, 52.0, 24.0, 5.25, -0.3, 5.0, 2.0, 0.6, 0.4, 1.75]  # ahead on the left
    phantom = np.zeros((1, 10))
    phantom[0] = [1, 0.0, 40.0, 5.25, 0.0, 5.0, 2.0, 1.0, 0.0, 5.25]  # 40 m behind the plan's start, fast
    plan = _plan(1, v=20.0)
    without = _pipeline().compute(tvs, _plan(1), plan, DT, 1)
    with_phantom = _pipeline().compute(tvs, _plan(1), plan, DT, 1, phantoms=phantom)
    as_tv = tvs.copy()
    as_tv[1] = phantom[0]
    real = _pipeline().compute(as_tv, _plan(1), plan, DT, 1)
    assert np.array_equal(with_phantom.worst, real.worst) and with_phantom.worst.sum() > without.worst.sum()
    for name in ("boxes", "tv_rows", "pog", "bog"):
        assert np.array_equal(getattr(with_phantom, name), getattr(without, name)), name
    assert np.array_equal(with_phantom.prediction.mean, without.prediction.mean)
    skip = np.zeros(9, dtype=bool)
    skip[8] = True  # the phantom's row, after the eight TV rows
    skipped = _pipeline().compute(tvs, _plan(1), plan, DT, 1, skip, phantoms=phantom)
    assert np.array_equal(skipped.worst, without.worst)


def test_the_tv_half_of_a_step_is_reused_and_equals_a_fresh_computation() -> None:
    """Within a step the TVs' prediction and worst case depend on the observation alone:
    a second call around another plan reuses them, with every output what a pipeline that
    never saw the first call computes; a new observation is computed afresh."""
    tvs = np.zeros((8, 10))
    tvs[0] = [1, 52.0, 24.0, 5.25, -0.3, 5.0, 2.0, 0.6, 0.4, 1.75]
    tvs[1] = [1, 30.0, 29.0, 1.75, 0.0, 4.5, 1.9, 1.0, 0.0, 1.75]
    pipe = _pipeline()
    pipe.compute(tvs, _plan(1), _plan(2), DT, 1)
    again = pipe.compute(tvs, _plan(1), _plan(2, v=20.0), DT, 1)
    fresh = _pipeline().compute(tvs, _plan(1), _plan(2, v=20.0), DT, 1)
    for name in ("worst", "boxes", "tv_rows", "pog", "bog"):
        assert np.array_equal(getattr(again, name), getattr(fresh, name)), name
    assert np.array_equal(again.prediction.mean, fresh.prediction.mean)
    moved = tvs.copy()
    moved[0, 1] += 3.0
    assert not np.array_equal(pipe.compute(moved, _plan(1), _plan(2), DT, 1).boxes, again.boxes)
