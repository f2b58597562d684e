"""The thesis-study scripts (p_th sweep, compute-time box plot) run end to end on tiny budgets."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_pth_sweep_writes_table_and_plot(tmp_path: Path) -> None:
    sweep = _script("pth_sweep")
    argv = ["--episodes", "1", "--thresholds", "0.05,0.8", "--workers", "1", "--out", str(tmp_path)]
    assert sweep.main(argv) == 0
    table = json.loads((tmp_path / "pth_sweep.json").read_text())
    assert set(table) == {"smpc", "smpc_fmpc"} and [p["p_th"] for p in table["smpc"]] == [0.05, 0.8]
    assert all(0 <= p["collision_low"] <= p["collision_rate"] <= p["collision_high"] <= 1 for p in table["smpc"])
    assert (tmp_path / "pth_sweep.png").stat().st_size > 20_000


def test_planner_time_box_plot(tmp_path: Path) -> None:
    bench = _script("bench_planner")
    out = tmp_path / "box.png"
    assert bench.main(["--seeds", "1", "--plot", str(out), "--json", str(tmp_path / "t.json")]) == 0
    table = json.loads((tmp_path / "t.json").read_text())
    assert set(table) == {"point_mass", "bicycle"} and out.stat().st_size > 20_000
