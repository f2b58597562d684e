"""The tables of a run (``gridmpc-bench report``): readable cells, the run's order, and the
committed tables are what the report makes of their summary.json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from agents import benchmark, report


@pytest.mark.parametrize(
    ("mean", "half", "text"),
    [(0.00667, 1.2e-18, "0.00667"),  # a spread of nothing: three significant digits
     (474.0, 750.0, "470 ± 750"),  # the mean to the spread's second digit
     (29.551, 0.153, "29.55 ± 0.15"),
     (8.7, 0.94, "8.70 ± 0.94"),
     (29.87506114, 6.5e-7, "29.875 ± <0.001"),  # at most five significant digits
     (3.0, math.nan, "3.00"),  # one episode: no interval
     (math.nan, 1.0, "-")],
)  # fmt: skip
def test_an_estimate_keeps_the_digits_its_spread_allows(mean: float, half: float, text: str) -> None:
    assert report.estimate(mean, half) == text


def test_rates_are_percentages_and_counts_keep_their_wilson_interval() -> None:
    assert report.percent(0.0825) == "8.2 %" and report.percent(0.0042) == "0.42 %" and report.percent(0.0) == "0.0 %"
    entry = {"mean": 0.0, "ci95": 0.0, "low": 0.0, "high": 0.0369, "n": 100}
    assert report.cell(entry, "episodes") == "0/100 (0.0 %; 0.0-3.7 %)" and report.cell(entry, "count") == "0/100"
    assert report.cell({"mean": math.nan, "ci95": math.nan, "n": 0}, "estimate") == "-"


def test_the_summary_keeps_the_suites_order() -> None:
    rows = [{"scenario": s, "agent": a, "status": "ok", "collision": 0.0}
            for s in ("zeta", "alpha") for a in ("smpc_fmpc", "idm")]  # fmt: skip
    order = ["zeta/smpc_fmpc", "zeta/idm", "alpha/smpc_fmpc", "alpha/idm"]
    assert list(benchmark.summarize(rows[::-1], order)) == order
    assert list(benchmark.summarize(rows)) == sorted(order)


def test_names_with_slashes_keep_their_scenario_and_agent() -> None:
    """A scenario may be a YAML path and an agent ``sb3:models/x.zip``: the tables and plots
    read the names the summary records, not a split of its key."""
    from agents.bench_plots import _split

    scenarios, agents = ("configs/scenarios/a.yaml", "highway-v0"), ("sb3:models/x.zip", "shield:sb3:m/y.zip")
    rows = [{"scenario": s, "agent": a, "status": "ok", "collision": 0.0} for s in scenarios for a in agents]
    summary = benchmark.summarize(rows)
    table = report.results_table(summary).splitlines()[2:]
    assert [line.split(" | ")[1] for line in table] == list(agents) * 2
    assert _split(summary) == (list(scenarios), list(agents))


def test_flagged_counts_the_episodes_with_a_monitor_violation_where_the_monitor_ran() -> None:
    violations = [0.0, 3.0, 1.0, math.nan]  # NaN: no monitor (highway-env's traffic)
    rows = [{"scenario": "s", "agent": "a", "status": "ok", "monitor_violations": v} for v in violations]
    flagged = benchmark.summarize(rows)["s/a"]["flagged"]
    assert flagged["mean"] == 2 / 3 and flagged["n"] == 3
    assert (flagged["low"], flagged["high"]) == benchmark.wilson_interval(2 / 3, 3)
    table = report.results_table(benchmark.summarize(rows))
    assert "| flagged |" in table.splitlines()[0] and "| 2/3 |" in table


def test_report_redraws_a_runs_tables_from_its_summary(tmp_path: Path, capsys) -> None:
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "idm", "--episodes", "2", "--no-plots", "--out"]
    assert benchmark.main([*argv, str(tmp_path)]) == 0
    written = {name: (tmp_path / name).read_text() for name in ("summary.md", "results.md")}
    for name in written:
        (tmp_path / name).unlink()
    assert benchmark.main(["report", str(tmp_path), "--no-plots"]) == 0
    assert all((tmp_path / name).read_text() == text for name, text in written.items())
    assert benchmark.main(["report", str(tmp_path / "nosuch")]) == 2
    assert "has no summary.json" in capsys.readouterr().err


PUBLISHED = sorted(Path(__file__).parents[2].glob("docs/results/runs/*/summary.json"))
"""Committed summaries of the runs the README and the docs quote."""


@pytest.mark.parametrize("summary", PUBLISHED, ids=[p.parent.name for p in PUBLISHED])
def test_the_committed_tables_are_what_the_report_makes_of_their_summary(summary: Path) -> None:
    data = json.loads(summary.read_text())
    assert (summary.parent / "summary.md").read_text() == report.summary_markdown(data)
    results = (summary.parent / "results.md").read_text()
    assert results.startswith(report.results_table(data, _agents(results)))


def _agents(results: str) -> list[str]:
    """The agent order the committed results.md was written with."""
    names = [line.split("|")[2].strip().strip("*") for line in results.splitlines()[2:] if line.startswith("|")]
    return list(dict.fromkeys(names))


def test_the_readme_and_docs_quote_the_committed_tables_verbatim() -> None:
    """Every ``<!-- results: PATH -->`` block of the README and the docs is PATH's table."""
    import re

    root = Path(__file__).parents[2]
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    blocks = [(page, m) for page in pages for m in re.finditer(r"<!-- results: (\S+) -->\n(.*?)<!-- /results -->",
                                                                 page.read_text(), flags=re.S)]  # fmt: skip
    assert blocks, "the README quotes the default suite's table"
    for page, match in blocks:
        source = root / match.group(1)
        assert match.group(2).strip() == source.read_text().strip(), f"{page.name}: {match.group(1)}"


def test_the_readme_example_runs() -> None:
    import re

    readme = (Path(__file__).parents[2] / "README.md").read_text()
    example = re.search(r"## A first episode\n\n```python\n(.+?)```", readme, flags=re.S)
    assert example
    exec(compile(example.group(1), "README example", "exec"), {})
