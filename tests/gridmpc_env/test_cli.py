"""CLI smoke tests: the demo and the env speed benchmark, through ``main([...])``."""

from __future__ import annotations

import json
from pathlib import Path

from gridmpc_env import demo, speed_benchmark


def test_demo_writes_a_frame_strip(tmp_path: Path, capsys) -> None:
    assert demo.main(["--scenario", "thesis_linear_lk", "--out", str(tmp_path), "--frames", "2"]) == 0
    png = tmp_path / "thesis_linear_lk_frames.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert "thesis_linear_lk: 30.0 s, ok" in capsys.readouterr().out
    assert not list(tmp_path.glob("*.tmp*"))


def test_demo_bad_scenario_is_a_clean_error(tmp_path: Path, capsys) -> None:
    assert demo.main(["--scenario", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err


def test_speed_benchmark_runs(tmp_path: Path) -> None:
    out = tmp_path / "speed.json"
    assert speed_benchmark.main(["--steps", "30", "--rounds", "1", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["ratio"] > 0 and figures["lean_ratio"] > 0
    assert {"training mixture (point mass), full", "training mixture (point mass), lean"} <= set(figures)
