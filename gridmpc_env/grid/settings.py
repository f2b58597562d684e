"""Settings of the occupancy grid (thesis 3.1-3.2, docs/architecture.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gridmpc_env._validation import check


@dataclass(frozen=True)
class GridSettings:
    """Cell size, detection window and occupancy mode of the grid."""

    cell_s: float = 0.5
    """Cell length along the road, c_x [m]. 1 / cell_s must be a whole number (eq. 3.1)."""
    cell_d: float = 0.25
    """Cell width across the road, c_y [m]. 1 / cell_d must be a whole number (eq. 3.1)."""
    range_front: float = 100.0
    """Detection range ahead of the EV centre [m]."""
    range_back: float = 50.0
    """Detection range behind the EV centre [m]."""
    mode: Literal["exact", "thesis"] = "exact"
    """POG construction: footprint-overlap probability (exact) or the thesis' spread pdf."""
    p_threshold: float = 0.3
    """Occupancy at or above which a cell is inadmissible, p_th (eq. 3.11) [-]."""

    def __post_init__(self) -> None:
        for name in ("cell_s", "cell_d"):
            size = getattr(self, name)
            check(size > 0, name, f"must be > 0 m, got {size}")
            # eq. 3.1 splits a coordinate into whole metres plus whole cells: it is the
            # plain floor(x / c) only when a metre holds a whole number of cells.
            per_metre = 1.0 / size
            check(
                abs(per_metre - round(per_metre)) < 1e-9,
                name,
                f"1 / {name} must be a whole number of cells per metre (eq. 3.1), got {size}",
            )
        check(self.range_front > 0, "range_front", f"must be > 0 m, got {self.range_front}")
        check(self.range_back >= 0, "range_back", f"must be >= 0 m, got {self.range_back}")
        check(
            self.p_threshold > 0.0 or self.mode == "thesis",
            "p_threshold",
            f"must be > 0, got {self.p_threshold}",
        )
        if self.mode == "exact":
            check(self.p_threshold <= 1.0, "p_threshold", f"is a probability in (0, 1], got {self.p_threshold}")


@dataclass(frozen=True)
class RegionSettings:
    """Where each step's admissible region is built (thesis 3.4.2; docs/architecture.md, Grid details, 1)."""

    rear_margin: float = 1.0
    """Rear column this far behind the EV's predicted rear [m]."""
    front_margin: float = 2.0
    """Front column one step of travel plus this far ahead of the EV's predicted front [m]."""
    between_samples: bool = True
    """Make the FMPC's worst-case grid hold between the samples, not only at them (the thesis
    checks the samples): each step's TV box spans across the road its reach over the steps
    before and after it, widened by ``lateral_pad``. A footprint clear of it at two samples is
    then clear in between, also where it passes a TV's corner (ahead of it at one sample,
    beside it at the next)."""
    lateral_pad: float = 0.4
    """The EV's own lateral travel over one step (its 1.5 m/s bound over 0.2 s) and the turn of
    its body in that time [m]: how far its side may move between two samples."""

    def __post_init__(self) -> None:
        check(self.rear_margin >= 0, "rear_margin", f"must be >= 0 m, got {self.rear_margin}")
        check(self.front_margin >= 0, "front_margin", f"must be >= 0 m, got {self.front_margin}")
        check(self.lateral_pad >= 0, "lateral_pad", f"must be >= 0 m, got {self.lateral_pad}")
