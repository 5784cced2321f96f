"""The commands that run policies: ``compare``, ``evaluate``, ``sweep``, ``map`` and ``simulate``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from agents import seeds as seed_ranges
from agents.cli.common import (SCENARIO_HELP, AddParser, fraction, green_s, messages, no_progress_option,
                               non_negative_int, plant_options, positive_int, progress_bar, road_options, run_options,
                               run_spec, task_option)
from ramp_env.plants.ctm import BREAKDOWN_MODELS, CtmParams
from ramp_env.road.signals import SIGNAL

if TYPE_CHECKING:
    from agents.rollout import RunSpec

SCENARIOS = ("nominal", "lane-drop")
DEFAULT_COMPARE_POLICIES = ("no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero",
                            "alinea-tuned", "pi-alinea-tuned", "ip-tuned", "hero-tuned", "mpc", "oracle", "ppo")
#: The policies the per-day figures overlay by default (any other policy asked for is added).
FIGURE_POLICIES = ("no-metering", "alinea", "hero-tuned", "mpc", "oracle", "ppo")


def _report_options(p: argparse.ArgumentParser, json_help: str) -> None:
    """``--json``, ``--out`` and ``--no-progress``: what :func:`_report` reads."""
    p.add_argument("--json", action="store_true", help=json_help)
    p.add_argument("--out", default=None, help="also write runs.json, runs.csv, summary.md here")
    no_progress_option(p)


def _report(records: list[dict], args: argparse.Namespace) -> int:
    """Print the records as JSON (``--json``) or the summary table, and write them to ``--out``."""
    from agents.results import markdown_table, write_results
    from agents.statistics import summarize

    if args.json:
        print(json.dumps(records))
        return 0
    summary = summarize(records)
    if args.out:
        write_results(records, summary, Path(args.out))
    print(markdown_table(summary))
    return 0


def _demand_scales(text: str, option: str) -> list[float]:
    """A comma-separated list of demand scales in (0, 3]; ValueError naming ``option``."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"{option}: bad list {text!r}: use e.g. 0.9,1.0,1.1") from None
    if not all(math.isfinite(x) and 0.0 < x <= 3.0 for x in values):
        raise ValueError(f"{option}: demand scales must be in (0, 3], got {text!r}")
    return values


def add_compare(add_parser: AddParser) -> None:
    """``compare``: every policy on both scenarios (or on suite tasks), tables and figures."""
    p = add_parser("compare", help="every policy on both scenarios, with tables and figures (the main job)")
    p.add_argument("--seeds", default="0-19", help="test demand-day seeds, e.g. 0-19 or 1,2,3 (default 0-19; test range 0-99)")
    p.add_argument("--scenarios", default=None, help="comma-separated scenario names or TOML files "
                   f"(default {','.join(SCENARIOS)})")
    task_option(p, several=True)
    road_options(p)
    p.add_argument("--policies", default=",".join(DEFAULT_COMPARE_POLICIES), help="comma-separated policies")
    p.add_argument("--day", type=non_negative_int, default=None, help="demand day (seed) of the per-day figures (default: the first seed)")
    p.add_argument("--out", default="results", help="folder for runs.json, runs.csv, summary.md, figures")
    no_progress_option(p)
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    """Run ``compare``."""
    from agents.evaluation import run_all
    from agents.rollout import RunSpec
    from agents.plots import plot_comparison, write_day_figures
    from agents.results import markdown_table, save_traces, write_results
    from agents.statistics import summarize
    from ramp_env.suite import task_names

    seeds = seed_ranges.parse_seeds(args.seeds)
    if args.tasks is not None:
        if args.scenarios is not None:
            raise ValueError("--tasks and --scenarios: give one of them (a task names its scenario)")
        runs = [run_spec(args, name) for name in task_names(args.tasks)]
    else:
        runs = [RunSpec.of_scenario(s, **plant_options(args)) for s in (args.scenarios or ",".join(SCENARIOS)).split(",")]
    for spec in runs:
        spec.checked()
    policies, notes = without_unavailable(args.policies.split(","), runs)
    for note in notes:
        print(f"ramp-env: note: {note}", file=sys.stderr)
    records, traces = [], {}
    for spec in runs:
        recs, trs = run_all(policies, [spec], seeds, True, progress_bar("runs", not args.no_progress))
        records += recs
        traces.update(trs)
    summary = summarize(records)
    out = Path(args.out)
    paths = write_results(records, summary, out)
    save_traces(traces, out / "traces.npz")
    figure_policies = set(FIGURE_POLICIES) | {p for p in policies if p not in DEFAULT_COMPARE_POLICIES}
    shown = {k: v for k, v in traces.items() if Path(k[1]).name in figure_policies or k[1] in figure_policies}
    plots = [plot_comparison(summary, out / "comparison.png", days=args.seeds,
                             plant=args.plant or ("" if args.tasks else "ctm"))]
    plots += write_day_figures(shown, seeds, seeds[0] if args.day is None else args.day,
                               {spec.label: spec for spec in runs}, out)
    print(markdown_table(summary))
    print(f"wrote {', '.join(str(p) for p in paths.values())}, {out / 'traces.npz'} and {len(plots)} figures", file=sys.stderr)
    return 0


def without_unavailable(policies: Sequence[str], runs: Sequence[RunSpec]) -> tuple[list[str], list[str]]:
    """``compare``'s ``policies`` less the unavailable tuned ones (:func:`agents.evaluation.without_untuned`)
    and ``ppo`` unless a model ships for every run in ``runs``, and the notes on those left out."""
    from agents.evaluation import without_untuned
    from agents.registry import resolve_policy

    policies, notes = without_untuned(policies, runs)
    if "ppo" not in policies:
        return policies, notes
    if any(spec.options.get("network") for spec in runs):
        why = "the shipped PPO models are for the paper's motorway"
    else:
        missing = []
        for spec in runs:
            try:
                resolve_policy("ppo", spec.scenario, task=spec.task)
            except ValueError:
                missing.append(spec.label)
        if not missing:
            return policies, notes
        why = f"no shipped PPO model for {missing}"
    return [p for p in policies if p != "ppo"], [*notes, f"{why}; comparing without 'ppo'"]


def add_evaluate(add_parser: AddParser) -> None:
    """``evaluate``: policies on one scenario or task over seeds."""
    p = add_parser("evaluate", help="evaluate policies on one scenario over seeds")
    p.add_argument("--policy", required=True, help="comma-separated controller names, 'mpc', 'oracle', 'ppo', "
                   "or PPO model folders")
    run_options(p)
    p.add_argument("--seeds", default="0-9", help="demand-day seeds, e.g. 0-9 (test range 0-99)")
    _report_options(p, "print only a JSON list of run records (tts veh h, ttd veh km, mean_speed km/h, queues veh, ...)")
    p.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run ``evaluate``."""
    from agents.evaluation import run_all

    seeds = seed_ranges.parse_seeds(args.seeds)
    records, _ = run_all(args.policy.split(","), [run_spec(args).checked()], seeds, False,
                         progress_bar("runs", not (args.json or args.no_progress)))
    return _report(records, args)


def add_sweep(add_parser: AddParser) -> None:
    """``sweep``: a grid of evaluations as Ray tasks."""
    p = add_parser("sweep", help="a grid of evaluations as Ray tasks, locally or on a cluster (needs the ray extra)")
    p.add_argument("--policy", default=None, help="comma-separated policies (as evaluate)")
    p.add_argument("--scenario", default="nominal", help="comma-separated scenarios: " + SCENARIO_HELP)
    road_options(p)
    p.add_argument("--seeds", default="0-9", help="demand-day seeds, e.g. 0-9")
    p.add_argument("--demand-scales", default="1.0", help="comma-separated demand scales (default 1.0)")
    p.add_argument("--grid", default=None, help="a grid TOML file instead of the options above (see agents/sweeps.py)")
    p.add_argument("--num-cpus", type=positive_int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--address", default=None, help="address of a running Ray cluster (e.g. auto)")
    p.add_argument("--serial", action="store_true", help="run the grid without Ray, one job after the other")
    _report_options(p, "print only the JSON records (as evaluate --json)")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run ``sweep``."""
    from agents.rollout import RunSpec
    from agents.sweeps import Grid, grid_from_toml, run_ray, run_serial

    if args.grid:
        grid = grid_from_toml(args.grid)
    else:
        if not args.policy:
            raise ValueError("give --policy (and --scenario, --seeds), or a --grid file")
        grid = Grid(tuple(args.policy.split(",")), tuple(args.scenario.split(",")),
                    tuple(seed_ranges.parse_seeds(args.seeds)),
                    tuple(_demand_scales(args.demand_scales, "--demand-scales")), plant_options(args))
    for scen in grid.scenarios:
        RunSpec.of_scenario(scen, **grid.env_overrides).checked()
    if args.serial:
        records = run_serial(grid)
    else:
        progress = progress_bar("sweep", not (args.json or args.no_progress))
        if progress:
            progress(0, len(grid.jobs()))  # the bar from the start, before Ray starts
        records = run_ray(grid, num_cpus=args.num_cpus, address=args.address, progress=progress)
    return _report(records, args)


def add_map(add_parser: AddParser) -> None:
    """``map``: the regime map, every policy's gain across demand scales."""
    p = add_parser("map", help="regime map: every policy's gain over no metering across demand scales")
    run_options(p)
    p.add_argument("--scales", default="0.8,0.9,0.95,1.0,1.05,1.1,1.2", help="comma-separated demand scales")
    p.add_argument("--policies", default="fixed-time,alinea-critical,alinea,pi-alinea,ip,mpc,oracle",
                   help="comma-separated policies (no-metering is always run: it is the baseline)")
    p.add_argument("--seeds", default="0-19", help="demand-day seeds (default 0-19)")
    p.add_argument("--out", default="results/map", help="folder for summary.md (the map table), map.png, runs.json, runs.csv")
    no_progress_option(p, "messages")
    p.set_defaults(func=cmd_map)


def cmd_map(args: argparse.Namespace) -> int:
    """Run ``map``."""
    from agents.plots import PLANT_TITLES, plot_regime_map
    from agents.regime_map import map_table, run_map
    from agents.results import write_results

    seeds = seed_ranges.parse_seeds(args.seeds)
    spec = run_spec(args)
    if args.task is not None and "demand_scale" in spec.options:
        raise ValueError(f"--task {args.task} sets a demand scale; the map sweeps the demand scale itself (--scales): "
                         "map a task without one")
    spec.checked()
    scales = _demand_scales(args.scales, "--scales")
    policies = [p for p in args.policies.split(",") if p]
    records, rows = run_map(spec, scales, policies, seeds, progress=messages(not args.no_progress))
    out = Path(args.out)
    paths = write_results(records, rows, out, markdown=map_table(rows))
    plot_regime_map(rows, out / "map.png",
                    f"Where metering pays: {Path(spec.scenario).stem}, {PLANT_TITLES[spec.options.get('plant', 'ctm')]}, "
                    f"days {args.seeds}")
    print(map_table(rows))
    print(f"wrote {', '.join(str(p) for p in paths.values())}, {out / 'map.png'}", file=sys.stderr)
    return 0


def add_simulate(add_parser: AddParser) -> None:
    """``simulate``: one day with one policy, its KPIs."""
    p = add_parser("simulate", help="simulate one day with any policy (default no metering); print its KPIs (JSON)")
    run_options(p)
    p.add_argument("--policy", default=None, help="a policy name or PPO model folder (default: no-metering)")
    p.add_argument("--seed", type=non_negative_int, default=None, help="demand-day seed (default: the nominal day)")
    p.add_argument("--green", type=green_s, default=None, help=f"fixed-time green in s per {SIGNAL.cycle_s:g} s cycle, "
                   f"in [{SIGNAL.green_min_s:g}, {SIGNAL.green_max_s:g}]")
    p.add_argument("--capacity-drop", type=fraction, default=None, help="capacity drop, a fraction in [0, 1) "
                   f"(default: the env's, {CtmParams.capacity_drop:g})")
    p.add_argument("--breakdown", default=None, choices=BREAKDOWN_MODELS, help="breakdown model (CTM; default: "
                   f"the env's, {CtmParams.breakdown})")
    p.set_defaults(func=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``simulate``."""
    from agents.actors import controller_policy
    from agents.registry import resolve_policy
    from agents.rollout import run_policy
    from baselines import FixedTimeParams

    spec = run_spec(args, capacity_drop=args.capacity_drop, breakdown=args.breakdown)
    spec = spec.with_options(demand_variation=args.seed is not None).checked()
    if args.green is not None:
        if args.policy not in (None, "fixed-time"):
            raise ValueError(f"--green sets a fixed-time green; it cannot go with --policy {args.policy}")
        policy = controller_policy("fixed-time", params=FixedTimeParams(args.green))
    else:
        policy = resolve_policy(args.policy or "no-metering", spec.scenario, task=spec.task)
    record = run_policy(policy, spec, [args.seed or 0])[0][0]
    record["seed"] = args.seed  # None: the nominal day
    print(json.dumps(record, indent=2))
    return 0
