"""The changelog (``docs/changelog.md``) from the git history: one section per day, a line
per commit subject, newest first. The pages say what is; this page says when it changed.

Usage: ``python scripts/changelog.py > docs/changelog.md``
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path


def changelog(repo: Path) -> str:
    log = subprocess.run(["git", "-C", str(repo), "log", "--no-merges", "--date=short", "--pretty=%ad%x09%h%x09%s"],
                         check=True, capture_output=True, text=True).stdout  # fmt: skip
    lines = ["# Changelog", "", "Generated from the git history by `python scripts/changelog.py`, newest first.", ""]
    day = None
    for entry in log.splitlines():
        date, commit, subject = entry.split("\t", 2)
        if date != day:
            lines += ["", f"## {date}", ""] if day is not None else [f"## {date}", ""]
            day = date
        lines.append(f"- `{commit}` {subject.replace('<', '&lt;')}")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    sys.stdout.write(changelog(Path(__file__).resolve().parent.parent))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
