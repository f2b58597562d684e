"""Trained SB3 policies exported to ONNX and run with onnxruntime.

The committed baselines (``ppo``, ``sac``) drive through onnxruntime, so that the main job
(the benchmark) needs neither torch nor stable-baselines3; those stay in the ``rl`` extra
for training and for ``sb3:<model.zip>``. ``export`` follows SB3's export guide: the
policy's deterministic forward pass (``policy._predict``) traced by ``torch.onnx.export``,
with the post-processing SB3's ``predict`` does outside the network (clip PPO's Gaussian
mean to the action space; unscale SAC's tanh-squashed output) done here, as the guide says.

Files of one model: ``NAME.zip`` (SB3), ``NAME.onnx`` (this), ``NAME.json`` (the manifest,
whose ``onnx`` section names the file, its SHA-256, the action bounds and the
post-processing). ``tests/agents/test_rl.py`` checks each committed ONNX policy against
its torch policy to 1e-5 on 1000 observations.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.atomic import atomic_path, write_text_atomic
from agents.rl import (
    ModelError,
    PolicyAgent,
    action_map,
    algorithm_class,
    check_model,
    manifest_path,
    observation_kind,
    read_manifest,
)
from gridmpc_env.env import unwrap
from gridmpc_env.wrappers import rl_observation

OPSET = 17


def onnx_path(model_path: str | Path) -> Path:
    """The ONNX file beside a model (``NAME.zip`` -> ``NAME.onnx``)."""
    return Path(model_path).with_suffix(".onnx")


def export(model_path: str | Path) -> Path:
    """Write ``NAME.onnx`` beside ``NAME.zip`` and record it in the manifest (needs the
    ``rl`` extra: torch, stable-baselines3, onnx)."""
    import torch

    model_path = Path(model_path)
    manifest = read_manifest(model_path)
    model = algorithm_class(manifest["algo"]).load(str(model_path), device="cpu")
    policy = model.policy.eval()

    class Deterministic(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy

        def forward(self, observation: torch.Tensor) -> torch.Tensor:
            return self.policy._predict(observation, deterministic=True)

    shape = model.observation_space.shape
    assert shape is not None
    out = onnx_path(model_path)
    with atomic_path(out) as tmp, warnings.catch_warnings():
        # torch.export's exporter (the default since torch 2.9) cannot trace SB3's
        # distributions; the TorchScript exporter of SB3's guide can.
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # SB3's argument checks, constant for a trace
        torch.onnx.export(
            Deterministic(), (torch.zeros(1, *shape),), str(tmp), input_names=["observation"],
            output_names=["action"], dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}},
            opset_version=OPSET, dynamo=False,
        )  # fmt: skip
    space = model.action_space
    assert isinstance(space, gym.spaces.Box)
    manifest["onnx"] = {
        "file": out.name,
        "sha256": hashlib.sha256(out.read_bytes()).hexdigest(),
        "action_low": np.asarray(space.low, dtype=np.float64).tolist(),
        "action_high": np.asarray(space.high, dtype=np.float64).tolist(),
        "squashed": bool(model.policy.squash_output),
        "opset": OPSET,
        "torch": torch.__version__,
    }
    write_text_atomic(manifest_path(model_path), json.dumps(manifest, indent=2) + "\n")
    return out


class OnnxAgent(PolicyAgent):
    """An exported policy behind the agent API (``predict(obs)`` on the Dict observation):
    the same RL observation and deterministic action as :class:`SB3Agent`."""

    def __init__(self, model_path: str | Path, env: gym.Env) -> None:
        path = onnx_path(model_path)
        if not path.is_file():
            raise ModelError(f"ONNX policy not found: {path} (export it with: python scripts/export_onnx.py "
                             f"{Path(model_path).with_suffix('.zip')})")  # fmt: skip
        self.manifest = check_model(path, env)
        self._action_map = action_map(self.manifest, env)
        spec = self.manifest.get("onnx")
        if not spec:
            raise ModelError(f"manifest {manifest_path(path)} has no 'onnx' section: export the model again")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest != spec["sha256"]:
            raise ModelError(f"{path} is not the file its manifest records (SHA-256 {digest[:12]} vs "
                             f"{spec['sha256'][:12]}): export the model again")  # fmt: skip
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # one observation per call: threads only add overhead
        options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        self.features = rl_observation(env, observation_kind(self.manifest))
        self._space = unwrap(env).observer.space()
        width = self.session.get_inputs()[0].shape[-1]
        shape = self.features.observation_space.shape
        if shape is None or width != shape[0]:
            raise ModelError(f"ONNX policy {path} expects {width} features, the env gives {shape}")
        self.low, self.high = np.array(spec["action_low"]), np.array(spec["action_high"])
        self.squashed = bool(spec["squashed"])
        self.name = f"{self.manifest['algo']}:{path.name}"
        self.last_step_info: dict[str, Any] = {}

    def action(self, features: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The exported policy is the deterministic one."""
        return self.act(np.asarray(features, dtype=np.float32)[None])[0]

    def act(self, features: np.ndarray) -> np.ndarray:
        """Actions for a batch of feature rows (n, width), post-processed as SB3's predict."""
        raw = self.session.run(None, {"observation": np.asarray(features, dtype=np.float32)})[0].astype(float)
        if self.squashed:  # SAC: tanh output in [-1, 1], unscaled to the action space
            return self.low + 0.5 * (raw + 1.0) * (self.high - self.low)
        return np.clip(raw, self.low, self.high)  # PPO: the Gaussian's mean, clipped
