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
