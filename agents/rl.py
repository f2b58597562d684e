"""stable-baselines3 policies as agents, and the manifest that ties a model to its env.

A trained model is only meaningful on the observation and action interface it was
trained on: the same feature layout (RLObservation), the same EV model and input
bounds, road lanes, reference speed and sampling time. ``interface_digest`` hashes
exactly those; traffic and road shape are not in it, because evaluating a policy in
other traffic is the point of a benchmark. ``load_policy`` refuses a model whose
manifest digest or spaces do not match the env it should drive.

Files of one model: ``NAME.zip`` (SB3's own format) and ``NAME.json`` (the manifest:
command, seed, budget, versions, digest, spaces, evaluation history).
"""

from __future__ import annotations

import functools
import hashlib
import json
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from gridmpc_env.env import unwrap
from gridmpc_env.observation import validate_observation
from gridmpc_env.wrappers import ROAD_NEAREST, RLObservation, RoadObservation, rl_observation

ALGORITHMS = ("ppo", "sac", "tqc")
"""Algorithms the trainer and the runner know: stable-baselines3's PPO and SAC, and
sb3-contrib's TQC (SAC with a distributional critic that drops the top quantiles)."""
OFF_POLICY = ("sac", "tqc")
"""Algorithms with a replay buffer (part of a training's state) and a tanh-squashed actor."""


class ModelError(ValueError):
    """A model file that is missing, unreadable, or made for another env interface."""


RL_EXTRA_HINT = (
    "pip install '.[rl]' (on a machine without a GPU first: pip install torch --index-url "
    "https://download.pytorch.org/whl/cpu)"
)
"""How to get torch and stable-baselines3, for the errors that need them."""


def interface(env: gym.Env, kind: str = "slots") -> dict[str, Any]:
    """What a policy depends on: observation layout, EV model and bounds, dt; with the
    ``slots`` observation also the lanes (its features place TVs on the road's d), with
    ``road`` not (its features are lane-relative)."""
    base = unwrap(env)
    cfg = base.config
    common = {
        "action": f"Box(-1, 1, (2,)) -> {base.actions.names} in [{base.actions.low.tolist()}, "
        f"{base.actions.high.tolist()}]",
        "ego_model": cfg.ego.model,
        "reference_speed": cfg.ego.reference_speed,
        "dt": cfg.dt,
    }
    if kind == "road":
        shape = RoadObservation(env).observation_space.shape
        assert shape is not None
        return {"observation": f"RoadObservation(flat, {shape[0]} features, nearest={ROAD_NEAREST})", **common}
    shape = RLObservation(env).observation_space.shape
    assert shape is not None
    return {
        "observation": f"RLObservation(flat, {shape[0]} features, max_tvs={cfg.observation.max_tvs})",
        **common,
        "lanes": base.geometry.lanes,
        "lane_width": base.geometry.lane_width,
    }


def action_bounds(env: gym.Env) -> dict[str, Any]:
    """The physical inputs the normalized action [-1, 1]^2 spans in ``env`` (names, low, high)."""
    actions = unwrap(env).actions
    return {"names": list(actions.names), "low": actions.low.tolist(), "high": actions.high.tolist()}


def action_map(manifest: dict[str, Any], env: gym.Env) -> tuple[np.ndarray, np.ndarray] | None:
    """``(scale, offset)`` that turn the model's normalized action into ``env``'s for the same
    physical input, when the env's input bounds contain the model's (highway-env's ego may
    brake at 8 m/s^2, ours at 6: a policy trained on ours commands the same inputs there);
    None when the bounds are the same or the model does not record them."""
    theirs, ours = manifest.get("action_bounds"), action_bounds(env)
    if theirs is None or theirs == ours:
        return None
    low_m, high_m = np.array(theirs["low"]), np.array(theirs["high"])
    low_e, high_e = np.array(ours["low"]), np.array(ours["high"])
    if theirs["names"] != ours["names"] or np.any(low_m < low_e) or np.any(high_m > high_e):
        return None
    scale = (high_m - low_m) / (high_e - low_e)
    offset = 2.0 * (low_m - low_e) / (high_e - low_e) + scale - 1.0
    return scale, offset


def interface_digest(env: gym.Env, kind: str = "slots") -> str:
    """Short SHA-256 of :func:`interface` (stable across runs and machines)."""
    return _digest(interface(env, kind))


def _digest(fields: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def versions() -> dict[str, str]:
    names = ("gridmpc", "stable-baselines3", "sb3-contrib", "torch", "gymnasium", "highway-env", "numpy")
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    import platform

    found["python"] = platform.python_version()
    return found


def manifest_path(model_path: Path) -> Path:
    return model_path.with_suffix(".json")


def models_dir() -> Path:
    """Folder of the committed baseline models (``models/``, installed as ``agents.models``)."""
    try:
        return Path(str(resources.files("agents.models")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "models"


def baseline_path(algo: str, env: gym.Env) -> Path:
    """The committed baseline of ``algo`` for this env: ``<algo>_<EV model>.zip`` for ours;
    for highway-env's stock traffic ``<algo>_stock_<n>lanes.zip``, the model trained there
    (lanes are part of its interface), where one is committed, else ``<algo>_bicycle.zip``:
    highway-env's ego is a kinematic bicycle, and the ``road`` observation fits any lane count.
    A ModelError names the EV model that has no such file (and the ones that have)."""
    from gridmpc_env.stock import StockHighwayEnv

    base = unwrap(env)
    if isinstance(base, StockHighwayEnv):
        trained_there = models_dir() / f"{algo}_stock_{base.lanes}lanes.zip"
        if trained_there.is_file():
            return trained_there
        ego_model, where = "bicycle", " (highway-env's stock traffic drives a kinematic bicycle)"
    else:
        ego_model, where = base.config.ego.model, ""
    path = models_dir() / f"{algo}_{ego_model}.zip"
    if not path.is_file():
        have = sorted(p.stem.removeprefix(f"{algo}_") for p in models_dir().glob(f"{algo}_*.zip"))
        raise ModelError(f"no committed {algo} model for the {ego_model} EV model{where}: {path} does not exist "
                         f"({algo} has models for: {', '.join(have) or 'none'})")  # fmt: skip
    return path


def read_manifest(model_path: Path) -> dict[str, Any]:
    path = manifest_path(model_path)
    if not path.is_file():
        raise ModelError(f"model manifest not found: {path} (train with gridmpc-train, which writes it)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ModelError(f"model manifest {path} is not valid JSON: {err}") from None
    for key in ("algo", "interface_digest"):
        if key not in manifest:
            raise ModelError(f"model manifest {path} lacks '{key}'")
    if manifest["algo"] not in ALGORITHMS:
        raise ModelError(f"model manifest {path}: unknown algo '{manifest['algo']}' (known: {', '.join(ALGORITHMS)})")
    return manifest


def observation_kind(manifest: dict[str, Any]) -> str:
    """The RL observation a model was trained on (``slots`` for models from before ``road``)."""
    return str(manifest.get("observation_kind", "slots"))


def check_model(model_path: str | Path, env: gym.Env) -> dict[str, Any]:
    """The manifest of ``model_path`` if it was trained for ``env``'s interface, else ModelError."""
    path = Path(model_path)
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    manifest = read_manifest(path)
    ours = interface(env, observation_kind(manifest))
    digest = _digest(ours)
    theirs = manifest.get("interface", {})
    if manifest["interface_digest"] != digest and not (
        action_map(manifest, env) is not None
        and _digest({**ours, "action": theirs.get("action")}) == manifest["interface_digest"]
    ):
        diff = [f"{k}: model {theirs.get(k)!r} vs env {v!r}" for k, v in ours.items() if theirs.get(k) != v]
        scenario = unwrap(env).config.name
        raise ModelError(
            f"model {path} was trained for another env interface than scenario '{scenario}' "
            f"(digest {manifest['interface_digest']} vs {digest}; " + "; ".join(diff or ["unknown fields"]) + ")"
        )
    return manifest


@functools.lru_cache(maxsize=8)
def _load_model(path: str, algo: str, mtime_ns: int) -> Any:
    """The SB3 model at ``path``, loaded once per process (the runner builds an agent per
    episode; the policies are stateless, so agents can share it). ``mtime_ns`` keys a
    retrained file to a fresh load."""
    return algorithm_class(algo).load(path, device="cpu")


def algorithm_class(algo: str) -> Any:
    """The SB3 (or sb3-contrib) class of ``algo``."""
    if algo == "tqc":
        from sb3_contrib import TQC

        return TQC
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


class PolicyAgent:
    """The agent API of a feed-forward policy on the RL features (``features``, the
    wrapper it was trained behind): ``predict(obs)`` on the Dict observation, ``reset()``
    a no-op. Subclasses give :meth:`action` of one feature row."""

    features: Any
    _space: Any

    def reset(self) -> None:
        """Nothing to reset: the policies are feed-forward."""

    _action_map: tuple[np.ndarray, np.ndarray] | None = None
    """The model's normalized action to the env's (:func:`action_map`); None: the same."""

    def predict(
        self, observation: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:  # fmt: skip
        validate_observation(observation, self._space)
        action = self.action(self.features.observation(observation), deterministic)
        if self._action_map is not None:
            scale, offset = self._action_map
            action = scale * np.clip(action, -1.0, 1.0) + offset
        return action, None

    def action(self, features: np.ndarray, deterministic: bool = True) -> np.ndarray:
        raise NotImplementedError


class SB3Agent(PolicyAgent):
    """A trained SB3 policy behind the agent API (``predict(obs)`` on the Dict observation).

    The Dict observation goes through the same :class:`RLObservation` the policy was
    trained on; the action is the policy's deterministic output. ``torch_threads`` sets
    torch's (process-wide) intra-op thread count; None leaves it alone.
    """

    def __init__(self, model_path: str | Path, env: gym.Env, torch_threads: int | None = 1) -> None:
        self.manifest = check_model(model_path, env)
        self._action_map = action_map(self.manifest, env)
        self.features = rl_observation(env, observation_kind(self.manifest))
        self._space = unwrap(env).observer.space()
        algo = self.manifest["algo"]
        try:
            import stable_baselines3  # noqa: F401
            import torch
        except ImportError as err:
            raise ModelError(f"sb3:{model_path} needs the rl extra (torch, stable-baselines3; {err.name} is "
                             f"missing): {RL_EXTRA_HINT}") from None  # fmt: skip

        if torch_threads is not None:
            # One observation per call: intra-op threads only add overhead (7 ms instead of
            # 0.3 ms per step when the other cores are busy, as in a parallel benchmark).
            torch.set_num_threads(torch_threads)

        try:
            self.model = _load_model(str(Path(model_path).resolve()), algo, Path(model_path).stat().st_mtime_ns)
        except Exception as err:  # SB3 raises many kinds for a corrupt zip
            raise ModelError(f"cannot load {algo} model {model_path}: {type(err).__name__}: {err}") from None
        if self.model.observation_space.shape != self.features.observation_space.shape:
            raise ModelError(
                f"model {model_path} expects observations of shape {self.model.observation_space.shape}, "
                f"the env gives {self.features.observation_space.shape}"
            )
        if self.model.action_space.shape != (2,):
            raise ModelError(f"model {model_path} outputs actions of shape {self.model.action_space.shape}, not (2,)")
        self.name = f"{algo}:{Path(model_path).name}"
        self.last_step_info: dict[str, Any] = {}

    def action(self, features: np.ndarray, deterministic: bool = True) -> np.ndarray:
        action, _ = self.model.predict(features, deterministic=deterministic)
        return np.asarray(action, dtype=float)
