"""This project's own agents as registered policies (:func:`agents.registry.register`), each run
from its shipped model under :data:`MODELS_DIR`: ``ppo`` (one model per task, the references' warm
start), ``ppo-shared`` (one model at every ramp of any task: :mod:`agents.shared_policy`),
``recurrent-ppo`` (per task, an LSTM policy), ``ppo-residual`` (per task, a correction to a
classical controller: :mod:`agents.residual`), ``es-residual`` (per task, a linear correction
searched by CMA-ES: :mod:`agents.es_residual`) and ``es-shared`` (one linear correction at every
ramp of any task: :mod:`agents.es_shared`), in that order in every list of names. The harness imports this module at
its first look-up of a name (:data:`agents.registry.OWN_AGENTS`); the models' code loads only when
a policy is built."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from agents.registry import AgentKind, ModelActor, model_policy, register
from agents.rollout import ActorBuild, Policy

MODELS_DIR = Path(__file__).resolve().parent / "models"
#: The folder under :data:`MODELS_DIR` of a task's shipped models where it is not the task's name.
MODEL_FOLDERS = {"nominal-metanet": "metanet-nominal"}
#: The shared per-ramp model's folder: one for every task.
SHARED_FOLDER = MODELS_DIR / "shared"
#: The shared per-ramp linear correction's folder (``head.json``): one for every task.
SHARED_ES_FOLDER = MODELS_DIR / "shared-es"


def scenario_key(scenario: str) -> str:
    """The name a scenario's shipped models go by: a scenario file's stem, or the built-in scenario's name."""
    return Path(str(scenario)).stem if str(scenario).endswith(".toml") else str(scenario)


def per_task(name: str, suffix: str, warm_start: bool = False, model_actor: ModelActor | None = None) -> AgentKind:
    """The agent ``name`` with one shipped model per task (or built-in scenario), in
    ``MODELS_DIR/<task folder><suffix>``; it does not run where none ships."""

    def folder(key: str) -> Path:
        return MODELS_DIR / (MODEL_FOLDERS.get(key, key) + suffix)

    def run_folder(scenario: str, task: str | None) -> Path:
        return folder(task if task is not None else scenario_key(scenario))

    def unavailable(scenario: str, task: str | None) -> str | None:
        path = run_folder(scenario, task)
        if (path / "model.zip").is_file():
            return None
        what = f"task {task!r}" if task is not None else f"scenario {scenario!r}"
        return (f"no shipped {name} model for {what} (looked in {path}); "
                f"shipped: {sorted(p.name for p in MODELS_DIR.glob('*') if p.is_dir())}")

    def policy(scenario: str, task: str | None) -> Policy:
        why = unavailable(scenario, task)
        if why is not None:
            raise ValueError(why)
        return model_policy(run_folder(scenario, task), name)

    return AgentKind(name, policy, unavailable, folder, model_actor, warm_start)


def residual_actor(model: Any, normalize: Callable[[np.ndarray], np.ndarray], meta: dict[str, Any]) -> ActorBuild | None:
    """The actor of a residual model (``residual`` in its ``meta.json``: :class:`agents.residual.ResidualSpec`), or None."""
    if "residual" not in meta:
        return None
    from agents.residual import ResidualActor, ResidualSpec

    spec = ResidualSpec(**meta["residual"])
    return lambda venv, seeds: ResidualActor(model, normalize, venv, spec)


def shared_actor(model: Any, normalize: Callable[[np.ndarray], np.ndarray], meta: dict[str, Any]) -> ActorBuild | None:
    """The actor of a shared per-ramp model (``face: per-ramp`` in its ``meta.json``), or None."""
    if meta.get("face") != "per-ramp":
        return None
    from agents.shared_policy import SharedActor, face_of

    return lambda venv, seeds: SharedActor(model, normalize, venv, face_of(meta))


def shared_unavailable(scenario: str, task: str | None) -> str | None:
    """Why the shared model does not run on ``task`` (:func:`agents.shared_policy.mismatch`), or None (no
    task, or no shipped model to ask)."""
    if task is None or not (SHARED_FOLDER / "model.zip").is_file():
        return None
    from agents.shared_policy import mismatch

    why = mismatch(SHARED_FOLDER, task)
    return None if why is None else f"ppo-shared does not run on {why}"


def shared_es_policy(scenario: str, task: str | None) -> Policy:
    """``es-shared``'s policy (:func:`agents.es_shared.shared_es_policy`); ValueError where none ships."""
    why = shared_es_unavailable(scenario, task)
    if why is not None:
        raise ValueError(why)
    from agents.es_shared import shared_es_policy as policy

    return policy(SHARED_ES_FOLDER)


def shared_es_unavailable(scenario: str, task: str | None) -> str | None:
    """Why ``es-shared`` does not run on ``task`` (none ships, or :func:`agents.es_shared.mismatch`), or None."""
    head = SHARED_ES_FOLDER / "head.json"
    if not head.is_file():
        return f"no shipped es-shared head (looked for {head})"
    if task is None:
        return None
    import json

    from agents.es_shared import mismatch
    from agents.shared_policy import face_of

    data = json.loads(head.read_text())
    why = mismatch(task, len(data["mean"]), scope=face_of(data)["observation_scope"])
    return None if why is None else f"es-shared does not run on {why}"


register(per_task("ppo", "", warm_start=True))
register(AgentKind("ppo-shared", lambda scenario, task: model_policy(SHARED_FOLDER, "ppo-shared"), shared_unavailable,
                   lambda task: SHARED_FOLDER, shared_actor))
register(per_task("recurrent-ppo", "-recurrent"))
register(per_task("ppo-residual", "-residual", model_actor=residual_actor))
register(per_task("es-residual", "-es", model_actor=residual_actor))
register(AgentKind("es-shared", shared_es_policy, shared_es_unavailable, lambda task: SHARED_ES_FOLDER))
