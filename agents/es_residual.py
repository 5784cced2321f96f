"""``es-residual``: a linear correction to a classical controller's greens, searched by CMA-ES on
common random numbers (issue 36's low-variance route; direct policy search of a linear policy as in
ARS, Mania, Guy & Recht 2018, arXiv:1803.07055, with pycma's CMA-ES, Hansen 2016, arXiv:1604.00772).

The policy is the residual agent's (:mod:`agents.residual`, the same arithmetic): each cycle the
base controller proposes its greens g_b (s), the agent reads the env's observation with g_b
appended, standardised z (by the base controller's own statistics on training days, clipped to
±10 as SB3's ``VecNormalize`` does), and corrects each ramp's green by
``max_correction_s`` x clip(W z + b, -1, 1). At W = 0, b = 0 it is its base, bit for bit.

The search (:func:`search`): CMA-ES from W = b = 0. In each generation every candidate runs on the
same fresh training (day, draw) cases, so a difference between two candidates is theirs, not the
luck's (common random numbers: PPO's advantage estimates carry the luck, and on a sharp optimum
that noise costs more than its gradient finds, docs/agents.md). The fitness is the mean TTS (veh·h).
Every ``validate_every`` generations the search's mean is run on validation cases; the best of
those (generation 0, the base, included) is the result: model selection on validation days.

The result is a model folder like a trained residual PPO's (:func:`write_folder`): an SB3 PPO
model with no hidden layer whose action head is (W, b), ``vecnormalize.pkl`` with the statistics and
``meta.json`` with ``residual`` and ``es``; it loads, runs, scores and submits as ``ppo-residual``'s do.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from agents import files, seeds as seed_ranges
from agents.residual import BASE_ACTION, ResidualCore, ResidualSpec
from agents.rollout import Policy, RunSpec, run_policy
from baselines import ControllerContext
from baselines.pycma_batch import normals

#: The agent-side env options of the search and of its model folder: the residual PPO's observation
#: (the default one over the last 4 cycles) and the greens as the env action.
ENV_OPTIONS: dict[str, Any] = {"observation": "default", "history_cycles": 4, "action": BASE_ACTION}
#: The standardised observation's clip, as SB3's ``VecNormalize`` (``clip_obs``) and its epsilon.
CLIP_Z, EPSILON = 10.0, 1e-8


@dataclass(frozen=True)
class EsConfig:
    """The search: ``generations`` of CMA-ES (``popsize`` candidates; None: pycma's 4 + 3 ln n),
    ``cases`` fresh training (day, draw 0) cases per generation shared by all its candidates,
    initial step ``sigma0`` (in W's units: a correction of about sigma0 x sqrt(entries) of
    ``max_correction_s``), the statistics from the base on ``stats_days`` training days, the
    search's mean validated every ``validate_every`` generations on ``validation_days`` x
    ``validation_draws``; ``seed``: the training days' stream and the search's draws."""

    base: str = "hero-tuned"
    max_correction_s: float = 7.0
    generations: int = 150
    popsize: int | None = None
    cases: int = 64
    sigma0: float = 0.01
    stats_days: int = 32
    validate_every: int = 10
    validation_days: tuple[int, ...] = tuple(range(100, 140))
    validation_draws: tuple[int, ...] = (1, 2, 3, 4)
    seed: int = 0

    def __post_init__(self) -> None:
        ResidualSpec(self.base, self.max_correction_s)  # checks both
        for name in ("generations", "cases", "stats_days", "validate_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if self.popsize is not None and (not isinstance(self.popsize, int) or self.popsize < 2):
            raise ValueError(f"popsize must be an int >= 2 or None (pycma's default), got {self.popsize!r}")
        if not (isinstance(self.sigma0, (int, float)) and 0.0 < self.sigma0 <= 1.0):
            raise ValueError(f"sigma0 must be in (0, 1], got {self.sigma0!r}")
        bad = [d for d in self.validation_days if d not in seed_ranges.VALIDATION]
        if bad or not self.validation_days:
            raise ValueError(f"validation_days must be validation days ({seed_ranges.VALIDATION.start}-"
                             f"{seed_ranges.VALIDATION.stop - 1}), got {bad or 'none'}")
        if not self.validation_draws or any(d < 0 for d in self.validation_draws):
            raise ValueError(f"validation_draws must be ints >= 0, got {self.validation_draws!r}")

    @property
    def spec(self) -> ResidualSpec:
        return ResidualSpec(self.base, self.max_correction_s)

    def training_days(self, generation: int) -> list[int]:
        """The training days of ``generation`` (0: the statistics' days): disjoint across generations and seeds."""
        start = seed_ranges.TRAIN.start + 500_000_000 + self.seed * 10_000_000 + generation * 1_000
        return list(range(start, start + (self.stats_days if generation == 0 else self.cases)))


class LinearHeads:
    """Candidate k's linear correction (W_k: ramps x entries, b_k: ramps) on its block of ``block``
    consecutive episodes of a vector env, with the residual agent's base and observation."""

    setpoint = None

    def __init__(self, venv, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, w: np.ndarray, b: np.ndarray,
                 block: int, record: bool = False):
        self.core = ResidualCore(spec, ControllerContext.from_env(venv), venv.num_envs)
        self.mean, self.scale, self.w, self.b = mean, scale, w, b
        self.rows = np.repeat(np.arange(w.shape[0]), block)
        self.seen: list[np.ndarray] | None = [] if record else None

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        self.core.propose(info)
        x = self.core.observation(obs).astype(float)
        if self.seen is not None:
            self.seen.append(x)
        z = np.clip((x - self.mean) / self.scale, -CLIP_Z, CLIP_Z)
        a = np.einsum("nd,nrd->nr", z, self.w[self.rows]) + self.b[self.rows]
        return self.core.actions(np.clip(a, -1.0, 1.0))


def shape(task: str) -> tuple[int, int]:
    """(ramps, entries of the residual agent's observation) on suite ``task``."""
    env = _env(task)
    return env.task.n_ramps, env.single_observation_space.shape[0] + env.task.n_ramps


def _env(task: str):
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    return RampMeteringVectorEnv(1, **RunSpec.of_task(task, **ENV_OPTIONS).options)


def run_heads(task: str, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, heads: np.ndarray,
              days: Sequence[int], draws: Sequence[int], record: bool = False) -> tuple[np.ndarray, LinearHeads]:
    """TTS (veh·h) of each candidate of ``heads`` (candidates, ramps, entries + 1: W then b) on every
    case (days[i], draws[i]): (candidates, cases), all in one vector env; and the actor (its
    ``seen`` observations where ``record``)."""
    heads = np.asarray(heads, dtype=float)
    actors: list[LinearHeads] = []

    def build(venv, seeds):
        actors.append(LinearHeads(venv, spec, mean, scale, heads[:, :, :-1], heads[:, :, -1], len(days), record))
        return actors[0]

    k = heads.shape[0]
    records, _ = run_policy(Policy("es-candidates", dict(ENV_OPTIONS), build), RunSpec.of_task(task, **ENV_OPTIONS),
                            list(days) * k, draws=list(draws) * k)
    return np.array([r["tts"] for r in records], dtype=float).reshape(k, len(days)), actors[0]


def candidate_tts(task: str, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, heads: np.ndarray,
                  days: Sequence[int], draws: Sequence[int]) -> np.ndarray:
    """:func:`run_heads`'s TTS alone (a job for a worker process)."""
    return run_heads(task, spec, mean, scale, heads, days, draws)[0]


class Evaluator:
    """Candidates' TTS (veh·h) on cases by ``job(*args, heads, days, draws)`` (a module-level function
    returning (candidates, cases), such as :func:`candidate_tts`), here or split over ``workers``
    processes: by candidates, or by cases for fewer candidates than workers. The same bits either
    way: a candidate's episodes do not depend on what runs beside them (tested)."""

    def __init__(self, job: Callable[..., np.ndarray], workers: int = 1):
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.job, self.workers = job, workers
        self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) if workers > 1 else None

    def __call__(self, args: tuple, heads: np.ndarray, days: Sequence[int], draws: Sequence[int]) -> np.ndarray:
        if self.pool is None:
            return self.job(*args, heads, days, draws)
        if heads.shape[0] >= self.workers:
            parts = np.array_split(heads, self.workers)
            jobs = [self.pool.submit(self.job, *args, part, days, draws) for part in parts]
            return np.concatenate([j.result() for j in jobs], axis=0)
        cuts = np.array_split(np.arange(len(days)), self.workers)
        jobs = [self.pool.submit(self.job, *args, heads, [days[i] for i in c], [draws[i] for i in c])
                for c in cuts if c.size]
        return np.concatenate([j.result() for j in jobs], axis=1)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


@dataclass
class SearchResult:
    """What :func:`cma_search` found: the best validated point ``x`` (its ``score`` and ``generation``;
    generation 0 is the start), every validation's record, per generation the population's fitness
    and pycma's step size, and the population size."""

    x: np.ndarray
    score: float
    generation: int
    validations: list[dict[str, Any]]
    history: list[dict[str, Any]]
    popsize: int


def cma_search(cfg: EsConfig, dim: int, fitness: Callable[[np.ndarray, int], np.ndarray],
               validate: Callable[[np.ndarray], tuple[float, dict[str, Any], str]], label: str, progress,
               t0: float) -> SearchResult:
    """CMA-ES from 0 in ``dim`` dimensions (``cfg``'s generations, popsize, sigma0, seed):
    ``fitness(candidates, generation)`` (lower is better, one per row), ``validate(x)`` -> (score,
    record, text) of the search's mean every ``validate_every`` generations and at 0 and the end;
    the lowest validated score wins."""
    import cma

    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(0xE5,)))
    opts = {"verbose": -9, "verb_log": 0, "verb_disp": 0, "seed": np.nan, "randn": normals(rng),
            **({"popsize": cfg.popsize} if cfg.popsize is not None else {})}
    es = cma.CMAEvolutionStrategy(np.zeros(dim), cfg.sigma0, opts)
    history: list[dict[str, Any]] = []
    validations: list[dict[str, Any]] = []
    best = (np.inf, 0, np.zeros(dim))

    def check(generation: int, x: np.ndarray) -> None:
        nonlocal best
        score, record, text = validate(x)
        validations.append({"generation": generation, **record})
        if score < best[0]:
            best = (score, generation, x.copy())
        progress(f"{label}: generation {generation}: validation {text} (best at {best[1]}), "
                 f"sigma {es.sigma:.4f}, {time.perf_counter() - t0:.0f} s")

    check(0, np.zeros(dim))
    for g in range(1, cfg.generations + 1):
        x = np.array(es.ask())
        f = fitness(x, g)
        es.tell(list(x), f.tolist())
        history.append({"generation": g, "tts_min": round(float(f.min()), 3), "tts_median": round(float(np.median(f)), 3),
                        "sigma": float(es.sigma)})
        if g % cfg.validate_every == 0 or g == cfg.generations:
            check(g, np.asarray(es.mean, dtype=float))
    return SearchResult(best[2], float(best[0]), best[1], validations, history, int(es.popsize))


def observation_statistics(task: str, cfg: EsConfig) -> tuple[np.ndarray, np.ndarray]:
    """Mean and scale (sqrt(var + epsilon); 1 for an entry constant there) of the residual agent's
    observation under the base controller on the statistics' training days."""
    n_ramps, width = shape(task)
    days = cfg.training_days(0)
    _, actor = run_heads(task, cfg.spec, np.zeros(width), np.ones(width), np.zeros((1, n_ramps, width + 1)), days,
                         [0] * len(days), record=True)
    seen = np.concatenate(actor.seen)
    var = seen.var(axis=0)
    return seen.mean(axis=0), np.where(var > EPSILON, np.sqrt(var + EPSILON), 1.0)


def search(task: str, cfg: EsConfig, out: str | Path, command: str | None = None, progress=print,
           workers: int = 1) -> Path:
    """Run the search of ``cfg`` on suite ``task`` and write its model folder into ``out`` (refused
    where ``out`` holds one; ``workers``: processes that run the candidates, the same result for any
    number): ``model.zip``, ``vecnormalize.pkl``, ``meta.json`` (the config, the
    selected generation, every validation's TTS, the episodes run and their env steps as
    ``timesteps`` (40 s cycles, PPO's unit), wall time) and ``search.json`` (per generation the
    population's TTS and pycma's step size)."""
    out = Path(out)
    if (out / "meta.json").is_file():
        raise ValueError(f"{out} holds a search already (its meta.json): give another --out")
    t0 = time.perf_counter()
    mean, scale = observation_statistics(task, cfg)
    evaluate = Evaluator(candidate_tts, workers)
    try:
        return _search(task, cfg, out, command, progress, evaluate, mean, scale, t0)
    finally:
        evaluate.close()


def _search(task: str, cfg: EsConfig, out: Path, command: str | None, progress, evaluate: Evaluator,
            mean: np.ndarray, scale: np.ndarray, t0: float) -> Path:
    """:func:`search`'s generations, validations and model folder."""
    n_ramps, width = shape(task)
    dim = n_ramps * (width + 1)
    args = (task, cfg.spec, mean, scale)
    vdays = [d for d in cfg.validation_days for _ in cfg.validation_draws]
    vdraws = [k for _ in cfg.validation_days for k in cfg.validation_draws]

    def fitness(x: np.ndarray, generation: int) -> np.ndarray:
        days = cfg.training_days(generation)
        return evaluate(args, x.reshape(-1, n_ramps, width + 1), days, [0] * len(days)).mean(axis=1)

    def validate(x: np.ndarray) -> tuple[float, dict[str, Any], str]:
        tts = float(evaluate(args, x.reshape(1, n_ramps, width + 1), vdays, vdraws).mean())
        return tts, {"tts_vehh": round(tts, 3)}, f"TTS {tts:.1f} veh·h"

    found = cma_search(cfg, dim, fitness, validate, task, progress, t0)
    wall = time.perf_counter() - t0
    episodes = int(cfg.stats_days + cfg.generations * cfg.cases * found.popsize + len(found.validations) * len(vdays))
    meta = {"scenario": RunSpec.of_task(task).scenario, "task": task, "env_options": dict(ENV_OPTIONS), "algo": "ppo",
            "residual": dataclasses.asdict(cfg.spec), "es": {**dataclasses.asdict(cfg), "dimension": dim,
                                                             "popsize": found.popsize},
            "selected": {"model": "best on validation", "generation": found.generation,
                         "validation_tts_vehh": round(found.score, 3)},
            "validations": found.validations, "validation_cases": {"days": list(cfg.validation_days),
                                                                   "draws": list(cfg.validation_draws)},
            "episodes": episodes, "timesteps": episodes * _env(task).task.horizon,
            "wall_time_s": round(wall, 1), "workers": evaluate.workers, "command": command, "complete": True}
    write_folder(out, task, cfg.spec, mean, scale, found.x.reshape(n_ramps, width + 1), meta)
    files.write_json(out / "search.json", found.history)
    return out


def write_folder(out: Path, task: str, spec: ResidualSpec, mean: np.ndarray, scale: np.ndarray, head: np.ndarray,
                 meta: dict[str, Any]) -> None:
    """A model folder of the linear correction ``head`` (ramps x (entries + 1): W then b): an SB3 PPO
    with no hidden layer whose action head is (W, b), and the statistics as SB3's ``VecNormalize``
    (var = scale² - epsilon, so that its normalisation is (x - mean) / scale)."""
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.residual_vec_env import ResidualVecEnv
    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv

    venv = ResidualVecEnv(RampMeteringVecEnv(1, step_infos=False, **RunSpec.of_task(task, **ENV_OPTIONS).options), spec)
    model = PPO("MlpPolicy", venv, device="cpu", seed=0, policy_kwargs={"net_arch": {"pi": [], "vf": []}})
    with th.no_grad():
        model.policy.action_net.weight.copy_(th.as_tensor(head[:, :-1], dtype=th.float32))
        model.policy.action_net.bias.copy_(th.as_tensor(head[:, -1], dtype=th.float32))
    norm = VecNormalize(venv, training=False, norm_obs=True, norm_reward=False, clip_obs=CLIP_Z, epsilon=EPSILON)
    norm.obs_rms.mean = mean.astype(np.float64)
    norm.obs_rms.var = scale.astype(np.float64) ** 2 - EPSILON
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    norm.save(str(out / "vecnormalize.pkl"))
    files.write_json(out / "meta.json", meta)
