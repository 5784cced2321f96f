"""The ``ramp-env`` command line."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def _simulate(args: argparse.Namespace) -> int:
    from ramp_env.dynamics import SimConfig, Simulator
    from ramp_env.network import load_network, paper_network
    from ramp_env.scenarios import load_scenario

    net = load_network(args.network) if args.network else paper_network()
    sim = Simulator(net, load_scenario(args.scenario), SimConfig(metering=args.green is not None, capacity_drop=args.capacity_drop))
    sim.reset([np.random.default_rng(args.seed) if args.seed is not None else None])
    green = np.full((1, len(net.onramps)), args.green if args.green is not None else 40.0)
    while not sim.done[0]:
        sim.step(green)
    print(json.dumps({"scenario": args.scenario, "seed": args.seed, **sim.episode_kpis(0)}, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ramp-env", description="Ramp-metering benchmark on a Godunov LWR motorway.")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="simulate one day and print its KPIs (JSON)")
    p.add_argument("--scenario", default="nominal", help="'nominal', 'lane-drop' or a scenario TOML file")
    p.add_argument("--network", default=None, help="network TOML file (default: the paper's motorway)")
    p.add_argument("--seed", type=int, default=None, help="demand-day seed (default: the nominal day)")
    p.add_argument("--green", type=float, default=None, help="fixed green time in s per 40 s cycle (default: no metering)")
    p.add_argument("--capacity-drop", type=float, default=0.1, help="capacity drop, a fraction in [0, 1)")
    p.set_defaults(func=_simulate)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"ramp-env: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
