"""The ``ramp-env`` command line: compare, evaluate, sweep, map, train, tune, plot, bench, card, simulate, tasks,
references, score, leaderboard, warmup.

One module per command group (:mod:`~agents.cli.evaluation`, :mod:`~agents.cli.training`,
:mod:`~agents.cli.figures`, :mod:`~agents.cli.protocol`), each command an ``add_<command>``
function (its options) and a ``cmd_<command>`` function (its run); the options that several commands
take, in :mod:`~agents.cli.common`. What the commands compute lives in the other modules of :mod:`agents`.
"""

from __future__ import annotations

import argparse
import sys

from agents.cli import evaluation, figures, protocol, training

#: The optional packages a command may need -> the extra of pyproject.toml that installs them.
EXTRAS = {"stable_baselines3": "rl", "torch": "rl", "tqdm": "rl", "rich": "rl", "tensorboard": "rl",
          "pettingzoo": "marl", "supersuit": "marl", "ray": "ray", "matplotlib": "plot", "sb3_contrib": "clients"}
#: Every command's ``add_<command>``, in the order ``ramp-env --help`` lists them.
COMMANDS = (evaluation.add_compare, evaluation.add_evaluate, evaluation.add_sweep, evaluation.add_map,
            training.add_train, training.add_train_shared, training.add_train_es, training.add_train_es_shared, training.add_tune, figures.add_plot, figures.add_bench,
            figures.add_card, evaluation.add_simulate, protocol.add_tasks, protocol.add_references, protocol.add_score,
            protocol.add_leaderboard, training.add_warmup)


def build_parser() -> argparse.ArgumentParser:
    """The ``ramp-env`` parser, every command's ``func`` its ``cmd_<command>`` (bound at each call)."""
    ap = argparse.ArgumentParser(prog="ramp-env", description="Ramp-metering benchmark on a Godunov LWR motorway "
                                 "(Join, Abouaissa & Fliess 2021). Policies: no-metering, fixed-time, "
                                 "alinea-critical, alinea, pi-alinea, ip, hero (coordinated), alinea-tuned, pi-alinea-tuned, ip-tuned, "
                                 "hero-tuned (tuned on validation days), mpc (model-predictive, privileged), "
                                 "oracle (the best plan found in hindsight, non-causal), ppo (shipped model) or a PPO model folder.")
    sub = ap.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub.add_parser)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run ``ramp-env`` with ``argv`` (default: the process's); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        if getattr(args, "task", None):  # a task file's path becomes its task's name (records, file names)
            from ramp_env.suite import task_names

            args.task = ",".join(task_names(args.task))
        return args.func(args)
    except ValueError as exc:
        print(f"ramp-env: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = EXTRAS.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"ramp-env: error: {args.command} needs the optional package {exc.name!r}: "
              f"pip install \"ramp-env[{extra}]\"", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # every file is written atomically: none is left half-written
        print(f"ramp-env: {args.command} interrupted; {exc or 'the files it had finished are kept'}", file=sys.stderr)
        return 130
