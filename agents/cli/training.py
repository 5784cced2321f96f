"""The commands that train, tune or ready what runs: ``train``, ``train-shared``, ``train-es``, ``tune`` and ``warmup``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from agents.cli.common import (AddParser, command_line, messages, no_progress_option, non_negative_int, positive_int,
                               run_options, run_spec)
from agents.model_folder import ALGORITHMS
from ramp_env.plants import PLANTS


def _seed_option(p: argparse.ArgumentParser) -> None:
    """``--seed`` of a training run."""
    p.add_argument("--seed", type=non_negative_int, default=0, help="training seed (policy init and training demand days)")


def _search_options(p: argparse.ArgumentParser) -> None:
    """``--workers``, ``--seed`` and ``--no-progress`` of a CMA-ES search (``train-es``, ``train-es-shared``)."""
    p.add_argument("--workers", type=positive_int, default=1,
                   help="processes that run the candidates (default 1; the same result for any number)")
    _seed_option(p)
    no_progress_option(p)


def _eval_every_option(p: argparse.ArgumentParser, steps: str) -> None:
    """``--eval-every``: validation every this many ``steps``."""
    p.add_argument("--eval-every", type=positive_int, default=250_000, help=f"validation every this many {steps}")


def _ppo_overrides(text: str | None) -> dict[str, Any] | None:
    """``--ppo``'s JSON object of keyword arguments for the algorithm (ValueError naming the flag)."""
    if text is None:
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"--ppo: not JSON ({err}): {text!r}") from None
    if not isinstance(value, dict):
        raise ValueError(f"--ppo: a JSON object of the algorithm's keyword arguments, got {text!r}")
    return value


def _print_meta(out: Path) -> None:
    """Print the ``meta.json`` a training run wrote into ``out``."""
    print(json.dumps(json.loads((out / "meta.json").read_text()), indent=2))


def add_train(add_parser: AddParser) -> None:
    """``train``: PPO (or RecurrentPPO, or a residual agent) on a scenario or task."""
    p = add_parser("train", help="train PPO (stable-baselines3) on a scenario or task")
    run_options(p)
    p.add_argument("--timesteps", type=positive_int, default=6_000_000, help="environment steps (40 s signal cycles)")
    p.add_argument("--preset", default="setpoint", choices=("default", "fast", "setpoint"),
                   help="SB3 defaults on 8 envs, the batched preset, or the shipped agents' setting (default)")
    p.add_argument("--out", default="runs/ppo", help="output folder (model.zip, vecnormalize.pkl, meta.json, logs; "
                   "best/ and last/ at every validation)")
    p.add_argument("--resume", action="store_true", help="continue the unfinished run in --out from its last/ "
                   "(give the same options; the training days continue)")
    _seed_option(p)
    p.add_argument("--algo", default="ppo", choices=tuple(ALGORITHMS),
                   help="ppo (default), recurrent-ppo (sb3-contrib's RecurrentPPO: an LSTM policy), or the off-policy "
                        "sac or td3 (a replay buffer; the preset's env options and envs, agents.training.OFF_POLICY's "
                        "keyword arguments)")
    _eval_every_option(p, "timesteps")
    p.add_argument("--action", default=None,
                   help="env action kind (default: the preset's): normalized, seconds, discrete, setpoint, residual, "
                        "or a JSON dict such as '{\"type\": \"residual\", \"max_correction_s\": 5}'")
    p.add_argument("--residual", default=None, metavar="CONTROLLER",
                   help="train a correction to this classical controller's greens (e.g. hero-tuned; agents/residual.py)")
    p.add_argument("--max-correction", type=float, default=7.0,
                   help="with --residual: the largest correction, s of green (default 7, half the 15-29 s range)")
    p.add_argument("--actor-warmup", type=non_negative_int, default=0, metavar="STEPS",
                   help="train the critic only (the actor frozen) for this many first steps (for --residual)")
    p.add_argument("--ppo", default=None, metavar="JSON",
                   help="the algorithm's keyword arguments on top of the preset's, e.g. '{\"learning_rate\": 3e-5}'")
    p.add_argument("--observation", default=None, choices=("default", "rich"), help="env observation kind")
    p.add_argument("--history", type=positive_int, default=None, help="stack the observations of this many cycles")
    p.add_argument("--congestion-penalty", type=float, default=None,
                   help="reward shaping: penalty per %% point of detector occupancy above critical, per cycle")
    no_progress_option(p)
    p.set_defaults(func=cmd_train)


def cmd_train(args: argparse.Namespace) -> int:
    """Run ``train``."""
    from agents.training import train

    spec = run_spec(args).checked()
    # only what was asked for (and the task's): the rest comes from the preset
    env_options = {k: v for k, v in spec.options.items() if k != "scenario"}
    if args.action is not None:
        env_options["action"] = json.loads(args.action) if args.action.startswith("{") else args.action
    for key, value in (("observation", args.observation), ("history_cycles", args.history),
                       ("congestion_penalty", args.congestion_penalty)):
        if value is not None:
            env_options[key] = value
    residual = None
    if args.residual is not None:
        from agents.residual import ResidualSpec

        if args.action is not None:
            raise ValueError("--residual and --action: a residual agent's env action is the greens (seconds)")
        residual = ResidualSpec(args.residual, args.max_correction)
    out = train(spec.scenario, args.timesteps, args.preset, args.out, seed=args.seed, eval_every_steps=args.eval_every,
                progress_bar=not args.no_progress, env_options=env_options, command=command_line(args),
                algo=args.algo, residual=residual, ppo_overrides=_ppo_overrides(args.ppo),
                actor_warmup_steps=args.actor_warmup, resume=args.resume)
    _print_meta(out)
    return 0


def add_train_shared(add_parser: AddParser) -> None:
    """``train-shared``: one PPO policy at every ramp of several tasks."""
    from agents.shared_policy import SCOPES

    p = add_parser("train-shared", help="train one PPO policy for every ramp (PettingZoo face) on several tasks")
    p.add_argument("--tasks", required=True, help="comma-separated suite tasks without speed limits (or 'all')")
    p.add_argument("--timesteps", type=positive_int, default=12_000_000, help="agent steps (one ramp, one 40 s cycle)")
    p.add_argument("--copies", type=positive_int, default=16, help="envs per task (default 16)")
    p.add_argument("--out", default="runs/ppo-shared", help="output folder (model.zip, vecnormalize.pkl, meta.json, logs)")
    _seed_option(p)
    p.add_argument("--eval-days", type=positive_int, default=5, help="validation days per task (default 5)")
    p.add_argument("--scope", default="local", choices=SCOPES,
                   help="each agent's view: its ramp and merge (local, default), or also the nearest ramps' queues and greens")
    _eval_every_option(p, "agent steps")
    no_progress_option(p)
    p.set_defaults(func=cmd_train_shared)


def cmd_train_shared(args: argparse.Namespace) -> int:
    """Run ``train-shared``."""
    from agents.shared_policy import train_shared
    from ramp_env.suite import task_names

    out = train_shared(task_names(args.tasks), args.timesteps, args.out, copies=args.copies, seed=args.seed,
                       eval_days_per_task=args.eval_days, eval_every_steps=args.eval_every, progress_bar=not args.no_progress,
                       command=command_line(args), scope=args.scope)
    _print_meta(out)
    return 0


def add_train_es(add_parser: AddParser) -> None:
    """``train-es``: a linear correction to a classical controller, searched by CMA-ES (agents/es_residual.py)."""
    from agents.es_residual import EsConfig

    d = EsConfig()
    p = add_parser("train-es", help="search a linear correction to a classical controller's greens by CMA-ES on "
                                    "common random numbers (policy es-residual)")
    p.add_argument("--task", required=True, help="a suite task without speed limits")
    p.add_argument("--base", default=None, help="the base controller (default: the task's best classical controller "
                                                "of score 2's frozen protocol)")
    p.add_argument("--generations", type=positive_int, default=d.generations, help=f"CMA-ES generations (default {d.generations})")
    p.add_argument("--cases", type=positive_int, default=d.cases,
                   help=f"fresh training days per generation, shared by all its candidates (default {d.cases})")
    p.add_argument("--out", required=True, help="the model folder to write (model.zip, vecnormalize.pkl, meta.json, search.json)")
    _search_options(p)
    p.set_defaults(func=cmd_train_es)


def cmd_train_es(args: argparse.Namespace) -> int:
    """Run ``train-es``."""
    from agents.es_residual import EsConfig, search
    from agents.protocol.grid_score import protocol
    from ramp_env.suite import get_task

    task = get_task(args.task).name
    base = args.base if args.base is not None else protocol()["tasks"][task]["comparison"]
    cfg = EsConfig(base=base, generations=args.generations, cases=args.cases, seed=args.seed)
    out = search(task, cfg, args.out, command=command_line(args),
                 progress=messages(not args.no_progress) or (lambda msg: None), workers=args.workers)
    _print_meta(out)
    return 0


def add_train_es_shared(add_parser: AddParser) -> None:
    """``train-es-shared``: one linear correction at every ramp of several tasks, searched by CMA-ES (agents/es_shared.py)."""
    from agents.es_shared import SHARED_TASKS, SharedEsConfig
    from agents.shared_policy import SCOPES

    d = SharedEsConfig.__dataclass_fields__
    p = add_parser("train-es-shared", help="search one linear correction to a classical controller's green for every ramp of "
                                           "several tasks by CMA-ES on common random numbers (policy es-shared)")
    p.add_argument("--tasks", default=",".join(SHARED_TASKS),
                   help=f"comma-separated suite tasks whose ramps' views match (default {','.join(SHARED_TASKS)})")
    p.add_argument("--base", default=d["base"].default,
                   help=f"the base controller at every ramp, its parameters the task's (default {d['base'].default})")
    p.add_argument("--generations", type=positive_int, default=d["generations"].default,
                   help=f"CMA-ES generations (default {d['generations'].default})")
    p.add_argument("--cases", type=positive_int, default=d["cases"].default,
                   help=f"fresh training days per generation and task, shared by all its candidates "
                        f"(default {d['cases'].default})")
    p.add_argument("--scope", default=d["scope"].default, choices=SCOPES,
                   help="each ramp's view: the PettingZoo face's local one, or with the nearest ramps' queues and "
                        f"greens too (default {d['scope'].default})")
    p.add_argument("--out", required=True, help="the folder to write (head.json, meta.json, search.json)")
    _search_options(p)
    p.set_defaults(func=cmd_train_es_shared)


def cmd_train_es_shared(args: argparse.Namespace) -> int:
    """Run ``train-es-shared``."""
    from agents.es_shared import SharedEsConfig, search
    from ramp_env.suite import task_names

    cfg = SharedEsConfig(tasks=tuple(task_names(args.tasks)), base=args.base, generations=args.generations,
                         cases=args.cases, seed=args.seed, scope=args.scope)
    out = search(cfg, args.out, command=command_line(args),
                 progress=messages(not args.no_progress) or (lambda msg: None), workers=args.workers)
    _print_meta(out)
    return 0


def add_tune(add_parser: AddParser) -> None:
    """``tune``: the classical controllers' parameters on validation days."""
    from agents.tuning import DEFAULT_DAYS, DEFAULT_TRIALS

    p = add_parser("tune", help="tune classical controllers on validation days; writes --out (baselines/params/ "
                                "with --update-shipped)")
    p.add_argument("--policy", default="all", help="comma-separated: alinea (fixed setpoint x critical, gain), pi-alinea, "
                   "ip, hero; alinea-weather, hero-weather (tasks with weather), alinea-calendar, hero-calendar (tasks "
                   "with a calendar), alinea-roadworks, hero-roadworks (tasks with roadworks): setpoint schedules on the task's tuned controller; or 'all' (default: every one "
                   "the task has the readings for)")
    p.add_argument("--scenario", default=None, help="comma-separated: nominal, lane-drop, or 'all' (default)")
    p.add_argument("--plant", "--model", dest="plant", default=None,
                   help=f"plant(s): {', '.join(PLANTS)} (ctm the default), a comma list or 'all'; --model: its old name")
    p.add_argument("--task", default=None, help="comma-separated suite tasks or 'all' (in place of --scenario and "
                   "--plant): parameters per task, baselines/params/<task>-<policy>.json")
    p.add_argument("--trials", type=positive_int, default=DEFAULT_TRIALS,
                   help=f"evaluations per policy and task (or scenario and plant) (default {DEFAULT_TRIALS})")
    p.add_argument("--days", type=positive_int, default=DEFAULT_DAYS,
                   help=f"validation days per evaluation, seeds 100, 101, ... (default {DEFAULT_DAYS})")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the CMA-ES search")
    p.add_argument("--out", default="results/tuned", help="folder of the parameter files (default results/tuned)")
    p.add_argument("--update-shipped", action="store_true", help="also write them into the shipped baselines/params/, "
                   "each only where it beats the shipped file's TTS on the same validation days")
    no_progress_option(p, "messages")
    p.set_defaults(func=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    """Run ``tune``."""
    from agents.tuning import SCENARIOS as TUNE_SCENARIOS, choices, store, summary_table, tune_all
    from baselines.tuned import PARAMS_DIR, TUNABLE
    from ramp_env.suite import get_task, task_names

    policies = None if args.policy == "all" else choices(args.policy, list(TUNABLE), "--policy")
    if args.task is not None:
        if args.scenario is not None or args.plant is not None:
            raise ValueError("--task and --scenario/--plant: give one of them (a task names its scenario and plant)")
        contexts = [(name, get_task(name).env_options()) for name in task_names(args.task)]
        if args.update_shipped and any(get_task(name).source is not None for name, _ in contexts):
            raise ValueError("--update-shipped: a task file's tuned parameters go to --out (its params folder), never "
                             "into the package")
    else:
        scenarios = choices(args.scenario or "all", TUNE_SCENARIOS, "--scenario")
        plants = choices(args.plant or "ctm", PLANTS, "--plant")
        contexts = [(None, {"scenario": s, "plant": m}) for m in plants for s in scenarios]
    start = time.perf_counter()
    results = tune_all(policies, contexts, args.trials, args.days, args.seed, progress=messages(not args.no_progress))
    print(summary_table(results))
    print(f"tuned {len(results)} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    for result in results:
        print(store(result, Path(args.out))[1], file=sys.stderr)
        if args.update_shipped:
            print(store(result, PARAMS_DIR)[1], file=sys.stderr)
    return 0


def add_warmup(add_parser: AddParser) -> None:
    """``warmup``: compile the numba kernels into numba's cache."""
    p = add_parser("warmup", help="compile the numba kernels into numba's cache (the first run's 5-7 s)")
    p.set_defaults(func=cmd_warmup)


def cmd_warmup(args: argparse.Namespace) -> int:
    """Run ``warmup`` (:func:`agents.bench.warm_up`)."""
    from agents.bench import warm_up

    print(f"ramp-env: numba kernels compiled or loaded from the cache in {warm_up():.1f} s")
    return 0
