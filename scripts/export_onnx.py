"""Export trained SB3 models to ONNX (``NAME.zip`` -> ``NAME.onnx``, recorded in ``NAME.json``).

Usage: ``python scripts/export_onnx.py [MODEL.zip ...]`` (default: every committed model in
``models/``). Needs the ``rl`` extra; running the exported policies needs only onnxruntime.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from agents.onnx_policy import export
from agents.rl import models_dir


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="*", help="model .zip files (default: models/*.zip)")
    args = parser.parse_args(argv)
    paths = [Path(p) for p in args.models] or sorted(models_dir().glob("*.zip"))
    for path in paths:
        print(f"{path} -> {export(path)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
