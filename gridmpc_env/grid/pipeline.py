"""One planner step of grid work: TV prediction, POG + BOG for the SMPC, worst-case grid
for the FMPC, and the admissible regions of both horizons (thesis Fig. 3.16, left column)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from gridmpc_env.grid.bresenham import flat_offsets
from gridmpc_env.grid.geometry import GridStrips
from gridmpc_env.grid.occupancy import binary_grid, probabilistic_grid
from gridmpc_env.grid.prediction import TVPrediction, covariance_sequence, maneuver_references
from gridmpc_env.grid.region import Regions, admissible_regions, region_strips
from gridmpc_env.grid.settings import GridSettings, RegionSettings
from gridmpc_env.grid.worst_case import across_steps, boxes_from_extremes, extreme_starts, worst_case_grid
from gridmpc_env.observation import TV_COLUMN
from gridmpc_env.vehicles import SLOW_SPEED

if TYPE_CHECKING:
    from gridmpc_env.tv_model import TVDynamics

_STATE_COLUMNS = [TV_COLUMN["s"], TV_COLUMN["v_s"], TV_COLUMN["d"], TV_COLUMN["v_d"]]


class PlannerGrids(NamedTuple):
    """Everything the SMPC and FMPC need from the grid at one time step."""

    prediction: TVPrediction
    """TV means per maneuver over max(N_SMPC, N_FMPC + offset) steps."""
    smpc_strips: GridStrips
    pog: np.ndarray
    """POG on the SMPC strips, steps 1..N_SMPC, shape (N_SMPC, n_s, n_d)."""
    bog: np.ndarray
    """BOG (eq. 3.11) on the SMPC strips."""
    smpc_regions: Regions
    fmpc_strips: GridStrips
    worst: np.ndarray
    """Worst-case grid (eq. 3.17-3.18) on the FMPC strips, FMPC steps 1..N_FMPC."""
    fmpc_regions: Regions
    boxes: np.ndarray
    """Worst-case reachable boxes of the present TVs from now, (n_tv, H + 1, 2, 2) (eq. 3.14)."""
    tv_rows: np.ndarray
    """The observation rows of those TVs, (n_tv, n_features)."""
    grid_ms: float
    """Time spent on prediction and grids [ms]."""
    hull_ms: float
    """Time spent on the admissible regions [ms]."""


class _TVReach(NamedTuple):
    """The TVs' (and phantoms') part of one step's grids: :meth:`GridPipeline._tv_reach`."""

    rows: np.ndarray
    """The present TV rows."""
    present: np.ndarray
    """Mask over the ``tvs`` rows, then the phantom rows: which are in ``boxes``."""
    n_tv: int
    lengths: np.ndarray
    widths: np.ndarray
    prediction: TVPrediction
    boxes: np.ndarray
    """Worst-case boxes of the TVs, then the phantoms, from now (eq. 3.14)."""
    turned: tuple[np.ndarray, np.ndarray]
    """Their turned lengths and widths (:meth:`GridPipeline._turned`)."""
    horizon: int


class GridPipeline:
    """Built once per episode; :meth:`compute` runs every planner step."""

    def __init__(
        self,
        settings: GridSettings,
        regions: RegionSettings,
        dynamics: TVDynamics,
        road_width: float,
        lane_width: float,
        lanes: int,
        ev_size: tuple[float, float],
        horizons: tuple[int, int],
        w_max: np.ndarray | None = None,
    ) -> None:
        """
        Args:
            settings, regions: grid and region settings.
            dynamics: the TV model (gains, bounds, noise).
            road_width, lane_width, lanes: road geometry [m, m, -].
            ev_size: EV (length, width) [m].
            horizons: (N_SMPC, N_FMPC).
            w_max: worst measurement error on [s, v_s, d, v_d] (eq. 3.15), also Sigma_0's
                scale (std = w_max / 3); None = exact measurements.
        """
        self.settings = settings
        self.region_settings = regions
        self.dynamics = dynamics
        self.lane_width, self.lanes = lane_width, lanes
        self.ev_length, self.ev_width = ev_size
        self.n_smpc, self.n_fmpc = horizons
        self.n_d = int(np.ceil(road_width / settings.cell_d - 1e-9))
        self.w_max = np.zeros(4) if w_max is None else np.asarray(w_max, dtype=float)
        self.sigma0 = np.diag((self.w_max / 3.0) ** 2)
        self._cov_cache: dict[int, np.ndarray] = {}
        self._reach_cache: dict[tuple, _TVReach] = {}
        flat_offsets(self.n_d)  # build the Bresenham offset table now, not in the first step

    def compute(
        self,
        tvs: np.ndarray,
        smpc_plan: np.ndarray,
        fmpc_plan: np.ndarray,
        dt: float,
        fmpc_offset: int = 1,
        worst_case_skip: np.ndarray | None = None,
        smpc: bool = True,
        phantoms: np.ndarray | None = None,
    ) -> PlannerGrids:
        """Grids and regions for one planner step.

        Args:
            tvs: the observation's ``tvs`` rows (any count; absent rows are ignored).
            smpc_plan: EV centre [s, d, v_s] planned for SMPC steps 1..N_SMPC, (N_SMPC, 3).
            fmpc_plan: EV centre [s, d, v_s] planned for FMPC steps 1..N_FMPC, (N_FMPC, 3);
                the FMPC starts ``fmpc_offset`` steps after now (thesis Fig. 3.16).
            dt: sampling time [s].
            worst_case_skip: mask over the ``tvs`` rows, then the ``phantoms`` rows, left out
                of the FMPC's worst-case grid (their reachable boxes are still computed),
                (n_rows,) for every step or (n_rows, N_FMPC) per FMPC step: the planner's
                in-lane failsafe, which TVs behind it must not run into once its body is
                inside one lane.
            smpc: also the SMPC's POG, BOG and regions; without, their fields hold no steps
                (a re-plan of the failsafe needs only the FMPC's). The strips still span
                both plans, so the FMPC's grids and regions are the same either way.
            phantoms: rows in the ``tvs`` layout of vehicles that may be there unseen (beyond
                the detection range): in the worst-case grid only, not in the prediction,
                the POG or ``boxes``.
        """
        t0 = time.perf_counter()
        tv = self._tv_reach(tvs, phantoms, fmpc_offset, dt)
        prediction, boxes_worst, n_tv, horizon = tv.prediction, tv.boxes, tv.n_tv, tv.horizon
        lengths, widths = tv.lengths, tv.widths
        between = self.region_settings.between_samples
        boxes = boxes_worst[:n_tv]

        # Both horizons' strips side by side, so that one region call serves both.
        plans = np.concatenate([smpc_plan, fmpc_plan])
        strips = self._strips(plans, dt)
        n_s = self.n_smpc
        smpc_strips = strips._replace(col0=strips.col0[:n_s])
        fmpc_strips = strips._replace(col0=strips.col0[n_s:])
        if smpc:
            pog = probabilistic_grid(smpc_strips, _steps(prediction, 1, n_s), lengths[:n_tv], widths[:n_tv],
                                      self.settings.mode)  # fmt: skip
            bog = binary_grid(pog, self.settings.p_threshold)
        else:
            pog, bog = np.zeros((0, strips.n_s, strips.n_d)), np.zeros((0, strips.n_s, strips.n_d), dtype=bool)
        window = boxes_worst[:, fmpc_offset + 1 : fmpc_offset + 1 + self.n_fmpc]
        if between:
            window = across_steps(boxes_worst[:, fmpc_offset : fmpc_offset + 2 + self.n_fmpc],
                                  self.region_settings.lateral_pad)  # fmt: skip
        turned_l, turned_w = tv.turned
        held = np.ones(len(boxes_worst), dtype=bool)
        if worst_case_skip is not None:
            skip = np.asarray(worst_case_skip, dtype=bool)[tv.present]
            if skip.ndim == 2:  # per FMPC step: a left-out box covers no cell
                window = np.where(skip[:, :, None, None], np.nan, window)
            else:
                held = ~skip
        worst = worst_case_grid(fmpc_strips, window[held], turned_l[held], turned_w[held])
        t1 = time.perf_counter()
        first = 0 if smpc else n_s  # the steps (of both plans) that get regions
        regions = admissible_regions(
            np.concatenate([bog, worst]),
            strips._replace(col0=strips.col0[first:]),
            plans[first:, 0],
            plans[first:, 1],
            self.ev_length,
            self.ev_width,
            self._reach(plans[first:], dt),
            self.region_settings.rear_margin,
        )
        t2 = time.perf_counter()
        smpc_regions = Regions(*(x[: n_s - first] for x in regions))
        fmpc_regions = Regions(*(x[n_s - first :] for x in regions))
        return PlannerGrids(
            prediction, smpc_strips, pog, bog, smpc_regions, fmpc_strips, worst, fmpc_regions, boxes[:, : horizon + 1],
            tv.rows,
            (t1 - t0) * 1e3, (t2 - t1) * 1e3,
        )  # fmt: skip

    def _tv_reach(self, tvs: np.ndarray, phantoms: np.ndarray | None, fmpc_offset: int, dt: float) -> _TVReach:
        """The TV half of a step's grid work, which depends on the observation alone, not on
        the plans: every call of one planner step (the SMPC's grids, the FMPC's re-tries and
        its in-lane variants) reuses it."""
        key = (tvs.tobytes(), b"" if phantoms is None else phantoms.tobytes(), fmpc_offset, dt)
        cached = self._reach_cache.get(key)
        if cached is not None:
            return cached
        present = tvs[:, TV_COLUMN["presence"]] > 0
        rows = tvs[present]
        n_tv = len(rows)
        if phantoms is not None and len(phantoms):
            rows_worst = np.concatenate([rows, phantoms.astype(rows.dtype)])
            present = np.concatenate([present, np.ones(len(phantoms), dtype=bool)])
        else:
            rows_worst = rows
        states_worst = rows_worst[:, _STATE_COLUMNS].astype(float)
        states = states_worst[:n_tv]
        lengths, widths = rows_worst[:, TV_COLUMN["length"]], rows_worst[:, TV_COLUMN["width"]]
        horizon = max(self.n_smpc, self.n_fmpc + fmpc_offset)
        reach_steps = horizon + 1 if self.region_settings.between_samples else horizon  # the step after the FMPC's last
        refs = maneuver_references(states, rows[:, TV_COLUMN["lc_d"]], self.lane_width, self.lanes)
        # One batched rollout: every maneuver's mean (eq. 3.5) and both worst-case extremes (3.3).
        n_worst = len(states_worst)
        extreme_xi, extreme_u = extreme_starts(states_worst, self.dynamics, self.w_max)
        starts = np.concatenate([np.repeat(states, 2, axis=0), extreme_xi])
        references = np.concatenate([refs.reshape(-1, 4), np.full((2 * n_worst, 4), np.nan)])
        bias = np.concatenate([np.zeros((2 * n_tv, 2)), extreme_u])
        paths = self.dynamics.rollout(starts, reach_steps, references, bias)
        mean = paths[: 2 * n_tv, : horizon + 1].reshape(n_tv, 2, horizon + 1, 4)
        weights = rows[:, [TV_COLUMN["p_lk"], TV_COLUMN["p_lc"]]].astype(float)
        prediction = TVPrediction(mean, self._covariance(horizon), weights)
        boxes = boxes_from_extremes(paths[2 * n_tv : 2 * n_tv + n_worst], paths[2 * n_tv + n_worst :])
        turned = self._turned(states_worst, lengths, widths, (fmpc_offset + self.n_fmpc) * dt)
        if len(self._reach_cache) >= 4 or any(k[0] != key[0] for k in self._reach_cache):
            self._reach_cache.clear()  # a new observation: the old entries are stale
        reach = _TVReach(rows, present, n_tv, lengths, widths, prediction, boxes, turned, horizon)
        self._reach_cache[key] = reach
        return reach

    def _turned(self, states: np.ndarray, lengths: np.ndarray, widths: np.ndarray, horizon: float):
        """Length and width along and across the road of each TV's body turned by the largest
        heading its lateral speed bound allows over the horizon: atan(v_d,max / v_s), v_s its
        slowest (braking at its bound, at least SLOW_SPEED, as the env turns the body). A TV
        moving across the road sweeps more than its upright rectangle (eq. 3.17's extension by
        half the TV's size, made good for the turn)."""
        v_slow = np.maximum(states[:, 1] + float(self.dynamics.u_min[0]) * horizon, SLOW_SPEED)
        v_d = max(abs(float(self.dynamics.v_min[1])), abs(float(self.dynamics.v_max[1])))
        theta = np.arctan(v_d / v_slow)
        c, s = np.cos(theta), np.sin(theta)
        return lengths * c + widths * s, lengths * s + widths * c

    def _covariance(self, horizon: int) -> np.ndarray:
        """eq. 3.8 depends only on the model and Sigma_0: computed once per horizon length."""
        if horizon not in self._cov_cache:
            self._cov_cache[horizon] = covariance_sequence(self.dynamics, horizon, self.sigma0)
        return self._cov_cache[horizon]

    def _reach(self, plan: np.ndarray, dt: float) -> np.ndarray:
        return np.maximum(plan[:, 2], 0.0) * dt + self.region_settings.front_margin

    def _strips(self, plan: np.ndarray, dt: float) -> GridStrips:
        return region_strips(
            plan[:, 0],
            self.ev_length,
            self._reach(plan, dt),
            self.region_settings.rear_margin,
            self.settings.cell_s,
            self.settings.cell_d,
            self.n_d,
        )


def _near_strips(
    s_values: np.ndarray, spread: np.ndarray | float, lengths: np.ndarray, strips: GridStrips
) -> np.ndarray:
    """TVs whose predicted s (n_tv, n_m, H[, k]) +- spread + half length touches any step's strip."""
    lo = strips.s0()
    hi = lo + strips.n_s * strips.cell_s
    if s_values.ndim == 3:
        s_values = s_values[..., None]
    spread = np.broadcast_to(np.asarray(spread, dtype=float), s_values.shape[2:3])[:, None]
    reach = spread + lengths[:, None, None, None] / 2
    low_end = s_values.min(axis=-1) - reach[..., 0]
    high_end = s_values.max(axis=-1) + reach[..., 0]
    return np.asarray(((high_end >= lo) & (low_end <= hi)).any(axis=(1, 2)))


def _select(prediction: TVPrediction, keep: np.ndarray) -> TVPrediction:
    return TVPrediction(prediction.mean[keep], prediction.cov, prediction.weights[keep])


def _steps(prediction: TVPrediction, first: int, count: int) -> TVPrediction:
    """The prediction restricted to steps first .. first + count - 1."""
    window = slice(first, first + count)
    return TVPrediction(prediction.mean[:, :, window], prediction.cov[window], prediction.weights)
