"""What produced a benchmark run: ``run.json`` beside its episodes.

A results folder says which agents ran, but ``sac`` names whatever model was committed
when it ran. ``run.json`` records, per invocation of ``gridmpc-bench`` on the folder (a
``--resume`` appends one), the command, the code (package version, git commit and whether
the checkout had uncommitted changes), the Python and package versions, and for every
learned agent the model files it ran with their SHA-256 and the training run they came
from (the manifest's command and, for a selected baseline, the chosen seed). Two runs
with the same ``run.json`` entries drove the same code and weights.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import platform
import shlex
import subprocess
import sys
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from agents.atomic import write_text_atomic
from agents.rl import models_dir

RUN_FILE = "run.json"
PACKAGES = ("gridmpc", "highway-env", "gymnasium", "numpy", "scipy", "casadi", "osqp", "onnxruntime",
            "stable-baselines3", "torch")  # fmt: skip
"""The distributions whose versions a run records (a missing one is recorded as None)."""
MODEL_SUFFIXES = (".onnx", ".zip", ".json")
ROOT = Path(__file__).resolve().parent.parent


def package_versions(names: Sequence[str] = PACKAGES) -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_state(root: Path = ROOT) -> dict[str, Any] | None:
    """The checkout's commit and whether tracked files differ from it; None outside a git
    checkout (an installed package) or without git."""
    if not (root / ".git").exists():
        return None

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True,
                              timeout=10).stdout  # fmt: skip

    try:
        commit = git("rev-parse", "HEAD").strip()
        changed = git("status", "--porcelain", "--untracked-files=no").splitlines()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "uncommitted_changes": len(changed)}


def model_record(model: Path) -> dict[str, Any]:
    """A model's files (name -> SHA-256) and the training its manifest records."""
    files = {}  # what ran is the .onnx (ppo / sac), the .zip (sb3:) or the .py (py:); the .json carries the training
    for path in [model] if model.suffix == ".py" else [model.with_suffix(s) for s in MODEL_SUFFIXES]:
        if path.is_file():
            files[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    committed = models_dir().resolve()
    if model.is_relative_to(committed):  # a committed baseline, in a checkout or installed
        shown = Path("models") / model.relative_to(committed)
    else:
        shown = model.relative_to(ROOT) if model.is_relative_to(ROOT) else model
    record: dict[str, Any] = {"model": str(shown), "sha256": files}
    manifest = model.with_suffix(".json")
    if manifest.is_file():
        data = json.loads(manifest.read_text())
        record["trained_by"] = data.get("command")
        if "selected_from" in data:
            record["selected"] = data["selected_from"].get("chosen")
    return record


def entry(argv: Sequence[str], settings: Mapping[str, Any], models: Mapping[str, Sequence[Path]]) -> dict[str, Any]:
    """One invocation's record: ``settings`` are the resolved run settings (seed, scenarios,
    agents, episodes, workers), ``models`` each learned agent's model files."""
    return {
        "started": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "command": shlex.join(["gridmpc-bench", *argv]),
        **settings,
        "git": git_state(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": package_versions(),
        "models": {agent: [model_record(path) for path in paths] for agent, paths in models.items()},
    }


def record(out: Path, new: Mapping[str, Any], resume: bool) -> None:
    """Write ``out/run.json``: this invocation, after the earlier ones when resuming."""
    path = out / RUN_FILE
    earlier: list[Any] = []
    if resume and path.is_file():
        try:
            earlier = json.loads(path.read_text())["invocations"]
        except (json.JSONDecodeError, KeyError, TypeError):
            print(f"warning: {path} is not a run record; starting a new one", file=sys.stderr)
    write_text_atomic(path, json.dumps({"invocations": [*earlier, dict(new)]}, indent=2) + "\n")
