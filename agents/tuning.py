"""Tune a classical controller's free parameters on validation days (``ramp-env tune``), per traffic
context: a suite task (``--task heavy``) or a built-in scenario on a plant (``--scenario``, ``--plant``).

Objective: the mean TTS (veh h) of the controller over the first ``days`` validation days
(seeds 100, 101, ...; never a test day), the same days for every trial, all of them in one
vector env (:func:`agents.rollout.run_policy`). Search: the paper's (or the module's stated)
values first, then CMA-ES (:class:`baselines.cmaes.BatchedCMAES`, seeded) in the unit box of the
knobs (:data:`baselines.tuned.TUNABLE`) until ``trials`` evaluations are spent; the best trial
wins, so the tuned controller is never worse than the default on the tuning days. The result,
``<context>-<policy>.json`` (:func:`ramp_env.suite.context_key`: the task's name, or
``<scenario>[-<plant>]``) with the env options, command, days, budget, objective values, date and
ramp-env version, is written into ``--out`` (default ``results/tuned``) and into the shipped
``baselines/params/`` only with ``--update-shipped`` (:func:`store`: a shipped file is replaced
only by a lower TTS on the same validation days).
"""

from __future__ import annotations

import datetime as _dt
import json
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from agents import files, seeds as seed_ranges
from agents.seeds import format_seeds
from ramp_env.plants import PLANTS

#: The default budget: trials x validation days per (policy, scenario, plant).
DEFAULT_TRIALS, DEFAULT_DAYS, POPSIZE, SIGMA0 = 120, 50, 6, 0.25
SCENARIOS = ("nominal", "lane-drop")


def validation_days(days: int) -> list[int]:
    """The first ``days`` validation seeds (ValueError beyond the validation range)."""
    n = len(seed_ranges.VALIDATION)
    if not (isinstance(days, int) and 1 <= days <= n):
        raise ValueError(f"--days must be in [1, {n}] (the validation days {seed_ranges.VALIDATION.start}-"
                         f"{seed_ranges.VALIDATION.stop - 1}), got {days!r}")
    return list(seed_ranges.VALIDATION[:days])


def context_of(env_options: Mapping[str, Any]) -> str:
    """The traffic context ``env_options`` describe (the parameter files' key); ValueError where
    none can ship (a scenario file, another network, options no task has)."""
    from ramp_env.suite import context_key
    from ramp_env.task.config import EnvConfig

    key = context_key(EnvConfig(**env_options))
    if not key:
        raise ValueError(f"tuned parameters ship per suite task or built-in scenario on its own network; "
                         f"{dict(env_options)} is neither (add a task to ramp_env.suite.TASKS)")
    return key


def readings(env_options: Mapping[str, Any]) -> tuple[str, ...]:
    """What the scenario of ``env_options`` lets an operator read beyond the detectors: ``"weather"``
    (a weather model), ``"calendar"`` (a calendar), ``"roadworks"`` (a published lane closure)."""
    from ramp_env.task.config import EnvConfig

    scenario = EnvConfig(**env_options).network_and_scenario()[1]
    return tuple(k for k in ("weather", "calendar", "roadworks") if getattr(scenario, k) is not None)


def objective(policy: str, env_options: Mapping[str, Any], seeds: Sequence[int], values: dict[str, float]) -> float:
    """Mean TTS (veh h) of ``policy`` with knob ``values`` on the env ``env_options`` (scenario,
    plant, demand scale, ...) over ``seeds`` (validation days only)."""
    bad = [s for s in seeds if s not in seed_ranges.VALIDATION]
    if bad:
        raise ValueError(f"tuning may use validation days only ({seed_ranges.VALIDATION.start}-"
                         f"{seed_ranges.VALIDATION.stop - 1}); got {bad}")
    from agents import actors, rollout
    from baselines.tuned import TUNABLE

    params = TUNABLE[policy].params(values)
    records, _ = rollout.run_policy(actors.controller_policy(f"{policy}-tuned", params=params),
                                    rollout.RunSpec(dict(env_options)), list(seeds))
    return float(np.mean([r["tts"] for r in records]))


def tune(policy: str, env_options: Mapping[str, Any], trials: int = DEFAULT_TRIALS, days: int = DEFAULT_DAYS,
         seed: int = 0, progress: Callable[[str], None] | None = None, task: str | None = None) -> dict:
    """Tune ``policy`` (a key of :data:`baselines.tuned.TUNABLE`) on the env ``env_options`` (a
    task's :meth:`~ramp_env.suite.SuiteTask.env_options`, or ``{"scenario": ..., "plant": ...}``; ``task``
    names the task, for the record); returns the parameter file's content (:func:`store` writes it)."""
    from baselines.cmaes import BatchedCMAES
    from baselines.tuned import TUNABLE

    if policy not in TUNABLE:
        raise ValueError(f"--policy: cannot tune {policy!r}; tunable: {list(TUNABLE)}")
    plant = str(env_options.get("plant", "ctm"))
    if plant not in PLANTS:
        raise ValueError(f"--plant: unknown plant {plant!r}; valid: {list(PLANTS)}")
    if not (isinstance(trials, int) and trials >= 1):
        raise ValueError(f"--trials must be an integer >= 1, got {trials!r}")
    context = context_of(env_options)
    seeds = validation_days(days)
    spec = TUNABLE[policy]
    if spec.reads and spec.reads not in readings(env_options):
        raise ValueError(f"--policy {policy} reads the {spec.reads}: tune it on a task that has it (rain: weather, "
                         f"calendar: calendar, roadworks: roadworks), not {context!r}")
    start = time.perf_counter()
    default = spec.defaults()
    history = [(default, objective(policy, env_options, seeds, default))]
    es = BatchedCMAES(np.clip(spec.to_unit(default), 0.0, 1.0)[None], SIGMA0, POPSIZE, [np.random.default_rng(seed)])
    while len(history) < trials:
        x = es.ask()[0]
        n = min(POPSIZE, trials - len(history))
        f = []
        for xi in x[:n]:
            values = spec.from_unit(xi)
            f.append(objective(policy, env_options, seeds, values))
            history.append((values, f[-1]))
        if n < POPSIZE:
            break
        es.tell(np.array(f)[None])
        if progress:
            progress(f"{context}/{policy}: {len(history)} trials, best {min(h[1] for h in history):.1f} veh h")
    best_values, best = min(history, key=lambda h: h[1])
    where = f"--task {task}" if task else f"--scenario {env_options.get('scenario', 'nominal')} --plant {plant}"
    command = f"ramp-env tune --policy {policy} {where} --trials {trials} --days {days} --seed {seed}"
    from ramp_env import __version__

    result = {
        "policy": f"{policy}-tuned", "tunes": policy, "context": context, "task": task, "plant": plant,
        "scenario": str(env_options.get("scenario", "nominal")), "env_options": dict(env_options),
        "params": best_values,  # unrounded: the file reproduces the objective exactly
        "knob_ranges": {k.name: [k.low, k.high] for k in spec.knobs},
        "objective": "mean TTS (veh h) over the validation days",
        "objective_tuned_vehh": round(best, 2), "objective_default_vehh": round(history[0][1], 2),
        "default_params": default,
        "validation_days": format_seeds(seeds),
        "budget": {"trials": len(history), "days": days, "optimizer": f"defaults, then CMA-ES (popsize {POPSIZE}, "
                   f"sigma0 {SIGMA0} in the unit box of the knobs), seed {seed}"},
        "command": command, "wall_s": round(time.perf_counter() - start, 1),
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "ramp_env_version": __version__,
    }
    return result


def store(result: dict, directory: Path) -> tuple[Path, str]:
    """Write the parameter file ``result`` (:func:`tune`) into ``directory`` as
    ``<context>-<policy>.json``, atomically and under the folder's lock, unless a file there was
    tuned on the same validation days to a TTS at least as low (then it is kept). Returns the
    file and what was done ("wrote", or why it was kept)."""
    from baselines.tuned import params_path

    path = Path(directory) / params_path(result["tunes"], result["context"]).name
    with files.locked(Path(directory)):
        if path.is_file():
            old = json.loads(path.read_text())
            if old.get("validation_days") != result["validation_days"]:
                raise ValueError(f"{path}: tuned on validation days {old.get('validation_days')}, this run on "
                                 f"{result['validation_days']}: not comparable, so it is kept (tune with --days "
                                 "matching it, or remove the file to replace it)")
            if old["objective_tuned_vehh"] <= result["objective_tuned_vehh"]:
                return path, (f"kept {path}: its {old['objective_tuned_vehh']:.2f} veh h ({old['budget']['trials']} trials) "
                              f"is not worse than this run's {result['objective_tuned_vehh']:.2f}")
        files.write_json(path, result)
    return path, f"wrote {path}"


def choices(text: str, valid: Sequence[str], option: str) -> list[str]:
    """A comma-separated list of ``valid`` names, or ``all`` (ValueError naming ``option``)."""
    if text == "all":
        return list(valid)
    names = [t for t in text.split(",") if t]
    bad = [t for t in names if t not in valid]
    if bad or not names:
        raise ValueError(f"{option}: unknown {bad or text!r}; valid: {list(valid)} or 'all'")
    return names


def tune_all(policies: Sequence[str] | None, contexts: Sequence[tuple[str | None, Mapping[str, Any]]], trials: int,
             days: int, seed: int = 0, progress: Callable[[str], None] | None = None) -> list[dict]:
    """:func:`tune` for every context x policy; ``contexts``: (task name or None, env options) pairs;
    ``policies`` None: in each context, every tunable controller that reads what it has
    (:func:`baselines.tuned.tunable_policies` of its :func:`readings`)."""
    from baselines.tuned import tunable_policies

    return [tune(p, options, trials, days, seed, progress=progress, task=task) for task, options in contexts
            for p in (tunable_policies(readings(options)) if policies is None else policies)]


def summary_table(results: Sequence[dict]) -> str:
    """The tuned parameters and their objective against the default, as a Markdown table."""
    lines = ["| context | policy | params | TTS default (veh h) | TTS tuned (veh h) | Δ % | trials × days | wall (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        d, t = r["objective_default_vehh"], r["objective_tuned_vehh"]
        params = ", ".join(f"{k} {v:g}" for k, v in r["params"].items())
        lines.append(f"| {r['context']} | {r['policy']} | {params} | {d:.1f} | {t:.1f} | "
                     f"{100 * (t - d) / d:+.1f} | {r['budget']['trials']} × {r['budget']['days']} | {r['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


__all__ = ["DEFAULT_DAYS", "DEFAULT_TRIALS", "choices", "context_of", "objective", "readings", "store", "summary_table", "tune",
           "tune_all", "validation_days"]
