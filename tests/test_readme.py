"""The README's two commands exist, and CI runs the README's test command verbatim."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _first_commands(readme: str) -> list[str]:
    return re.findall(r"```bash\n(.+?)\n```", readme)[:2]


def test_ci_runs_the_readme_test_command() -> None:
    readme = (ROOT / "README.md").read_text()
    main_job, tests = _first_commands(readme)
    assert "gridmpc-" in main_job and "pytest" in tests
    ci = (ROOT / ".ci" / "run").read_text()
    match = re.search(r"^TEST_CMD='(.+)'$", ci, flags=re.MULTILINE)
    assert match and match.group(1) == tests
    assert 'eval "$TEST_CMD"' in ci


def test_readme_pictures_exist() -> None:
    readme = (ROOT / "README.md").read_text()
    for picture in re.findall(r"\]\((docs/img/[^)]+)\)", readme):
        assert (ROOT / picture).is_file(), picture


def test_readme_python_examples_run(capsys) -> None:
    """Every ```python block of the README runs as written (a newcomer copies them)."""
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.+?)\n```", readme, flags=re.S)
    assert len(blocks) >= 2  # the planner's loop and the shield around your own policy
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {"__name__": "readme_example"})
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == len(blocks) and "the shield took over" in printed[-1]
