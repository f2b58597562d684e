"""Refresh the quoted result tables of the README and the docs from the files that hold them.

A page quotes a table between ``<!-- results: PATH -->`` and ``<!-- /results -->`` (PATH
from the project root: a run's ``results.md``, a script's ``--markdown`` output); a test
checks that each block is its file verbatim. After a run rewrites such a file, this puts
the new table into every page that quotes it, so no figure is copied by hand.

Usage: ``python scripts/sync_results.py [--check]`` (``--check``: change nothing, exit 1 and
name the stale blocks if any).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- results: (\S+) -->\n)(.*?)(<!-- /results -->)", flags=re.S)


def pages(root: Path) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def synced(text: str, root: Path) -> tuple[str, list[str]]:
    """``text`` with every block replaced by its file's table, and the paths that changed."""
    stale: list[str] = []

    def fill(match: re.Match[str]) -> str:
        source = root / match.group(2)
        if not source.is_file():
            raise SystemExit(f"error: a block quotes {match.group(2)}, which does not exist")
        table = source.read_text().strip() + "\n"
        if match.group(3) != table:
            stale.append(match.group(2))
        return match.group(1) + table + match.group(4)

    return BLOCK.sub(fill, text), stale


def main(argv: Sequence[str] | None = None, root: Path = ROOT) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block is stale")
    args = parser.parse_args(argv)
    found = False
    for page in pages(root):
        if not page.is_file():
            continue
        text, stale = synced(page.read_text(), root)
        for path in stale:
            found = True
            print(f"{page.relative_to(root)}: {path}" + (" is stale" if args.check else " refreshed"))
        if stale and not args.check:
            page.write_text(text)
    return 1 if found and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
