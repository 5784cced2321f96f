"""A trained model folder (docs/training.md, "Model folders"): its ``meta.json``, checked, and the
model loaded from it with its observation statistics, for scoring.

The folder holds ``model.zip`` (the SB3 policy), ``vecnormalize.pkl`` (observation statistics,
optional) and ``meta.json`` (the env options it was trained with, its ``algo`` and, for the
shipped agents, their kind: ``face``, ``residual``). :mod:`agents.training` writes such folders;
loading one needs none of the training code.
"""

from __future__ import annotations

import importlib
import json
import pickle
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ramp_env.suite import AGENT_OPTIONS

#: The env options a model is trained with unless told otherwise (:func:`agents.training.train`), and
#: those of a folder without ``meta.json``.
TRAIN_ENV_OPTIONS: dict[str, Any] = {"observation": "default", "action": "normalized"}

#: The algorithms a model folder's ``algo`` names (and :func:`agents.training.fit` trains): name
#: -> (module, class, policy, default policy_kwargs); ``recurrent-ppo`` (sb3-contrib) adds an LSTM
#: to the actor and the critic, for partial observability (faulty detectors, incidents); 32 units,
#: not sb3-contrib's 256: about 5x faster on 2 cores, for an observation of 56 entries. ``sac`` and
#: ``td3`` are off-policy (a replay buffer; :data:`agents.training.OFF_POLICY`), with PPO's 64 x 64
#: layers, not SB3's 256 x 256: a gradient step (batch 256) 2.5x cheaper on one core.
ALGORITHMS = {"ppo": ("stable_baselines3", "PPO", "MlpPolicy", {}),
              "recurrent-ppo": ("sb3_contrib", "RecurrentPPO", "MlpLstmPolicy", {"lstm_hidden_size": 32}),
              "sac": ("stable_baselines3", "SAC", "MlpPolicy", {"net_arch": [64, 64]}),
              "td3": ("stable_baselines3", "TD3", "MlpPolicy", {"net_arch": [64, 64]})}


def algorithm_class(algo: str):
    """The SB3 class of ``algo`` (:data:`ALGORITHMS`); ValueError naming the valid ones."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algo: unknown value {algo!r}; valid: {list(ALGORITHMS)}")
    module, cls = ALGORITHMS[algo][:2]
    return getattr(importlib.import_module(module), cls)


#: The keys of a model folder's ``meta.json`` that loading reads, with their types; training
#: writes them and more (docs/training.md, "Model folders").
META_KEYS: dict[str, type | tuple[type, ...]] = {"env_options": dict, "algo": str, "face": str, "residual": dict,
                                                 "observation_scope": str, "timesteps": int, "wall_time_s": (int, float)}


def read_meta(path: str | Path) -> dict[str, Any]:
    """A model folder's ``meta.json``, checked (each error names the file and the field), or, where
    the folder has none (a model saved by your own SB3 code), the defaults: the training env options
    :data:`TRAIN_ENV_OPTIONS` and ``algo`` ``"ppo"``."""
    file = Path(path) / "meta.json"
    if not file.is_file():
        return {"env_options": dict(TRAIN_ENV_OPTIONS), "algo": "ppo"}
    try:
        meta = json.loads(file.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{file}: not JSON ({err})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{file}: a JSON object is expected, got {type(meta).__name__}")
    if "env_options" not in meta:
        raise ValueError(f"{file}: 'env_options' (the env options the model was trained with, an object) is missing")
    for key, kind in META_KEYS.items():
        if key in meta and not isinstance(meta[key], kind) or isinstance(meta.get(key), bool):
            raise ValueError(f"{file}: {key!r} must be a {getattr(kind, '__name__', 'number')}, got {meta[key]!r}")
    if meta.get("algo", "ppo") not in ALGORITHMS:
        raise ValueError(f"{file}: 'algo' {meta['algo']!r} is not one of {list(ALGORITHMS)}")
    if meta.get("face", "per-ramp") != "per-ramp":
        raise ValueError(f"{file}: 'face' {meta['face']!r}: the only face a model folder names is 'per-ramp'")
    return meta


def load_trained(path: str | Path) -> tuple[Any, Callable[[np.ndarray], np.ndarray], dict[str, Any]]:
    """(model, observation normaliser, agent-side env options) of a model folder: ``model.zip``
    (required), ``vecnormalize.pkl`` (observation statistics; without it observations go in as the
    env gives them) and ``meta.json`` (:func:`read_meta`)."""
    path = Path(path)
    if not (path / "model.zip").is_file():
        raise ValueError(f"{path} is not a model folder: model.zip is missing")
    meta = read_meta(path)
    model = algorithm_class(meta.get("algo", "ppo")).load(path / "model.zip", device="cpu")
    normalize: Callable[[np.ndarray], np.ndarray] = lambda obs: obs  # noqa: E731
    if (path / "vecnormalize.pkl").is_file():
        with open(path / "vecnormalize.pkl", "rb") as fh:
            normalize = pickle.load(fh).normalize_obs  # the VecNormalize statistics (SB3 pickles them without the venv)
    options = dict(meta["env_options"])
    # training-only: the reward; and the traffic (scenario, plant, demand scale, sensors: every option
    # but the agent-side ones), which is the evaluation's choice
    for key in ("reward_baseline", "congestion_penalty", "storage_penalty"):
        options.pop(key, None)
    return model, normalize, {k: v for k, v in options.items() if k in AGENT_OPTIONS}
