"""The benchmark runner's CLI: outputs, determinism across workers, resume, bad input."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import pytest

from agents import benchmark, provenance
from agents.rl import models_dir
from gridmpc_env.safety import KINDS

ARGS = ["--scenarios", "thesis_linear_lk", "--agents", "smpc_fmpc,idm", "--episodes", "2", "--seed", "3"]


def _rows(folder: Path) -> list[dict]:
    with (folder / "episodes.csv").open() as f:
        return list(csv.DictReader(f))


def test_bench_writes_csv_and_summaries(tmp_path: Path, capsys) -> None:
    assert benchmark.main([*ARGS, "--out", str(tmp_path)]) == 0
    rows = _rows(tmp_path)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert [r["seed"] for r in rows if r["agent"] == "idm"] == ["3", "4"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["thesis_linear_lk/smpc_fmpc"]["collision"]["mean"] == 0.0
    assert "|  | idm | 2 | 0 |" in (tmp_path / "summary.md").read_text()  # in the run's order, under its scenario
    assert "| `thesis_linear_lk` | **smpc_fmpc** | 2 | 0 | 0/2 |" in (tmp_path / "results.md").read_text()
    assert "4 episodes (0 errors)" in capsys.readouterr().out


def test_workers_give_identical_results(tmp_path: Path) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    assert benchmark.main([*ARGS, "--out", str(one)]) == 0
    assert benchmark.main([*ARGS, "--out", str(two), "--workers", "2"]) == 0
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("planner_ms")} for r in rows]  # noqa: E731
    assert strip(_rows(one)) == strip(_rows(two))  # timings differ, everything else must not


def test_resume_keeps_finished_episodes(tmp_path: Path, monkeypatch) -> None:
    calls = []
    real = benchmark.run_job

    def counting(job):
        calls.append(job)
        return real(job)

    monkeypatch.setattr(benchmark, "run_job", counting)
    assert benchmark.main(["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "1", "--out",
                           str(tmp_path)]) == 0  # fmt: skip
    assert benchmark.main(["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--out",
                           str(tmp_path), "--resume"]) == 0  # fmt: skip
    assert [j.episode for j in calls] == [0, 1]  # episode 0 was not run again
    assert [r["episode"] for r in _rows(tmp_path)] == ["0", "1"]


def test_resume_with_another_seed_is_refused(tmp_path: Path, capsys) -> None:
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "1", "--out", str(tmp_path)]
    assert benchmark.main(argv) == 0
    before = (tmp_path / "episodes.csv").read_text()
    record = (tmp_path / "run.json").read_text()
    assert benchmark.main([*argv, "--resume", "--seed", "5"]) == 2
    assert "has thesis_linear_lk / idm episode 0 with seed 0, this run would use 5" in capsys.readouterr().err
    assert (tmp_path / "episodes.csv").read_text() == before  # nothing lost
    assert (tmp_path / "run.json").read_text() == record  # the refused invocation is not recorded


def test_resume_of_a_run_by_older_code_is_refused(tmp_path: Path, capsys) -> None:
    """Episodes written before a metric existed lack its column: resuming would mix rows with
    and without it, so it is refused by the metric's name and nothing in the folder changes."""
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "1", "--out", str(tmp_path)]
    assert benchmark.main(argv) == 0
    rows = _rows(tmp_path)
    older = [c for c in rows[0] if c != "certificate_lost_steps"]  # as the code before that metric wrote it
    with (tmp_path / "episodes.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=older, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    before = (tmp_path / "episodes.csv").read_text()
    record = (tmp_path / "run.json").read_text()
    capsys.readouterr()
    assert benchmark.main([*argv[:5], "2", *argv[6:], "--resume"]) == 2
    assert "were written without certificate_lost_steps, which this code measures" in capsys.readouterr().err
    assert (tmp_path / "episodes.csv").read_text() == before and (tmp_path / "run.json").read_text() == record


def test_run_json_names_the_code_and_the_model_files_that_ran(tmp_path: Path) -> None:
    """Each invocation is recorded, a resume after the first; a learned agent's model files
    with their SHA-256, which agree with the ONNX hash its manifest recorded at export."""
    pytest.importorskip("onnxruntime")
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm,shield:sac", "--episodes", "1", "--no-plots",
            "--out", str(tmp_path)]  # fmt: skip
    assert benchmark.main(argv) == 0
    assert benchmark.main([*argv[:5], "2", *argv[6:], "--resume"]) == 0
    first, again = json.loads((tmp_path / "run.json").read_text())["invocations"]
    assert first["command"].startswith("gridmpc-bench --scenarios thesis_linear_lk --agents idm,shield:sac")
    assert (first["seed"], first["agents"], first["episodes"]) == (0, ["idm", "shield:sac"], 1)
    assert again["episodes"] == 2 and again["command"].endswith("--resume")
    assert first["packages"]["highway-env"] and first["python"]
    if (provenance.ROOT / ".git").exists():  # the code ran from a checkout: its commit (else an installed package)
        assert len(first["git"]["commit"]) == 40
    else:
        assert first["git"] is None
    (model,) = first["models"]["sac"]  # the point-mass SAC behind the shield: the model is named by its inner agent
    assert model["model"] == "models/sac_point_mass.zip"
    manifest = json.loads((models_dir() / "sac_point_mass.json").read_text())
    assert model["sha256"]["sac_point_mass.onnx"] == manifest["onnx"]["sha256"]
    assert model["trained_by"] == manifest["command"] and model["selected"] == manifest["selected_from"]["chosen"]
    assert "idm" not in first["models"]


def test_an_out_folder_with_results_is_refused_unless_resumed_or_overwritten(tmp_path: Path, capsys) -> None:
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--out", str(tmp_path)]
    assert benchmark.main(argv) == 0
    capsys.readouterr()
    before = (tmp_path / "episodes.csv").read_text()
    assert benchmark.main([*argv[:5], "1", *argv[6:]]) == 2  # a second, smaller run into the same folder
    err = capsys.readouterr().err.strip()
    assert err == f"error: '{tmp_path}' already holds results (episodes.csv): give --resume to continue them or " \
                  "--overwrite to replace them"  # fmt: skip
    assert (tmp_path / "episodes.csv").read_text() == before  # nothing lost
    assert benchmark.main([*argv, "--resume", "--overwrite"]) == 2
    assert benchmark.main([*argv[:5], "1", *argv[6:], "--overwrite"]) == 0
    assert len(_rows(tmp_path)) == 1


def test_without_a_terminal_progress_comes_as_lines(tmp_path: Path, capsys) -> None:
    """A log file or CI gets a line per 5 % of the episodes (or 30 s): done / total, rate,
    ETA, errors and collisions so far."""
    assert benchmark.main(["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--no-plots",
                           "--out", str(tmp_path)]) == 0  # fmt: skip
    lines = [line for line in capsys.readouterr().err.splitlines() if "episodes (" in line]
    assert len(lines) == 2 and lines[-1].startswith("2/2 episodes (100 %)")
    assert "per min, ETA 0:00, 0 errors, 0 collisions" in lines[-1]


def test_progress_lines_come_every_5_percent_or_30_seconds() -> None:
    import io

    from agents.progress import ProgressLines

    now = [0.0]
    out = io.StringIO()
    progress = ProgressLines(200, out, clock=lambda: now[0])
    for k in range(30):
        now[0] += 0.1 if k < 20 else 40.0  # fast, then slow
        progress.update({"status": "error" if k == 3 else "ok", "collision": 1.0 if k == 5 else 0.0})
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("10/200 episodes (5 %)") and lines[1].startswith("20/200")
    assert len(lines) == 2 + 10 and lines[-1].startswith("30/200") and lines[-1].endswith("1 errors, 1 collisions")


def test_a_crashing_episode_is_recorded_not_dropped(tmp_path: Path, monkeypatch) -> None:
    real = benchmark.run_episode

    def flaky(scenario, agent, seed, *args, **kwargs):
        if seed == 4:
            raise RuntimeError("solver exploded")
        return real(scenario, agent, seed, *args, **kwargs)

    monkeypatch.setattr(benchmark, "run_episode", flaky)
    assert benchmark.main(["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--seed", "3",
                           "--out", str(tmp_path)]) == 0  # fmt: skip
    rows = _rows(tmp_path)
    assert [r["status"] for r in rows] == ["ok", "error"] and "solver exploded" in rows[1]["error"]
    assert json.loads((tmp_path / "summary.json").read_text())["thesis_linear_lk/idm"]["errors"] == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--agents", "mpc"], "unknown agent 'mpc'"),
        (["--scenarios", "nowhere"], "unknown scenario 'nowhere'"),
        (["--episodes", "0"], "--episodes must be > 0"),
        (["--out", "/proc/forbidden"], "cannot write to output folder"),
        (["--executor", "dask"], "unknown --executor 'dask'"),
        (["--agents", "sb3:"], "needs a model path"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys, argv, message) -> None:
    base = {"--scenarios": "thesis_linear_lk", "--agents": "idm", "--episodes": "1", "--out": str(tmp_path)}
    base.update(dict(zip(argv[::2], argv[1::2], strict=True)))
    previous = tmp_path / "episodes.csv"
    previous.write_text("scenario,agent\nkept,kept\n")  # an earlier run's results
    code = benchmark.main([x for kv in base.items() for x in kv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert previous.read_text() == "scenario,agent\nkept,kept\n"  # bad input writes nothing
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.csv"]


def test_suite_file_and_overrides(tmp_path: Path) -> None:
    suite = tmp_path / "mine.yaml"
    suite.write_text("scenarios: [thesis_linear_lk]\nagents: [idm, smpc]\nepisodes: 1\nseed: 7\n")
    assert benchmark.main(["--suite", str(suite), "--agents", "idm", "--out", str(tmp_path / "o")]) == 0
    rows = _rows(tmp_path / "o")
    assert [(r["agent"], r["seed"]) for r in rows] == [("idm", "7")]
    assert benchmark.load_suite("planners").agents == ("smpc", "smpc_fmpc", "idm")


def test_bad_suites_are_refused(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: [thesis_linear_lk]\nagent: [idm]\n")
    assert benchmark.main(["--suite", str(bad), "--out", str(tmp_path)]) == 2
    assert "unknown config key 'bad.agent'" in capsys.readouterr().err
    assert benchmark.main(["--suite", "nosuch", "--out", str(tmp_path)]) == 2
    assert "unknown suite 'nosuch'" in capsys.readouterr().err


def test_ray_executor_gives_identical_results(tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the 'ray' extra is not installed (pip install 'gridmpc[ray]')")
    local, ray = tmp_path / "local", tmp_path / "ray"
    assert benchmark.main([*ARGS, "--out", str(local), "--no-plots"]) == 0
    assert benchmark.main([*ARGS, "--out", str(ray), "--executor", "ray", "--workers", "2", "--no-plots"]) == 0
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("planner_ms")} for r in rows]  # noqa: E731
    assert strip(_rows(local)) == strip(_rows(ray))


def test_plots_and_wilson_intervals(tmp_path: Path) -> None:
    assert benchmark.main([*ARGS, "--out", str(tmp_path)]) == 0
    for name in ("bars.png", "speed_vs_collision.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 20_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    collision = summary["thesis_linear_lk/smpc_fmpc"]["collision"]
    assert collision["low"] == 0.0 and collision["high"] == pytest.approx(0.6576, abs=1e-3)  # 0 of 2, Wilson
    assert "0/2 (0.0 %; 0.0-65.8 %)" in (tmp_path / "summary.md").read_text()
    low, high = benchmark.wilson_interval(0.5, 100)
    assert (low, high) == pytest.approx((0.4038, 0.5962), abs=1e-4)  # textbook value


def test_an_interrupted_run_keeps_its_episodes_and_resumes(tmp_path: Path, monkeypatch) -> None:
    real = benchmark.run_job

    def interrupted(job):
        if job.episode == 1:
            raise KeyboardInterrupt
        return real(job)

    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--out", str(tmp_path)]
    monkeypatch.setattr(benchmark, "run_job", interrupted)
    with pytest.raises(KeyboardInterrupt):
        benchmark.main(argv)
    assert [r["episode"] for r in _rows(tmp_path)] == ["0"]  # finished before the interrupt: kept
    monkeypatch.setattr(benchmark, "run_job", real)
    assert benchmark.main([*argv, "--resume"]) == 0
    assert [r["episode"] for r in _rows(tmp_path)] == ["0", "1"]


def test_a_killed_run_resumes_from_its_journal(tmp_path: Path, monkeypatch) -> None:
    """A run killed before it rewrote its CSV left its finished episodes in the journal (and
    maybe a line cut short): --resume keeps them and runs only the rest."""
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--out", str(tmp_path)]
    assert benchmark.main(argv) == 0
    first = [r for r in _rows(tmp_path) if r["episode"] == "0"]
    (tmp_path / "episodes.csv").unlink()
    journal = tmp_path / benchmark.JOURNAL
    journal.write_text(json.dumps(first[0]) + "\n" + '{"scenario": "thesis_lin')  # killed mid-line
    ran = []
    real = benchmark.run_job
    monkeypatch.setattr(benchmark, "run_job", lambda job: ran.append(job.episode) or real(job))
    assert benchmark.main([*argv, "--resume"]) == 0
    assert ran == [1] and [r["episode"] for r in _rows(tmp_path)] == ["0", "1"] and not journal.exists()


def test_atomic_writes_leave_no_temporary_files_and_keep_the_old_file_on_error(tmp_path: Path) -> None:
    from agents.atomic import atomic_path, write_text_atomic

    target = tmp_path / "result.csv"
    write_text_atomic(target, "a,b\n1,2\n")
    assert target.read_text() == "a,b\n1,2\n" and target.stat().st_mode & 0o044  # readable, not mkstemp's 0600
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash while writing")
    assert target.read_text() == "a,b\n1,2\n" and [p.name for p in tmp_path.iterdir()] == ["result.csv"]


def test_family_scenarios_vary_per_seed_and_are_recorded(tmp_path: Path, capsys) -> None:
    argv = ["--scenarios", "family:safety", "--agents", "smpc_fmpc", "--episodes", "2", "--seed", "1"]
    assert benchmark.main([*argv, "--out", str(tmp_path), "--no-plots"]) == 0
    rows = _rows(tmp_path)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert (rows[0]["lanes"], rows[0]["ego_model"]) == ("2", "bicycle") and float(rows[0]["curvature"]) < 0
    assert (rows[1]["lanes"], rows[1]["ego_model"]) == ("4", "bicycle")
    assert rows[0]["uncertified_steps"] == "0.0"
    assert benchmark.main(["--scenarios", "family:nosuch", "--agents", "idm", "--out", str(tmp_path)]) == 2
    assert "unknown family 'nosuch'" in capsys.readouterr().err
    stock = "sb3:models/ppo_stock_3lanes.zip"  # a slots model fits one lane count; a family's draws vary
    assert benchmark.main(["--scenarios", "family:safety", "--agents", stock, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert f"agent '{stock}' on scenario 'family:safety'" in err and "ego_model: model 'bicycle'" in err


def test_a_hard_family_runs_once_per_tv_behaviour_with_the_safety_columns(tmp_path: Path) -> None:
    argv = ["--scenarios", "family:jam_tail", "--agents", "idm", "--episodes", "2", "--seed", "900000"]
    assert benchmark.main([*argv, "--out", str(tmp_path), "--no-plots"]) == 0
    rows = _rows(tmp_path)
    assert [(r["scenario"], r["tv_behaviour"]) for r in rows] == [
        ("family:jam_tail:tv_behaviour=non_reactive", "non_reactive")] * 2 + [
        ("family:jam_tail:tv_behaviour=responsible", "responsible")] * 2  # fmt: skip
    for row in rows:
        assert row["status"] == "ok" and int(row["tvs"]) >= 2
        assert float(row["monitor_violations"]) >= 0 and row["collision_kind"] in ("", *KINDS)
        assert float(row["min_distance"]) >= 0 and row["uncertified_steps"] == "nan"  # IDM certifies nothing
    assert rows[0]["seed"] == rows[2]["seed"] == "900000"  # the same traffic for both behaviours


def test_help_lists_what_to_choose_from_and_what_a_run_writes(capsys) -> None:
    with pytest.raises(SystemExit):
        benchmark.main(["--help"])
    text = capsys.readouterr().out
    for name in ("thesis_linear_lk", "family:braking", "tv_bounds", "realistic", "highway-v0", "failsafe",
                 "episodes.csv", "summary.md", "--overwrite"):  # fmt: skip
        assert name in text, name


def test_config_error_is_public() -> None:
    import gridmpc_env
    from gridmpc_env import _validation

    assert gridmpc_env.ConfigError is _validation.ConfigError and issubclass(gridmpc_env.ConfigError, ValueError)
    with pytest.raises(gridmpc_env.ConfigError, match="nosuch"):
        gridmpc_env.load_scenario("nosuch")


def test_a_replayed_family_episode_carries_the_cells_name() -> None:
    """A family cell's episode runs on the family's base scenario; its log (and so the
    replay's title) names the cell the run knows it by."""
    cell = "family:cut_in:tv_behaviour=non_reactive"
    log = benchmark.episode_log(benchmark.Job(cell, "idm", 0, 919001))
    assert log.scenario == cell and log.steps


def test_failures_are_recorded_and_any_episode_replays_from_its_seed(tmp_path: Path, capsys) -> None:
    """SMPC alone runs into a TV on random_two_lane seed 2 (see test_campaign): with
    ``--record failures`` that episode is drawn, linked from summary.md, and
    ``gridmpc-replay`` redraws any episode, failed or not."""
    from agents import replay

    argv = ["--scenarios", "random_two_lane", "--agents", "smpc", "--episodes", "2", "--seed", "1", "--no-plots",
            "--record", "failures", "--out", str(tmp_path)]  # fmt: skip
    assert benchmark.main(argv) == 0
    rows = _rows(tmp_path)
    assert float(rows[1]["collision"]) > 0  # seed 2
    failed = sorted(int(r["episode"]) for r in rows if replay.is_failure(r))
    gifs = sorted((tmp_path / "replays").glob("*.gif"))
    assert [g.name for g in gifs] == [replay.replay_name("random_two_lane", "smpc", k) for k in failed]
    assert all(f"(replays/{gif.name})" in (tmp_path / "summary.md").read_text() for gif in gifs)
    capsys.readouterr()
    other = tmp_path / "again"
    assert replay.main([str(tmp_path), "--episode", "1", "--out", str(other)]) == 0
    redrawn = other / gifs[-1].name
    assert redrawn.stat().st_size > 10_000 and redrawn.read_bytes() == gifs[-1].read_bytes()  # the same episode
    assert replay.main([str(tmp_path), "--episode", "7"]) == 2
    assert "no episode 7" in capsys.readouterr().err
    # The recorded GIF shows the seconds before the first failure, --whole all of the episode.
    from PIL import Image

    start, end = replay.failure_window(rows[1])
    assert end - start <= replay.LEAD_S + replay.AFTER_S
    whole = tmp_path / "whole"
    assert replay.main([str(tmp_path), "--episode", "1", "--whole", "--out", str(whole)]) == 0
    with Image.open(gifs[-1]) as windowed, Image.open(whole / gifs[-1].name) as full:
        frames = windowed.n_frames
        assert abs(frames - (end - start) / (2 * 0.2)) <= 2 and full.n_frames > frames
    assert replay.failure_window(rows[0]) is None or replay.is_failure(rows[0])


USER_AGENTS = """
from agents import make_agent

def make_idm(env):  # your own agent: here IDM / MOBIL under another name
    return make_agent("idm", env)

def make_nothing(env):
    return object()
"""


def test_your_own_agent_runs_by_file_and_factory(tmp_path: Path, monkeypatch, capsys) -> None:
    """``py:<file.py>:<factory>`` drives as the agent its factory builds (here IDM / MOBIL,
    so its rows are idm's), in worker processes too and behind the shield; the run
    records the file's SHA-256; a missing file, factory or method is one line naming it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_agents.py").write_text(USER_AGENTS)
    agents = "idm,py:my_agents.py:make_idm,shield:py:my_agents.py:make_idm"
    argv = ["--scenarios", "random_two_lane", "--agents", agents, "--episodes", "2", "--seed", "5", "--workers", "2",
            "--no-plots", "--out", "run"]  # fmt: skip
    assert benchmark.main(argv) == 0
    rows = _rows(tmp_path / "run")
    timeless = lambda agent: [{k: v for k, v in r.items() if k != "agent" and not k.startswith("planner_ms")}  # noqa: E731
                              for r in rows if r["agent"] == agent]  # fmt: skip
    assert len(timeless("idm")) == 2 and timeless("py:my_agents.py:make_idm") == timeless("idm")
    assert {r["status"] for r in rows} == {"ok"} and len(timeless("shield:py:my_agents.py:make_idm")) == 2
    (record,) = json.loads((tmp_path / "run" / "run.json").read_text())["invocations"][0]["models"][
        "py:my_agents.py:make_idm"]  # fmt: skip
    assert record["sha256"] == {"my_agents.py": hashlib.sha256(USER_AGENTS.encode()).hexdigest()}
    for agent, message in [("py:nope.py:make_idm", "no file 'nope.py'"),
                           ("py:my_agents.py:make_ppo", "'my_agents.py' has no callable 'make_ppo'"),
                           ("py:no_such_module:make", "no module 'no_such_module'"),
                           ("py:make_idm", "give py:<module or file.py>:<factory>")]:  # fmt: skip
        assert benchmark.main([*argv[:3], agent, *argv[4:-1], f"bad_{len(message)}"]) == 2
        assert message in capsys.readouterr().err
    from agents import make_agent
    from gridmpc_env.registration import make_env

    with pytest.raises(ValueError, match="its factory returned an 'object', which lacks predict"):
        make_agent("py:my_agents.py:make_nothing", make_env("random_two_lane"))
