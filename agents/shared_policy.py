"""One policy for every on-ramp (parameter sharing), trained through the PettingZoo face on several
suite tasks at once, and its actor on the harness's vector env.

Each agent of :class:`ramp_env.envs.parallel_env.RampMeteringParallelEnv` (``observation_scope="local"``:
its ramp, the segments around its merge, the time of day) is one row of :class:`agents.per_ramp_vec_env.PerRampVecEnv`, an
SB3 ``VecEnv``; one PPO network acts at every row, on any motorway whose local view has the same
entries (the paper's, ``corridor``). :func:`train_shared` trains it with the shipped ``setpoint``
preset on the tasks' training days and selects the checkpoint on their validation days;
:class:`SharedActor` runs the saved model on :class:`ramp_env.envs.vector_env.RampMeteringVectorEnv`,
cutting each agent's local view out of the env's observation by the entries' names.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

import numpy as np

from agents import seeds as seed_ranges
from agents.model_folder import load_trained
from agents.training import check_run, evaluation_options, fit, preset_settings
from ramp_env.task.actions import OccupancySetpoint
from ramp_env.suite import get_task

if TYPE_CHECKING:  # PettingZoo (the marl extra) and SB3 (the rl extra) load where they are used, not with this module
    from agents.per_ramp_vec_env import PerRampVecEnv

#: The face's views a shared per-ramp policy may read (its ``observation_scope``; ``global`` differs in
#: size from one motorway to another, so no shared policy reads it).
SCOPES = ("local", "neighbours")
#: The face's settings of the shared policy (``observation_scope``: one of :data:`SCOPES`,
#: kept in ``meta.json``; models from before it was kept are ``local``).
FACE = {"observation_scope": "local", "reward": "shared"}


def face_of(meta: dict[str, Any]) -> dict[str, Any]:
    """The face settings a shared model in a folder with ``meta`` (its ``meta.json``) was trained on."""
    return {**FACE, "observation_scope": meta.get("observation_scope", FACE["observation_scope"])}


def task_envs(tasks: Sequence[str], copies: int, env_options: dict[str, Any],
              days: Callable[[int, int], Callable[[], Iterator[int]]], face: dict[str, Any] = FACE) -> PerRampVecEnv:
    """``copies`` PettingZoo envs per task (the task's options, ``env_options`` on top, ``face``);
    ``days(k, j)``: the day stream of copy j of the k-th task."""
    from agents.per_ramp_vec_env import PerRampVecEnv
    from ramp_env.envs.parallel_env import RampMeteringParallelEnv

    envs, streams, names = [], [], []
    for k, name in enumerate(tasks):
        options = get_task(name).env_options(**env_options)
        for j in range(copies):
            envs.append(RampMeteringParallelEnv(**options, **face))
            streams.append(days(k, j))
            names.append(name)
    return PerRampVecEnv(envs, streams, names)


def train_shared(tasks: Sequence[str], timesteps: int, out_dir: str | Path, copies: int = 16, seed: int = 0,
                 preset: str = "setpoint", eval_days_per_task: int = 5, eval_every_steps: int = 250_000,
                 progress_bar: bool = True, select: str = "best", command: str | None = None,
                 scope: str = "local") -> Path:
    """PPO on every ramp of ``copies`` envs per task (timesteps count agent-cycles), each agent seeing
    the face's ``scope`` (``local`` or ``neighbours``); validation on the first
    ``eval_days_per_task`` validation days of each task; returns the model folder
    (:func:`agents.training.fit`; ``meta.json`` has ``face: per-ramp``, the tasks and the scope)."""
    if scope not in SCOPES:
        raise ValueError(f"scope: unknown value {scope!r}; valid: {list(SCOPES)}")
    face = {**FACE, "observation_scope": scope}
    n_envs, ppo_kwargs, options = preset_settings(preset)
    check_run(timesteps, select)
    start = seed_ranges.TRAIN.start + seed * 10_000_000
    n_streams = len(tasks) * copies

    def training_days(k: int, j: int) -> Callable[[], Iterator[int]]:
        return lambda: itertools.count(start + k * copies + j, n_streams)  # every episode a new day

    def validation_days(k: int, j: int) -> Callable[[], Iterator[int]]:
        return lambda: itertools.repeat(seed_ranges.VALIDATION[j])

    venv = task_envs(tasks, copies, options, training_days, face)
    eval_env = task_envs(tasks, eval_days_per_task, evaluation_options(options), validation_days, face)
    meta = {"face": "per-ramp", "observation_scope": scope, "tasks": list(tasks), "env_options": options, "preset": preset, "seed": seed,
            "copies_per_task": copies, "n_envs": venv.num_envs, "train_seeds": f"{start}.. (interleaved over tasks)",
            "validation_seeds": list(seed_ranges.VALIDATION[:eval_days_per_task]), "command": command}
    return fit(venv, eval_env, eval_env.num_envs, ppo_kwargs, out_dir, meta, timesteps=timesteps, seed=seed,
               eval_every_steps=eval_every_steps, progress_bar=progress_bar, select=select,
               reward_scale=options.get("reward_scale", 0.1))


def mismatch(path: str | Path, task: str) -> str | None:
    """Why the shared model in ``path`` cannot act on ``task`` (its face refuses the task, or the
    task's local view has other entries than the model's), or None."""
    import json

    from ramp_env.envs.parallel_env import RampMeteringParallelEnv

    model, _, options = load_trained(path)
    try:
        face = RampMeteringParallelEnv(**get_task(task).env_options(**options),
                                       **face_of(json.loads((Path(path) / "meta.json").read_text())))
    except ValueError as err:
        return f"task {task!r}: {err}"
    agent = face.possible_agents[0]
    if face.observation_space(agent).shape != model.observation_space.shape:
        return (f"task {task!r}: its local view has {face.observation_space(agent).shape[0]} entries "
                f"({', '.join(dict.fromkeys(n.split(' ')[0] for n in face.observation_layout(agent)))}), "
                f"the model's {model.observation_space.shape[0]}")
    return None


def local_columns(venv, face: dict[str, Any] = FACE) -> np.ndarray:
    """(ramps, entries): where each agent's view of the PettingZoo face with settings ``face`` lies
    in the observation of the :class:`RampMeteringVectorEnv` ``venv`` (found by the entries' names)."""
    from ramp_env.envs.parallel_env import RampMeteringParallelEnv

    view = RampMeteringParallelEnv(dataclasses.asdict(venv.config), **face)
    index = {name: i for i, name in enumerate(venv.task.observation_layout())}
    return np.array([[index[n] for n in view.observation_layout(a)] for a in view.possible_agents])


class SharedActor:
    """A shared per-ramp model acting at every ramp of a :class:`RampMeteringVectorEnv`: each
    agent's view (the entries of the PettingZoo face with settings ``face``, found by name in the env's observation),
    normalised, one batch of all (episode, ramp) rows, deterministic."""

    setpoint = None

    def __init__(self, model, normalize: Callable[[np.ndarray], np.ndarray], venv, face: dict[str, Any] = FACE):
        from agents.inference import predict_rows  # torch loads with a model, not with this module

        self.columns = local_columns(venv, face)
        self.model, self.normalize, self.predict = model, normalize, predict_rows
        action_type = venv.task.action_type
        self.to_setpoint = action_type.setpoint_pct if isinstance(action_type, OccupancySetpoint) else None
        self.chosen_setpoint: np.ndarray | None = None

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        n, n_ramps = obs.shape[0], self.columns.shape[0]
        local = obs[:, self.columns].reshape(n * n_ramps, -1)  # rows (episode, ramp)
        action = self.predict(self.model, self.normalize(local))[0].reshape(n, n_ramps)
        if self.to_setpoint is not None:
            self.chosen_setpoint = self.to_setpoint(action)
        return action
