"""``es-shared``: one linear correction for every on-ramp of every motorway, searched by CMA-ES on
common random numbers over several suite tasks at once (issue 36's shared per-ramp policy; the
search of :mod:`agents.es_residual`, the per-ramp view of :mod:`agents.shared_policy`).

Each cycle the base controller (``hero-tuned``: the field's coordinated rule, its parameters
those the protocol tuned for the task) proposes its greens g_b (s); at each ramp the agent reads
that ramp's local view (the PettingZoo face's ``local`` scope over the last 4 cycles: the
occupancies upstream of, at and downstream of its merge, its queue and green, the time of day) with
its own g_b appended, standardised by statistics pooled over the training tasks' ramps, and
corrects the green by ``max_correction_s`` x clip(w . z + b, -1, 1), with the same (w, b) at every
ramp. At w = 0, b = 0 it is its base, bit for bit. A motorway whose local view has the same entries
(``corridor``'s 10 ramps) runs it as it is: zero-shot for the correction, on the base the protocol
tuned there.

The search (:func:`search`): every candidate runs on the same fresh training days of each training
task; its fitness is its mean TTS per task in % of the base's on the statistics' days, averaged
over the tasks. The validation score is the mean over the tasks of the search mean's TTS on
validation cases in % of the base's on the same cases; the best validated (generation 0, the base,
included) is the result.

The result is a folder (:func:`write_folder`): ``head.json`` (w, b and the statistics, plain
numbers: the actor is numpy, the same code in the search and in every later run) and
``meta.json``; :func:`shared_es_policy` runs it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from agents import files
from agents.es_residual import CLIP_Z, ENV_OPTIONS, EPSILON, EsConfig, Evaluator, cma_search
from agents.residual import ResidualCore, ResidualSpec
from agents.rollout import Policy, RunSpec, run_policy
from agents.shared_policy import FACE, SCOPES, face_of, local_columns
from baselines import ControllerContext
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: The training tasks: those of the shared per-ramp PPO (``ppo-shared``), the paper's motorway on both plants.
SHARED_TASKS = ("nominal", "heavy", "light", "incident", "lane-drop", "nominal-metanet")


@dataclass(frozen=True)
class SharedEsConfig(EsConfig):
    """:class:`~agents.es_residual.EsConfig` over several ``tasks``: ``cases`` and ``stats_days``
    are per task (every task runs the same day numbers)."""

    tasks: tuple[str, ...] = SHARED_TASKS
    cases: int = 16
    stats_days: int = 8
    scope: str = "local"  # the face's observation_scope: "local", or "neighbours" (the nearest ramps' queues and greens too)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.scope not in SCOPES:
            raise ValueError(f"scope: unknown value {self.scope!r}; valid: {list(SCOPES)}")
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks must be distinct suite tasks, at least one, got {self.tasks!r}")
        widths = {}
        for task in self.tasks:
            why = mismatch(task, None, scope=self.scope)
            if why is not None:
                raise ValueError(f"tasks: {why}")
            widths[task] = view_width(task, self.scope)
        if len(set(widths.values())) > 1:
            raise ValueError(f"tasks: their ramps' views differ in size ({widths}): one head cannot act on all")


def _env(task: str, n: int = 1) -> RampMeteringVectorEnv:
    return RampMeteringVectorEnv(n, **RunSpec.of_task(task, **ENV_OPTIONS).options)


def ramp_columns(venv: RampMeteringVectorEnv, scope: str = "local") -> np.ndarray:
    """(ramps, entries): each ramp's view in the residual agent's observation (the env's, then the
    proposed greens): the face's view of ``scope``, then the ramp's own proposed green."""
    cols = local_columns(venv, {**FACE, "observation_scope": scope})
    width = venv.single_observation_space.shape[0]
    return np.concatenate([cols, width + np.arange(cols.shape[0])[:, None]], axis=1)


def view_width(task: str, scope: str = "local") -> int:
    """Entries of one ramp's view of ``scope`` on suite ``task``."""
    return ramp_columns(_env(task), scope).shape[1]


def mismatch(task: str | None, width: int | None, scenario: str | None = None, scope: str = "local") -> str | None:
    """Why a head over ``width`` entries (None: any) of views of ``scope`` cannot act on suite ``task``
    (speed limits, or a view of another size), or None."""
    try:
        venv = _env(task) if task is not None else RampMeteringVectorEnv(1, scenario=scenario, **ENV_OPTIONS)
        ResidualCore(ResidualSpec(), ControllerContext.from_env(venv), 1)
        cols = ramp_columns(venv, scope)
    except ValueError as err:
        return f"task {task!r}: {err}"
    if width is not None and cols.shape[1] != width:
        return f"task {task!r}: a ramp's view has {cols.shape[1]} entries here, the head's {width}"
    return None


class SharedHeads:
    """Candidate k's shared correction (w_k: entries, b_k) at every ramp of its block of ``block``
    consecutive episodes of a vector env; ``seen``: every ramp's view, where ``record``."""

    setpoint = None

    def __init__(self, venv: RampMeteringVectorEnv, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray,
                 w: np.ndarray, b: np.ndarray, block: int, record: bool = False, scope: str = "local"):
        self.core = ResidualCore(spec, ControllerContext.from_env(venv), venv.num_envs)
        self.columns = ramp_columns(venv, scope)
        if self.columns.shape[1] != mean.shape[0]:
            raise ValueError(f"a ramp's view has {self.columns.shape[1]} entries on this env, the head's {mean.shape[0]}")
        self.mean, self.scale = mean, scale
        rows = np.repeat(np.arange(w.shape[0]), block)
        self.w, self.b = w[rows], b[rows]
        self.seen: list[np.ndarray] | None = [] if record else None

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        self.core.propose(info)
        view = self.core.observation(obs).astype(float)[:, self.columns]  # (episodes, ramps, entries)
        if self.seen is not None:
            self.seen.append(view.reshape(-1, view.shape[-1]))
        z = np.clip((view - self.mean) / self.scale, -CLIP_Z, CLIP_Z)
        a = np.einsum("nrd,nd->nr", z, self.w) + self.b[:, None]
        return self.core.actions(np.clip(a, -1.0, 1.0))


def run_heads(task: str, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, heads: np.ndarray,
              days: Sequence[int], draws: Sequence[int], record: bool = False, scope: str = "local"
              ) -> tuple[np.ndarray, SharedHeads]:
    """TTS (veh·h) of each candidate of ``heads`` (candidates, entries + 1: w then b, over views of
    ``scope``) on every case (days[i], draws[i]) of ``task``: (candidates, cases), in one vector env; and the actor."""
    heads = np.asarray(heads, dtype=float)
    actors: list[SharedHeads] = []

    def build(venv, seeds):
        actors.append(SharedHeads(venv, spec, mean, scale, heads[:, :-1], heads[:, -1], len(days), record, scope))
        return actors[0]

    k = heads.shape[0]
    records, _ = run_policy(Policy("es-shared-candidates", dict(ENV_OPTIONS), build),
                            RunSpec.of_task(task, **ENV_OPTIONS), list(days) * k, draws=list(draws) * k)
    return np.array([r["tts"] for r in records], dtype=float).reshape(k, len(days)), actors[0]


def candidate_tts(task: str, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, scope: str, heads: np.ndarray,
                  days: Sequence[int], draws: Sequence[int]) -> np.ndarray:
    """:func:`run_heads`'s TTS alone (a job for a worker process)."""
    return run_heads(task, spec, mean, scale, heads, days, draws, scope=scope)[0]


def observation_statistics(cfg: SharedEsConfig) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Mean and scale (sqrt(var + epsilon); 1 for an entry constant there) of a ramp's view under
    the base on the statistics' training days, pooled over the tasks' ramps and weighted by task
    alike; and each task's mean TTS there (veh·h), the fitness's unit."""
    width = view_width(cfg.tasks[0], cfg.scope)
    days = cfg.training_days(0)
    zero = np.zeros((1, width + 1))
    means, second, base_tts = [], [], {}
    for task in cfg.tasks:
        tts, actor = run_heads(task, cfg.spec, np.zeros(width), np.ones(width), zero, days, [0] * len(days), record=True,
                               scope=cfg.scope)
        seen = np.concatenate(actor.seen)
        means.append(seen.mean(axis=0))
        second.append((seen ** 2).mean(axis=0))
        base_tts[task] = float(tts.mean())
    mean = np.mean(means, axis=0)
    var = np.maximum(np.mean(second, axis=0) - mean ** 2, 0.0)
    return mean, np.where(var > EPSILON, np.sqrt(var + EPSILON), 1.0), base_tts


def search(cfg: SharedEsConfig, out: str | Path, command: str | None = None, progress=print, workers: int = 1) -> Path:
    """Run the search of ``cfg`` and write its folder into ``out`` (refused where ``out`` holds one;
    ``workers``: processes that run the candidates, the same result for any number): ``head.json``,
    ``meta.json`` (the config, the selected generation, every validation's TTS per task, the
    episodes and env steps, wall time) and ``search.json`` (per generation the population's fitness
    and pycma's step size)."""
    out = Path(out)
    if (out / "meta.json").is_file():
        raise ValueError(f"{out} holds a search already (its meta.json): give another --out")
    t0 = time.perf_counter()
    mean, scale, base_tts = observation_statistics(cfg)
    evaluate = Evaluator(candidate_tts, workers)
    try:
        width = mean.shape[0]
        vdays = [d for d in cfg.validation_days for _ in cfg.validation_draws]
        vdraws = [k for _ in cfg.validation_days for k in cfg.validation_draws]
        base_validation: dict[str, float] = {}

        def fitness(x: np.ndarray, generation: int) -> np.ndarray:
            days = cfg.training_days(generation)
            return np.mean([100.0 * evaluate((t, cfg.spec, mean, scale, cfg.scope), x, days, [0] * len(days)).mean(axis=1)
                            / base_tts[t] for t in cfg.tasks], axis=0)

        def validate(x: np.ndarray) -> tuple[float, dict[str, Any], str]:
            tts = {t: float(evaluate((t, cfg.spec, mean, scale, cfg.scope), x[None], vdays, vdraws).mean()) for t in cfg.tasks}
            if not base_validation:  # generation 0: the base itself
                base_validation.update(tts)
            vs = float(np.mean([100.0 * (tts[t] / base_validation[t] - 1.0) for t in cfg.tasks]))
            return vs, {"tts_vehh": {t: round(v, 3) for t, v in tts.items()}, "vs_base_pct": round(vs, 4)}, \
                f"{vs:+.3f} % of the base's TTS"

        found = cma_search(cfg, width + 1, fitness, validate, "es-shared", progress, t0)
    finally:
        evaluate.close()
    wall = time.perf_counter() - t0
    per_task = cfg.stats_days + cfg.generations * cfg.cases * found.popsize + len(found.validations) * len(vdays)
    episodes = int(per_task * len(cfg.tasks))
    meta = {"face": "per-ramp", "observation_scope": cfg.scope, "tasks": list(cfg.tasks),
            "env_options": dict(ENV_OPTIONS), "residual": dataclasses.asdict(cfg.spec),
            "es": {**dataclasses.asdict(cfg), "dimension": width + 1, "popsize": found.popsize},
            "base_tts_vehh": {t: round(v, 3) for t, v in base_tts.items()},
            "selected": {"model": "best on validation", "generation": found.generation,
                         "validation_vs_base_pct": round(found.score, 4)},
            "validations": found.validations, "validation_cases": {"days": list(cfg.validation_days),
                                                                   "draws": list(cfg.validation_draws)},
            "episodes": episodes, "timesteps": episodes * _env(cfg.tasks[0]).task.horizon,
            "wall_time_s": round(wall, 1), "workers": workers, "command": command, "complete": True}
    write_folder(out, cfg.spec, mean, scale, found.x, meta, cfg.scope)
    files.write_json(out / "search.json", found.history)
    return out


def write_folder(out: Path, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, head: np.ndarray,
                 meta: dict[str, Any], scope: str = "local") -> None:
    """The folder of the shared correction ``head`` (entries + 1: w then b) over views of ``scope``:
    ``head.json`` and ``meta.json``."""
    out.mkdir(parents=True, exist_ok=True)
    files.write_json(out / "head.json", {"residual": dataclasses.asdict(spec), "observation_scope": scope, "w": [float(v) for v in head[:-1]],
                                         "b": float(head[-1]), "mean": [float(v) for v in mean],
                                         "scale": [float(v) for v in scale]})
    files.write_json(out / "meta.json", meta)


def shared_es_policy(folder: str | Path, name: str = "es-shared") -> Policy:
    """The policy of the folder written by :func:`search`: its head at every ramp of any env whose ramps' views fit."""
    import json

    head = json.loads((Path(folder) / "head.json").read_text())
    spec = ResidualSpec(**head["residual"])
    mean, scale = np.array(head["mean"], dtype=float), np.array(head["scale"], dtype=float)
    w, b = np.array([head["w"]], dtype=float), np.array([head["b"]], dtype=float)
    scope = face_of(head)["observation_scope"]  # local for heads from before it was kept

    def check(venv: RampMeteringVectorEnv) -> str | None:
        width = ramp_columns(venv, scope).shape[1]
        return None if width == mean.shape[0] else f"a ramp's view has {width} entries here, the head's {mean.shape[0]}"

    return Policy(name, dict(ENV_OPTIONS), lambda venv, seeds: SharedHeads(venv, spec, mean, scale, w, b, venv.num_envs,
                                                                               scope=scope),
                  check=check)
