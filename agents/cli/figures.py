"""The commands that draw or measure: ``plot``, ``bench`` and ``card``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents import seeds as seed_ranges
from agents.cli.common import (AddParser, network_option, non_negative_int, plant_option, plant_options,
                               positive_float, run_spec, scenario_option, task_option)


def add_plot(add_parser: AddParser) -> None:
    """``plot``: the figures of a results folder or of training folders."""
    p = add_parser("plot", help="figures from a results folder (compare/evaluate --out) or training folders")
    p.add_argument("results", help="folder with runs.json/traces.npz, or with training runs (eval/evaluations.npz)")
    p.add_argument("--out", default="results/plots", help="folder for the figures (default results/plots)")
    network_option(p, help="the network the results were run on (default: the paper's)")
    plant_option(p, help="the plant the results were run on (titles)")
    p.add_argument("--day", type=non_negative_int, default=None, help="demand day of the per-day figures")
    p.add_argument("--references", default="no-metering,alinea",
                   help="policies drawn as levels on learning curves, on the same validation days (e.g. add mpc,oracle)")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    """Run ``plot``."""
    from agents.plots import learning_curve_figures, plot_comparison, write_day_figures
    from agents.results import load_traces
    from agents.rollout import RunSpec

    res, out = Path(args.results), Path(args.out)
    written = []
    if (res / "runs.json").is_file():
        data = json.loads((res / "runs.json").read_text())
        summary, records = data["summary"], data["records"]
        days = seed_ranges.format_seeds([r["seed"] for r in records])
        written.append(plot_comparison(summary, out / "comparison.png", days=days, plant=args.plant or ""))
        if (res / "traces.npz").is_file():
            traces = load_traces(res / "traces.npz")
            seeds = sorted({r["seed"] for r in records})
            tasks = {r["task"] for r in records if r.get("task")}
            specs = {label: run_spec(args, label) if label in tasks else RunSpec.of_scenario(label, **plant_options(args))
                     for label, _ in traces}
            written += write_day_figures(traces, seeds, seeds[0] if args.day is None else args.day, specs, out)
    written += learning_curve_figures(res, out, [p for p in args.references.split(",") if p])
    if not written:
        raise ValueError(f"{res}: no runs.json (from compare/evaluate --out) or eval/evaluations.npz (from train) found")
    print("\n".join(str(p) for p in written))
    return 0


def add_bench(add_parser: AddParser) -> None:
    """``bench``: the throughput benchmarks."""
    p = add_parser("bench", help="throughput benchmarks (JSON)")
    p.add_argument("--seconds", type=positive_float, default=2.0, help="measuring time per case (s)")
    p.add_argument("--ppo-steps", type=non_negative_int, default=0, help="also measure PPO training throughput with this many steps")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    """Run ``bench``."""
    from agents.bench import env_report, simulator_report

    print(json.dumps({"simulator": simulator_report(args.seconds), "env": env_report(args.seconds, args.ppo_steps)}, indent=2))
    return 0


def add_card(add_parser: AddParser) -> None:
    """``card``: the plant card of a scenario on a plant and network."""
    p = add_parser("card", help="plant card: bottleneck discharge, queue, wave, breakdown flows vs field targets")
    plant_option(p)
    network_option(p)
    scenario_option(p)
    task_option(p)
    p.add_argument("--seeds", default="100-119", help="no-metering demand days (default: validation days 100-119)")
    p.add_argument("--json", action="store_true", help="print the card as JSON instead of a markdown table")
    p.set_defaults(func=cmd_card)


def cmd_card(args: argparse.Namespace) -> int:
    """Run ``card``."""
    from agents.card import jsonable, markdown, measure

    options = run_spec(args).options
    extra = sorted(set(options) - {"scenario", "plant", "network"})
    if extra:
        raise ValueError(f"--task {args.task}: the plant card measures a scenario on a plant and network, not the "
                         f"task's {extra}; card a task without them")
    card = measure(options.get("plant", "ctm"), options.get("network"), options["scenario"],
                   seed_ranges.parse_seeds(args.seeds))
    print(json.dumps(jsonable(card), indent=1) if args.json else markdown(card), end="" if not args.json else "\n")
    return 0
