"""The thesis-study scripts (p_th sweep, compute-time box plot) run end to end on tiny budgets."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up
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
    argv = ["--seeds", "1", "--repeats", "2", "--counts", "1,4", "--plot", str(out), "--json", str(tmp_path / "t.json")]
    assert bench.main(argv) == 0  # the repeats must drive identical actions, else it raises
    table = json.loads((tmp_path / "t.json").read_text())["models"]
    assert set(table) == {"point_mass", "bicycle"} and out.stat().st_size > 20_000
    rows = table["point_mass"]["current"]
    assert set(rows) == {"1", "4"} and 0 < rows["1"]["grid_ms_p50"] < rows["1"]["wall_ms_p50"]


@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="--baseline checks a revision out of the git repository")
def test_planner_bench_against_a_baseline_revision(tmp_path: Path) -> None:
    """--baseline HEAD checks HEAD out beside the working tree; where the planner code is
    unchanged the decisions agree exactly."""
    bench = _script("bench_planner")
    argv = ["--seeds", "1", "--repeats", "1", "--counts", "2", "--baseline", "HEAD", "--json", str(tmp_path / "t.json"),
            "--markdown", str(tmp_path / "t.md")]  # fmt: skip
    assert bench.main(argv) == 0
    report = json.loads((tmp_path / "t.json").read_text())
    table = (tmp_path / "t.md").read_text()
    assert "| point mass | 2 |" in table and "speed-up p50" in table and "`HEAD`" in table
    agreement = report["models"]["point_mass"]["agreement"]
    assert agreement["steps"] > 0 and agreement["feasibility_differences"] == 0
    assert "baseline" in report["models"]["bicycle"]


def test_fault_injection_writes_table_and_plot(tmp_path: Path) -> None:
    faults = _script("fault_injection")
    argv = ["--episodes", "1", "--rates", "0,0.5", "--workers", "1", "--scenario", "thesis_linear_lk",
            "--out", str(tmp_path)]  # fmt: skip
    assert faults.main(argv) == 0
    table = json.loads((tmp_path / "faults.json").read_text())
    assert set(table) == {"both/fail", "smpc/fail", "fmpc/fail", "both/timeout"}
    assert table["both/fail"][0]["steps_with_injected_fault"] == 0 < table["both/fail"][1]["steps_with_injected_fault"]
    assert (tmp_path / "faults.png").stat().st_size > 20_000


def test_soak_records_memory_and_step_times(tmp_path: Path) -> None:
    soak = _script("soak")
    argv = ["--steps", "220", "--sample", "50", "--scenario", "thesis_linear_lk", "--out", str(tmp_path)]
    assert soak.main(argv) == 0
    result = json.loads((tmp_path / "soak.json").read_text())
    assert result["episodes"] == 2 and len(result["step_ms"]) == 220  # thesis_linear_lk: 150 steps, then a reset
    assert [a for a, _ in result["rss_samples"]] == [0, 50, 100, 150, 200] and result["rss_end_mb"] > 50
    assert (tmp_path / "soak.png").stat().st_size > 20_000


def test_assumption_stress_writes_table_and_plot(tmp_path: Path) -> None:
    stress = _script("assumption_stress")
    family = tmp_path / "short.yaml"
    family.write_text("duration: 4.0\ntvs: [2, 3]\ntv_behaviour:\n  responsible: true\n")
    argv = ["--family", str(family), "--episodes", "1", "--factors", "1,3", "--workers", "1", "--out", str(tmp_path)]
    assert stress.main(argv) == 0
    table = json.loads((tmp_path / "stress.json").read_text())
    assert set(table) == {"tv", "measurement"} and set(table["tv"]) == {"smpc", "smpc_fmpc"}
    assert [p["factor"] for p in table["measurement"]["smpc_fmpc"]] == [1.0, 3.0]
    assert (tmp_path / "stress.png").stat().st_size > 20_000


def test_assumption_stress_refuses_factors_below_one(tmp_path: Path, capsys) -> None:
    stress = _script("assumption_stress")
    with pytest.raises(SystemExit) as stop:
        stress.main(["--factors", "0.5,2", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert "every factor >= 1" in capsys.readouterr().err
    assert not (tmp_path / "stress.csv").exists()


def test_hard_traffic_writes_its_tables_causes_and_plot(tmp_path: Path) -> None:
    hard = _script("hard_traffic")
    argv = ["--scenarios", "family:jam_tail", "--episodes", "1", "--seed", "900000", "--workers", "1",
            "--out", str(tmp_path)]  # fmt: skip
    assert hard.main(argv) == 0
    text = (tmp_path / "hard.md").read_text()
    assert "| jam_tail, responsible | smpc |" in text and "| jam_tail, non_reactive | idm |" in text
    assert "**Errored episodes: 0.**" in text and "with a monitor violation before the contact" in text
    summary = json.loads((tmp_path / "hard.json").read_text())
    assert set(summary["figures"]) == {"family:jam_tail:tv_behaviour=responsible",
                                       "family:jam_tail:tv_behaviour=non_reactive"}  # fmt: skip
    assert (tmp_path / "causes.md").read_text().startswith("# SMPC + FMPC")
    assert (tmp_path / "hard.png").stat().st_size > 20_000
    assert hard.main(["--report", "--out", str(tmp_path)]) == 0  # redrawn from the run


def test_compare_runs_pairs_episodes_and_gives_the_paired_change(tmp_path: Path, capsys) -> None:
    """Two runs of the same seeds: the table pairs them by (scenario, agent, seed), leaves
    out what only one ran or what errored, and gives the paired mean change with its t
    interval (the closed form for three pairs)."""
    import csv

    import numpy as np
    from scipy import stats

    compare = _script("compare_runs")
    fields = ["scenario", "agent", "seed", "status", "mean_speed", "failsafe_rate", "monitor_violations",
              "collision_at_fault", "collision", "emergency_steps", "planner_ms_p50",
              "certificate_lost_steps"]  # fmt: skip
    before = [[20.0, 0.1, 0, 0, 0, 0, 2.0, 0], [22.0, 0.0, 1, 0, 1, 2, 3.0, 2], [21.0, 0.2, 0, 0, 0, 0, 4.0, 0]]
    after = [[19.0, 0.2, 0, 0, 0, 1, 2.5, 0], [21.5, 0.1, 0, 0, 0, 0, 3.5, 0], [20.0, 0.2, 0, 0, 0, 0, 4.5, 1]]
    for name, values, extra in (("a", before, ["x", "smpc_fmpc", "9", "ok", 30, 0, 0, 0, 0, 0, 1, 5]),
                                ("b", after, ["x", "smpc_fmpc", "3", "error", 0, 0, 0, 0, 0, 0, 1, 5])):  # fmt: skip
        (tmp_path / name).mkdir()
        with (tmp_path / name / "episodes.csv").open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(fields)
            writer.writerows(["x", "smpc_fmpc", str(seed), "ok", *row] for seed, row in enumerate(values))
            writer.writerow(extra)  # only in one run (seed 9), or errored (seed 3): left out
    out = tmp_path / "cmp.md"
    assert compare.main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out), "--labels", "old,new"]) == 0
    row = out.read_text().splitlines()[2].split(" | ")
    diff = np.array([-1.0, -0.5, -1.0])
    half = stats.t.ppf(0.975, 2) * diff.std(ddof=1) / np.sqrt(3)
    assert row[2] == "3" and row[3] == "1 / 0" and row[5] == "1 / 0" and row[6] == "2 / 1"
    assert row[7] == "21.00 / 20.17" and row[8] == f"{diff.mean():+.2f} ± {half:.2f}"
    assert row[11] == "3.00 / 3.50" and row[12] == "2 / 1 |"
    # a committed run (episodes.csv.gz) reads the same
    import gzip

    (tmp_path / "a_packed").mkdir()
    with gzip.open(tmp_path / "a_packed" / "episodes.csv.gz", "wt") as f:
        f.write((tmp_path / "a" / "episodes.csv").read_text())
    packed = tmp_path / "packed.md"
    assert (
        compare.main([str(tmp_path / "a_packed"), str(tmp_path / "b"), "--out", str(packed), "--labels", "old,new"])
        == 0
    )
    assert packed.read_text() == out.read_text()
    with pytest.raises(SystemExit) as stop:  # a folder without episodes: named, exit 2
        compare.main([str(tmp_path / "a"), str(tmp_path / "missing"), "--out", str(out)])
    assert stop.value.code == 2 and "missing: no episodes.csv or episodes.csv.gz" in capsys.readouterr().err


def test_redrive_runs_again_the_episodes_a_metric_picks(tmp_path: Path, capsys) -> None:
    """Of two episodes only the one whose metric is above 0 runs again, from its seed, into a
    new folder that names where it came from; bad arguments are refused by name."""
    from agents import benchmark

    script = _script("redrive")
    run = tmp_path / "run"
    run.mkdir()
    (run / "episodes.csv").write_text("scenario,agent,episode,seed,status,emergency_steps\n"
                                      "thesis_linear_lk,idm,0,3,ok,2\nthesis_linear_lk,idm,1,4,ok,0\n")  # fmt: skip
    out = tmp_path / "again"
    assert script.main([str(run), "--where", "emergency_steps", "--out", str(out), "--workers", "1"]) == 0
    rows = benchmark.read_rows(out / "episodes.csv")
    assert [(r["agent"], r["seed"], r["status"]) for r in rows] == [("idm", "3", "ok")]
    direct = benchmark.run_job(benchmark.Job("thesis_linear_lk", "idm", 0, 3))
    assert float(rows[0]["mean_speed"]) == pytest.approx(direct["mean_speed"], abs=1e-9)  # the same episode
    provenance = json.loads((out / "run.json").read_text())
    assert provenance["where"] == "emergency_steps > 0" and provenance["episodes"] == 1
    for argv, message in ((["--where", "no_such_metric", "--out", str(tmp_path / "x")], "no column 'no_such_metric'"),
                          (["--where", "emergency_steps", "--out", str(out)], "already holds a run")):  # fmt: skip
        with pytest.raises(SystemExit) as stop:
            script.main([str(run), *argv])
        assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_train_baselines_trains_every_seed_reports_and_selects(tmp_path: Path) -> None:
    """Two seeds of a tiny PPO, two at a time: both finish (their manifests at the budget), a
    second call trains nothing, the report spans both seeds, and --select copies the seed
    with the better validation return, recording the choice."""
    driver = _script("train_baselines")
    config = tmp_path / "plan.yaml"
    config.write_text(json.dumps({
        "scenario": "family:safety", "out": str(tmp_path / "runs"), "ego_models": ["point_mass"], "seeds": [0, 1],
        "eval_episodes": 1,
        "algos": {"ppo": {"timesteps": 64, "eval_freq": 64,
                          "set": {"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1}}},
    }))  # fmt: skip
    assert driver.main(["--config", str(config), "--jobs", "2"]) == 0
    runs = driver.load_runs(config)
    assert [r.status() for r in runs] == ["done", "done"]
    manifests = [json.loads(r.model.with_suffix(".json").read_text()) for r in runs]
    assert [m["seed"] for m in manifests] == [0, 1] and all(m["hyperparameters"]["n_steps"] == 32 for m in manifests)
    report = (tmp_path / "runs" / "training.md").read_text()
    assert (
        "`ppo_point_mass_seed0`" in report
        and "`ppo_point_mass_seed1`" in report
        and "| ppo | point_mass | 2 |" in report
    )
    assert (tmp_path / "runs" / "learning_curves.png").stat().st_size > 20_000
    assert driver.train_all(runs, 2) == 0  # nothing left to train
    models = tmp_path / "models"
    models.mkdir()
    assert driver.main(["--config", str(config), "--select", "--models", str(models)]) == 0
    chosen = json.loads((models / "ppo_point_mass.json").read_text())
    best = max(manifests, key=lambda m: m["best"]["mean_return"])
    assert chosen["seed"] == best["seed"] and chosen["selected_from"]["chosen"] == f"ppo_point_mass_seed{best['seed']}"
    assert chosen["onnx"]["file"] == "ppo_point_mass.onnx" and (models / "ppo_point_mass.onnx").is_file()


def test_train_baselines_report_applies_the_challengers_rule_only_over_finished_seeds(tmp_path: Path) -> None:
    """A challenger replaces the algorithm it challenges only on a higher mean best return at
    a mean collision rate no higher; while a seed of either is unfinished the report says it
    waits; a challenge of an algorithm the config does not train is refused by name."""
    driver = _script("train_baselines")
    config = tmp_path / "plan.yaml"
    plan = {"scenario": "mixture", "out": str(tmp_path), "ego_models": ["point_mass"], "seeds": [0, 1],
            "eval_episodes": 1, "algos": {"sac": {"timesteps": 100, "eval_freq": 50},
                                          "tqc": {"timesteps": 100, "eval_freq": 50, "challenges": "sac"}}}  # fmt: skip
    config.write_text(json.dumps(plan))
    runs = {r.name: r for r in driver.load_runs(config)}

    def finish(name: str, best: float, collisions: float) -> None:
        entry = {"timesteps": 100, "mean_return": best, "collision_rate": collisions, "mean_speed": 20.0}
        manifest = {"timesteps": 100, "best": entry, "eval": {"history": [entry]}, "train_wall_s": 60.0}
        driver.manifest_path(runs[name].model).write_text(json.dumps(manifest))

    finish("sac_point_mass_seed0", 70.0, 0.10)
    finish("sac_point_mass_seed1", 74.0, 0.14)
    finish("tqc_point_mass_seed0", 75.0, 0.12)
    text = driver.report(list(runs.values()))
    assert "- TQC against SAC (point_mass): waits for tqc_point_mass_seed1 to finish." in text
    finish("tqc_point_mass_seed1", 71.0, 0.12)  # mean 73.0 against 72.0, collisions 12 % against 12 %
    text = driver.report(list(runs.values()))
    assert ("- TQC against SAC (point_mass): best return 73.00 against 72.00, collisions at the best 12.0 % "
            "against 12.0 % (2 and 2 seeds): replaces SAC.") in text  # fmt: skip
    finish("tqc_point_mass_seed1", 71.0, 0.20)
    assert "(2 and 2 seeds): does not replace it: its collision rate is higher." in driver.report(list(runs.values()))
    finish("tqc_point_mass_seed1", 69.0, 0.20)
    assert "does not replace it: its return is not higher and its collision rate is higher." in driver.report(
        list(runs.values()))  # fmt: skip
    plan["algos"]["tqc"]["challenges"] = "td3"
    config.write_text(json.dumps(plan))
    with pytest.raises(SystemExit, match=r"algos.tqc.challenges: 'td3' is not another of the config's algorithms"):
        driver.load_runs(config)


def test_pilot_compare_puts_the_pilot_beside_each_groups_seeds_at_equal_steps(tmp_path: Path) -> None:
    """A pilot still training (history in its .state/progress.json) against two finished
    seeds (manifests): each of its steps beside the seeds' mean and spread at that step,
    and the best so far counted per seed; a run with neither file is refused by name."""
    pilot_compare = _script("pilot_compare")

    def evals(returns: list[float]) -> list[dict]:
        return [{"timesteps": 50 * (i + 1), "mean_return": r, "collision_rate": 0.1 * (i + 1)}
                for i, r in enumerate(returns)]  # fmt: skip

    for seed, returns in ((0, [10.0, 30.0, 20.0]), (1, [14.0, 18.0, 40.0])):
        (tmp_path / f"sac_seed{seed}.json").write_text(json.dumps({"eval": {"history": evals(returns)}}))
    (tmp_path / "tqc_seed0.state").mkdir()
    (tmp_path / "tqc_seed0.state" / "progress.json").write_text(json.dumps({"history": evals([12.0, 35.0])}))
    out = tmp_path / "pilot.md"
    argv = [str(tmp_path / "tqc_seed0.zip"), "--against", *(f"sac={tmp_path}/sac_seed{s}.zip" for s in (0, 1)),
            "--markdown", str(out), "--plot", str(tmp_path / "pilot.png")]  # fmt: skip
    assert pilot_compare.main(argv) == 0
    text = out.read_text()
    assert "not finished (its training state is left), last evaluated at 100 steps" in text
    assert "| 50 | 12.0 | 10 | 12.0 (10.0-14.0) | 10 (10-10) | 12.0 | 12.0 (10.0-14.0) |" in text
    assert "| 100 | 35.0 | 20 | 24.0 (18.0-30.0) | 20 (20-20) | 35.0 | 24.0 (18.0-30.0) |" in text
    assert "above the best so far of sac: 2 of 2 seeds" in text
    assert (tmp_path / "pilot.png").stat().st_size > 10_000
    with pytest.raises(SystemExit, match=r"missing\.zip: neither a manifest nor a training state"):
        pilot_compare.main([str(tmp_path / "missing.zip"), "--against", f"sac={tmp_path}/sac_seed0.zip"])


def test_train_baselines_takes_an_algos_own_seeds_and_evs_and_refuses_unknown_keys(tmp_path: Path, capsys) -> None:
    driver = _script("train_baselines")
    config = tmp_path / "plan.yaml"
    plan = {"scenario": "mixture", "out": str(tmp_path), "ego_models": ["point_mass", "bicycle"], "seeds": [0, 1, 2],
            "eval_episodes": 1, "algos": {"sac": {"timesteps": 64, "eval_freq": 64},
                                          "tqc": {"timesteps": 64, "eval_freq": 64, "seeds": [0]}}}  # fmt: skip
    config.write_text(json.dumps(plan))
    names = [r.name for r in driver.load_runs(config)]
    tqc = [n for n in names if n.startswith("tqc")]
    assert len(names) == 8 and tqc == ["tqc_point_mass_seed0", "tqc_bicycle_seed0"]
    plan["algos"]["tqc"]["seed"] = [1]
    config.write_text(json.dumps(plan))
    with pytest.raises(SystemExit, match=r"algos.tqc: unknown key\(s\) \['seed'\]"):
        driver.load_runs(config)
    del plan["algos"]["tqc"]["seed"]
    plan["algos"]["tqc"]["ego_models"] = ["point_mass"]  # the bicycle waits for the point mass's decision
    config.write_text(json.dumps(plan))
    assert [r.name for r in driver.load_runs(config) if r.algo == "tqc"] == ["tqc_point_mass_seed0"]
    plan["algos"]["tqc"]["ego_models"] = ["unicycle"]
    config.write_text(json.dumps(plan))
    with pytest.raises(SystemExit, match=r"algos.tqc.ego_models: \['unicycle'\] not in \['point_mass', 'bicycle'\]"):
        driver.load_runs(config)
    del plan["algos"]["tqc"]["ego_models"]
    config.write_text(json.dumps(plan))
    with pytest.raises(SystemExit) as stop:
        driver.main(["--config", str(config), "--report", "--algos", "td3"])
    assert stop.value.code == 2 and "--algos: td3 not in" in capsys.readouterr().err


def test_train_baselines_names_the_model_from_the_project_root() -> None:
    """A manifest's command works on any checkout: a run inside the project is given its
    path from the root (the trainings run there); one outside keeps its own."""
    driver = _script("train_baselines")
    inside = driver.Run("ppo", "point_mass", 0, 64, 64, 1, "mixture", ROOT / "models" / "runs")
    outside = driver.Run("ppo", "point_mass", 0, 64, 64, 1, "mixture", Path("/elsewhere/runs"))
    assert inside.argv()[inside.argv().index("--out") + 1] == "models/runs/ppo_point_mass_seed0.zip"
    assert outside.argv()[outside.argv().index("--out") + 1] == "/elsewhere/runs/ppo_point_mass_seed0.zip"


def test_the_failsafe_report_is_what_its_json_makes(tmp_path: Path) -> None:
    """The campaign's page comes from failsafe.json alone, so a committed report can be
    checked against its committed JSON."""
    from agents import benchmark

    campaign = _script("failsafe_campaign")
    scenario = "family:cut_in:tv_bounds=thesis:tv_behaviour=responsible"
    assert benchmark.main(["--scenarios", scenario, "--agents", "idm", "--episodes", "2", "--seed", "4000",
                           "--workers", "1", "--out", str(tmp_path)]) == 0  # fmt: skip
    text = campaign.write_report(tmp_path, {"episodes": 2, "seconds": 6.0, "workers": 1})
    data = json.loads((tmp_path / "failsafe.json").read_text())
    assert campaign.markdown(data) == text == (tmp_path / "failsafe.md").read_text()
    assert (tmp_path / "failsafe_summary.md").read_text() == campaign.summary(data["figures"]) + "\n"
    assert (tmp_path / "failsafe_totals.md").read_text() == campaign.totals_table(data["totals"]) + "\n"
    assert "| cut_in | responsible | thesis | IDM / MOBIL | 2 | 0 |" in text and "Seeds 4000-4001." in text
    assert "## SMPC + FMPC collisions by kind" in text  # none here: SMPC + FMPC did not run


def test_the_failsafe_report_counts_collisions_by_kind_and_by_what_the_ev_applied() -> None:
    campaign = _script("failsafe_campaign")
    scenario = "family:dense:tv_bounds=thesis:tv_behaviour=responsible"
    cause = "hit tv={}: the monitor never named it; applied in the last 2 s: {}"
    hits = [
        {"scenario": scenario, "collision_at_fault": "0.0", "collision_kind": "from_behind",
         "collision_cause": cause.format(2, "failsafe_replan 9, smpc 1")},
        {"scenario": scenario, "collision_at_fault": "0.0", "collision_kind": "from_behind",
         "collision_cause": cause.format(4, "smpc 6, failsafe_replan 4")},
        {"scenario": scenario, "collision_at_fault": "1.0", "collision_kind": "side", "collision_cause": ""},
    ]  # fmt: skip
    kinds = campaign.collision_kinds(hits)[scenario]
    assert kinds == {"collisions": 3, "at_fault": 1, "kinds": {"from_behind": 2, "side": 1},
                     "applied": {"failsafe_replan": 1, "smpc": 1, "unknown": 1}}  # fmt: skip
    table = campaign._kinds_table({scenario: kinds})
    assert table[0].startswith("| family | TV behaviour | TV bounds | collisions | at fault | from_behind | side |")
    assert table[2] == "| dense | responsible | thesis | 3 | 1 | 2 | 1 | 1 | 1 | 1 |"


def test_the_failsafe_report_lists_each_collision_under_its_scenario() -> None:
    campaign = _script("failsafe_campaign")
    dense = "dense:tv_bounds=thesis:tv_behaviour=responsible"
    mixed = "mixed:tv_bounds=realistic:tv_behaviour=non_reactive"
    lines = [f"{dense} seed 4001 (point_mass): from_behind, x", f"{mixed} seed 4002 (bicycle): side, y",
             f"{dense} seed 4007 (bicycle): from_behind, z"]  # fmt: skip
    assert campaign._grouped(lines) == [
        "### dense, responsible TVs, thesis bounds: 2", "",
        "- seed 4001 (point_mass): from_behind, x", "- seed 4007 (bicycle): from_behind, z", "",
        "### mixed, non_reactive TVs, realistic bounds: 1", "", "- seed 4002 (bicycle): side, y", "",
    ]  # fmt: skip


def test_the_price_of_the_realistic_bounds_pairs_each_family_and_behaviour() -> None:
    campaign = _script("failsafe_campaign")

    def figures(speed: float, rate: float, emergency: float, idm: float) -> dict:
        return {"smpc_fmpc": {"mean_speed": speed, "failsafe_rate": rate, "emergency_steps": emergency},
                "idm": {"mean_speed": idm}}  # fmt: skip

    table = campaign.price({
        "family:braking:tv_bounds=thesis:tv_behaviour=responsible": figures(16.94, 0.144, 170.0, 24.0),
        "family:braking:tv_bounds=realistic:tv_behaviour=responsible": figures(15.01, 0.213, 261.0, 24.1),
        "family:dense:tv_bounds=thesis:tv_behaviour=responsible": figures(21.7, 0.045, 98.0, 26.3),
    }).splitlines()  # fmt: skip
    assert len(table) == 3  # header, rule, braking: dense has no realistic half
    assert table[2] == "| braking | responsible | 16.9 / 15.0 (-1.9) | 0.144 / 0.213 | 170 / 261 | 24.0 / 24.1 |"


COMMITTED_FAILSAFE = ROOT / "docs" / "results" / "runs" / "failsafe"


def test_the_committed_failsafe_report_is_what_its_committed_episodes_make(tmp_path: Path) -> None:
    """docs/failsafe_campaign.md and the README quote failsafe.md, failsafe_summary.md and
    failsafe_totals.md: they, and failsafe.json, are redrawn here from the committed
    episodes alone (a missing file fails, it does not skip)."""
    import gzip
    import shutil

    campaign = _script("failsafe_campaign")
    with gzip.open(COMMITTED_FAILSAFE / "episodes.csv.gz", "rb") as src, (tmp_path / "episodes.csv").open("wb") as dst:
        shutil.copyfileobj(src, dst)
    committed = json.loads((COMMITTED_FAILSAFE / "failsafe.json").read_text())
    text = campaign.write_report(tmp_path, committed["wall"])
    assert text == (COMMITTED_FAILSAFE / "failsafe.md").read_text()
    for name in ("failsafe_summary.md", "failsafe_totals.md", "failsafe.json"):  # JSON as text: its NaN
        assert (tmp_path / name).read_text() == (COMMITTED_FAILSAFE / name).read_text(), name


def test_executor_throughput_times_both_executors_on_the_same_episodes(tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the 'ray' extra is not installed (pip install 'gridmpc[ray]')")
    throughput = _script("executor_throughput")
    suite = tmp_path / "tiny.yaml"
    suite.write_text("scenarios: [thesis_linear_lk]\nagents: [idm]\nepisodes: 2\nseed: 920000\nworkers: 2\n")
    argv = ["--suite", str(suite), "--episodes", "2", "--rounds", "1", "--ray-address", "none", "--out", str(tmp_path)]
    assert throughput.main(argv) == 0  # 0: both executors wrote the same episodes
    text = (tmp_path / "throughput.md").read_text()
    assert "| 1 | local | 2 |" in text and "| 1 | ray | 2 |" in text and "Ray / local" in text


def test_the_thesis_presets_are_flagged_by_their_lane_change_assumption_alone(tmp_path: Path) -> None:
    """The documented finding, pinned: as the presets are (TVs keep their announced maneuvers)
    the monitor flags SMPC + FMPC's overtake of thesis_linear_lk; with lane_changes: any it
    does not, and the EV still overtakes."""
    script = _script("thesis_lane_changes")
    script.PRESETS = ("thesis_linear_lk",)
    out = tmp_path / "t.md"
    assert script.main(["--episodes", "1", "--out", str(out)]) == 0
    rows = [line.split(" | ") for line in out.read_text().splitlines() if line.startswith("| `thesis_linear_lk`")]
    announced, any_change = rows
    assert announced[3] == "1" and int(announced[4]) > 0  # flagged, with violation steps
    assert any_change[3] == "0" and any_change[4] == "0" and any_change[7].startswith("1 of 1")


def test_safety_campaign_reports_per_part_of_the_family_and_redraws_from_its_run(tmp_path: Path) -> None:
    campaign = _script("safety_campaign")
    assert campaign.main(["--episodes", "2", "--workers", "1", "--out", str(tmp_path)]) == 0
    full, summary = (tmp_path / "campaign.md").read_text(), (tmp_path / "campaign_summary.md").read_text()
    rows = summary.strip().splitlines()
    assert len(rows) == 4 and all("| **all** |" in row for row in rows[2:])  # header, rule, one row per agent
    assert {row.split(" | ")[0].strip("| ") for row in rows[2:]} == {"smpc", "smpc_fmpc"}
    assert all(row in full for row in rows)
    (tmp_path / "campaign.md").unlink()
    assert campaign.main(["--report", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "campaign.md").read_text() == full


def test_assumption_stress_writes_its_table_and_redraws_it_from_its_rows(tmp_path: Path) -> None:
    stress = _script("assumption_stress")
    argv = ["--episodes", "1", "--factors", "1,2", "--kinds", "tv", "--workers", "1", "--out", str(tmp_path)]
    assert stress.main(argv) == 0
    table = (tmp_path / "stress.md").read_text()
    assert table.splitlines()[0] == "| stress, agent | f = 1 | f = 2 |"
    assert "| TV noise and acceleration bounds, SMPC + FMPC: collisions / flagged | " in table
    assert stress.main([*argv, "--report"]) == 0
    assert (tmp_path / "stress.md").read_text() == table


def _rear_end_log(tv_ahead: tuple[float, float] | None, beside: tuple[float, float] | None):
    """An EV in lane 1 of 3 braking from 20 m/s to a standstill over 10 steps (0.2 s), hit
    from behind by TV 0; optional TVs ahead in its lane and in lane 2 (gap at the end, speed)."""
    import numpy as np

    from agents.episode import EpisodeLog

    log = EpisodeLog("family:mixed", "smpc_fmpc", 1, road=(3, 3.5), dt=0.2)
    speeds = [20.0] * 5 + list(np.linspace(20.0, 0.2, 10))
    s = 100.0
    for k, v in enumerate(speeds):
        s += v * 0.2
        log.ego.append(np.array([s, 5.25, v, 0.0, v, 0.0]))
        log.inputs.append(np.array([-6.0 if k >= 5 else 0.0, 0.0]))
        rows = [[s - 8.0, 9.0, 5.25, 0.0]]
        for tv, d in ((tv_ahead, 5.25), (beside, 8.75)):
            if tv is not None:
                rows.append([s + tv[0], tv[1], d, 0.0])
        log.tvs.append(np.array(rows))
    log.contact = {"tv": 0, "time": 3.0, "kind": "from_behind", "at_fault": False, "delta_v": 4.0}
    return log


def test_rear_end_causes_name_what_the_ev_stopped_for() -> None:
    script = _script("rear_end_causes")
    beside = script.analyse(_rear_end_log(None, (7.0, 0.0)))
    assert beside["cause"] == "stopped car beside" and beside["beside"] == [[7.0, 0.0, 2]]
    assert beside["lane"] == 1 and beside["speed_before"] == 20.0 and beside["slow_down_from"] == 1.8
    assert beside["hardest_braking"] == 6.0 and beside["hitter_speed"] == 9.0 and beside["ahead"] is None
    # a stopped car ahead in the EV's own lane is the reason, whatever stands beside
    ahead = script.analyse(_rear_end_log((15.0, 0.0), (7.0, 0.0)))
    assert ahead["cause"] == "slow car ahead" and ahead["ahead"] == [15.0, 0.0]
    # a faster car ahead and a moving car beside explain nothing
    other = script.analyse(_rear_end_log((30.0, 25.0), (7.0, 20.0)))
    assert other["cause"] == "other" and other["beside"] == []
    rows = [{"agent": "smpc_fmpc", "status": "ok", "collision": "1.0", "collision_kind": "from_behind"},
            {"agent": "smpc_fmpc", "status": "ok", "collision": "1.0", "collision_kind": "rear_end"},
            {"agent": "idm", "status": "ok", "collision": "1.0", "collision_kind": "from_behind"},
            {"agent": "smpc_fmpc", "status": "ok", "collision": "0.0", "collision_kind": ""}]  # fmt: skip
    assert script.collisions(rows, "smpc_fmpc") == rows[:1]
    found = [{"scenario": "mixed", "seed": 1, "ego_model": "point_mass", **beside}]
    text = script.markdown(found, "smpc_fmpc", 3)
    assert "1 of the run's 3 from-behind collisions" in text and "| stopped car beside | 1 |" in text
    assert "| slow car ahead | 0 |" in text and "7 m, 0 (lane 2)" in text


def _lost_log(tv_speed: float, ev_speed: float, refusal: str):
    """An EV in lane 1 of 3 at ``ev_speed`` with a TV in lane 0 beside it (centre 3.8 m ahead:
    its rear 1.2 m behind the EV's front) at ``tv_speed``; certified at steps 1-3, not at step 4
    (``refusal``), again at step 5. Step 0 precedes the first certificate."""
    import numpy as np

    from agents.episode import EpisodeLog

    log = EpisodeLog("family:mixed", "shield:ppo", 1, road=(3, 3.5), dt=0.2, tv_sizes=np.array([[5.0, 2.0]]))
    s_ev, s_tv = 100.0, 103.8
    for holds in [False, True, True, True, False, True]:
        log.ego.append(np.array([s_ev, 5.25, ev_speed, 0.0, ev_speed, 0.0]))
        log.tvs.append(np.array([[s_tv, tv_speed, 1.75, 0.0]]))
        log.steps.append({"invariant_holds": holds, "failsafe_refusal": "" if holds else refusal,
                          "applied": "agent" if holds else "emergency"})  # fmt: skip
        s_ev, s_tv = s_ev + ev_speed * 0.2, s_tv + tv_speed * 0.2
    return log


def test_certificate_lost_causes_name_why_the_stored_failsafe_failed(tmp_path: Path) -> None:
    script = _script("certificate_lost_causes")
    footprint = "every TV: footprint meets the worst-case occupancy at step 11; in lane: footprint meets it too"
    # the TV 1 m/s faster: its rear 0.6 m behind the EV's front at step 3 (beside), 0.4 m at
    # step 4 (within the 0.5 m margin: ahead)
    log = _lost_log(21.0, 20.0, footprint)
    assert script.lost_steps(log) == [(4, 3)]  # step 0 is before the first certificate
    passed = script.analyse(log, 4, 3)
    assert passed["cause"] == "a TV beside pulled ahead" and passed["pulled_ahead"] == [[4.6, 21.0]]
    assert passed["speed"] == 20.0 and passed["refusal"] == footprint and passed["applied"] == "emergency"
    # the same speed: the TV stays beside, nothing explains the refusal
    assert script.analyse(_lost_log(20.0, 20.0, footprint), 4, 3)["cause"] == "other"
    # ... unless it left the bounds the planner was given: 0.5 m/s lateral speed in one step
    bounded = _lost_log(20.0, 20.0, footprint)
    bounded.tv_bounds = {"accel": (-3.0, 2.0), "lateral_accel": (-0.25, 0.25), "lateral_speed": (-1.0, 1.0)}
    assert script.analyse(bounded, 4, 3)["out_of_bounds"] == []
    bounded.tvs[4] = bounded.tvs[4].copy()
    bounded.tvs[4][0, 3] = 0.5
    left = script.analyse(bounded, 4, 3)
    assert left["cause"] == "a TV left its bounds" and left["out_of_bounds"] == [[3.8, "lateral_accel", 2.5]]
    page = script.markdown([{"scenario": "s", "agent": "a", "seed": 1, **left}], tmp_path / "r", 1)
    assert "| 3.8 m, lateral_accel 2.5 |" in page and "| lateral_accel | 1 |" in page and "| accel | 0 |" in page
    # crawling, the stored stop past the terminal set's row
    stop = "every TV: terminal set: too close behind a TV or phantom to stop; in lane: the same"
    crawl = script.analyse(_lost_log(0.0, 0.5, stop), 4, 3)
    assert crawl["cause"] == "stopping inside the terminal gap" and crawl["pulled_ahead"] == []
    # at speed the terminal-set reason alone is not that class
    assert script.analyse(_lost_log(20.0, 20.0, stop), 4, 3)["cause"] == "other"
    found = [{"scenario": "mixed", "agent": "shield:ppo", "seed": 1, **passed}]
    text = script.markdown(found, tmp_path / "rl_hard", 1)
    assert "1 steps in 1 episodes" in text and "| a TV beside pulled ahead | 1 | 1 | 20.00-20.00 |" in text
    assert "| stopping inside the terminal gap | 0 | 0 | - |" in text and "| 4 | 1 | 20.00 |" in text
    assert "| 4.6 m, 21 |" in text
    # a run from before the metric is refused by name
    run = tmp_path / "old"
    run.mkdir()
    (run / "episodes.csv").write_text("scenario,agent,episode,seed,status\nmixed,idm,0,1,ok\n")
    with pytest.raises(SystemExit):
        script.main([str(run), "--markdown", str(tmp_path / "out.md")])
    assert not (tmp_path / "out.md").exists()


def test_a_model_retrained_from_its_manifest_repeats_its_validation_history(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3", reason="the 'rl' extra is not installed")
    from agents import train

    out = tmp_path / "ppo_tiny.zip"
    assert train.main(["--algo", "ppo", "--scenario", "mixture", "--timesteps", "128", "--seed", "5",
                       "--eval-freq", "64", "--eval-episodes", "1", "--out", str(out), "--set", "n_envs=2",
                       "--set", "n_steps=32", "--set", "batch_size=32", "--set", "n_epochs=2"]) == 0  # fmt: skip
    script = _script("reproduce_training")
    page = tmp_path / "again.md"
    assert script.main([str(out.with_suffix(".json")), "--timesteps", "128", "--markdown", str(page)]) == 0
    rows = [line for line in page.read_text().splitlines() if line.startswith("| ppo_tiny |")]
    # evaluations at 64 and 128 steps; the code column names what each training ran: this
    # process's checkout ("no git" for an installed package) -> the retraining's (run from
    # the project folder, a checkout where there is one)
    from agents.provenance import git_state

    git = git_state()
    here = "no git" if git is None else git["commit"][:7] + ("+" if git["uncommitted_changes"] else "")
    code = re.compile(rf"\| yes \| {re.escape(here)} -> (no git|[0-9a-f]{{7}}\+?) \|$")
    assert len(rows) == 2 and all(code.search(row) for row in rows)
    twin = tmp_path / "twin" / "ppo_tiny_b.json"  # the same run under another name: two retrainings at once
    twin.parent.mkdir()
    twin.write_text(out.with_suffix(".json").read_text())
    together = tmp_path / "together.md"
    argv = [str(out.with_suffix(".json")), str(twin), "--timesteps", "128", "--jobs", "2", "--markdown", str(together)]
    assert script.main(argv) == 0
    assert together.read_text() == page.read_text() + page.read_text().split("|---|\n", 1)[1].replace(
        "| ppo_tiny |", "| ppo_tiny_b |")  # fmt: skip
    manifest = json.loads(out.with_suffix(".json").read_text())
    del manifest["code"]  # a manifest from before trainings recorded their checkout
    manifest["command"] = manifest["command"].replace("--seed 5", "--seed 6")  # another seed: another history
    out.with_suffix(".json").write_text(json.dumps(manifest))
    assert script.main([str(out.with_suffix(".json")), "--timesteps", "128", "--markdown", str(page)]) == 1
    assert all(re.search(r"\| \*\*no\*\* \| not recorded -> (no git|[0-9a-f]{7}\+?) \|$", line)
               for line in page.read_text().splitlines() if line.startswith("| ppo_tiny |"))  # fmt: skip


def test_the_rl_comparison_pools_each_suite_from_its_summary(tmp_path: Path) -> None:
    """Counts are the sums over the suite's scenarios, speeds the episode-weighted means;
    a figure the suite cannot give (stock traffic: the monitor; before the contact classes,
    the fault) is '-'."""
    script = _script("rl_comparison")
    default, stock = ROOT / "docs/results/runs/default", ROOT / "docs/results/runs/stock"
    out = tmp_path / "cmp.md"
    argv = [f"default={default}", f"stock={stock}", "--agents", "smpc_fmpc,ppo", "--markdown", str(out)]
    assert script.main(argv) == 0
    rows = [[cell.strip() for cell in line.split("|")[1:-1]] for line in out.read_text().splitlines()[2:]]
    assert [row[:2] for row in rows] == [["default", "smpc_fmpc"], ["", "ppo"], ["stock", "smpc_fmpc"], ["", "ppo"]]
    summary = json.loads((default / "summary.json").read_text())
    cells = [cell for key, cell in summary.items() if key.endswith("/ppo")]
    episodes = sum(c["episodes"] for c in cells)
    collisions = round(sum(c["collision"]["mean"] * c["collision"]["n"] for c in cells))
    speeds = [(c["mean_speed"]["mean"], c["mean_speed"]["n"]) for c in cells]
    speed = sum(m * n for m, n in speeds) / sum(n for _, n in speeds)
    ppo = rows[1]
    assert ppo[2] == str(episodes) and ppo[4] == f"{collisions}/{episodes}" and ppo[7] == f"{speed:.2f}"
    assert rows[2][5] == "0/80" and rows[2][6] == "-"  # stock traffic: contact classes, no monitor
    old_stock = ROOT / "docs/results/runs/stock_0"  # a run before the stock adapter's contact classes
    assert script.main([f"stock={old_stock}", "--agents", "smpc_fmpc", "--markdown", str(out)]) == 0
    assert [cell.strip() for cell in out.read_text().splitlines()[2].split("|")[1:-1]][5:7] == ["-", "-"]
    with pytest.raises(SystemExit):
        script.main(["default", "--markdown", str(out)])
    with pytest.raises(SystemExit):  # the same cells twice
        script.main([f"default={default}", f"default={default}", "--markdown", str(out)])
    later = tmp_path / "later"  # agents run later on the same seeds join the suite's rows
    later.mkdir()
    ppo_only = {key: cell for key, cell in summary.items() if key.endswith("/ppo")}
    (later / "summary.json").write_text(json.dumps(ppo_only))
    rest = tmp_path / "rest"
    rest.mkdir()
    (rest / "summary.json").write_text(json.dumps({k: c for k, c in summary.items() if k not in ppo_only}))
    argv = [f"default={rest}", f"default={later}", "--agents", "smpc_fmpc,ppo", "--markdown", str(out)]
    assert script.main(argv) == 0
    joined = [[cell.strip() for cell in line.split("|")[1:-1]] for line in out.read_text().splitlines()[2:]]
    assert joined == rows[:2]


def test_the_rl_comparison_by_family_pools_a_familys_behaviours(tmp_path: Path) -> None:
    """--by-family: a family's TV behaviours are one column (counts summed over their
    episodes), a plain scenario its own column; off road, emergency and lost-certificate
    steps summed over the suite, '-' for an agent that has none (no planner) or a run from
    before the metric."""
    script = _script("rl_comparison")

    def cell(
        scenario: str, agent: str, n: int, fault: int, flagged: int, emergency: float | None, lost: float | None = None
    ) -> dict:
        rate = lambda k: {"mean": k / n, "n": n}  # noqa: E731
        per_step = lambda v: {"mean": v, "n": n} if v is not None else {"mean": 0.0, "n": 0}  # noqa: E731
        with_lost = {"certificate_lost_steps": per_step(lost)} if lost is not None else {}  # absent: an old run
        return {"scenario": scenario, "agent": agent, "episodes": n, "errors": 0, "collision": rate(fault),
                "collision_at_fault": rate(fault), "flagged": rate(flagged), "offroad": rate(fault // 2),
                "emergency_steps": per_step(emergency), **with_lost,
                **{m: {"mean": 1.0, "n": n} for m in script.MEANS}}  # fmt: skip

    cells = [cell("family:cut_in:tv_behaviour=responsible", "ppo", 10, 2, 3, None),
             cell("family:cut_in:tv_behaviour=non_reactive", "ppo", 10, 1, 4, None),
             cell("random_two_lane", "ppo", 5, 0, 1, None),
             cell("family:cut_in:tv_behaviour=responsible", "smpc_fmpc", 10, 0, 0, 0.5, 0.1),
             cell("family:cut_in:tv_behaviour=non_reactive", "smpc_fmpc", 10, 0, 0, 0.2, 0.0),
             cell("random_two_lane", "smpc_fmpc", 5, 0, 0, 0.0, 0.0)]  # fmt: skip
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({f"{c['scenario']}/{c['agent']}": c for c in cells}))
    out = tmp_path / "family.md"
    argv = [f"hard={run}", "--agents", "ppo,smpc_fmpc", "--markdown", str(tmp_path / "c.md"), "--by-family", str(out)]
    assert script.main(argv) == 0
    text = out.read_text()
    header = "| hard: agent | `cut_in` | `random_two_lane` | off road | emergency steps | certificate lost [steps] |"
    assert header in text
    assert "| ppo | 3 / 7 of 20 | 0 / 1 of 5 | 1 | - | - |" in text  # off road: 1 of the first cell's 10
    assert "| smpc_fmpc | 0 / 0 of 20 | 0 / 0 of 5 | 0 | 7 | 1 |" in text


def test_shield_ab_drives_the_same_episodes_under_each_setting(tmp_path: Path) -> None:
    ab = _script("shield_ab")
    out = tmp_path / "ab.md"
    argv = ["--agent", "shield:idm", "--seed", "919000", "--episodes", "1", "--cells",
            "family:cut_in:tv_behaviour=non_reactive", "--variants", "shield_search=0", "shield_search=0",
            "--markdown", str(out), "--json", str(tmp_path / "ab.json")]  # fmt: skip
    assert ab.main(argv) == 0
    results = json.loads((tmp_path / "ab.json").read_text())
    (first,) = results["shield_search=0"]  # the same setting twice is one variant
    assert first["limited"] == 0.0 and first["at_fault"] == 0.0  # no search: nothing limited
    assert out.read_text().count("| `shield_search=0` | 1 |") == 1
    with pytest.raises(SystemExit, match="is not KEY=VALUE"):
        ab.parse_variant("shield_search")


def test_sync_results_puts_each_files_table_into_the_pages_that_quote_it(tmp_path: Path) -> None:
    script = _script("sync_results")
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "t.md").write_text("| a |\n|---|\n| 2 |\n")
    page = "# Results\n\n<!-- results: docs/results/t.md -->\n| a |\n|---|\n| 1 |\n<!-- /results -->\n\nAfter.\n"
    (tmp_path / "README.md").write_text(page)
    (tmp_path / "docs" / "other.md").write_text("no block\n")
    assert script.main(["--check"], root=tmp_path) == 1
    assert (tmp_path / "README.md").read_text() == page  # --check changes nothing
    assert script.main([], root=tmp_path) == 0
    assert (tmp_path / "README.md").read_text() == page.replace("| 1 |", "| 2 |")
    assert script.main(["--check"], root=tmp_path) == 0
    assert (tmp_path / "docs" / "other.md").read_text() == "no block\n"
