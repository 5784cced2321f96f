"""The ``ramp-env`` command line: compare, evaluate, train, plot, bench, simulate."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agents import seeds as seed_ranges

SCENARIOS = ("nominal", "lane-drop")
DEFAULT_COMPARE_POLICIES = ("no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "ppo")


def _progress(iterable, total: int, desc: str, enabled: bool):
    if enabled:
        try:
            from tqdm import tqdm

            return tqdm(iterable, total=total, desc=desc, file=sys.stderr)
        except ImportError:
            pass
    return iterable


def _check_scenario(name: str) -> str:
    from ramp_env.scenarios import load_scenario

    load_scenario(name)  # raises ValueError naming the valid ones
    return name


def _run_all(policies, scenarios, seeds, progress: bool, trace: bool):
    from agents.evaluation import resolve_policy, run_policy

    jobs = [(s, p) for s in scenarios for p in policies]
    resolved = {(s, p): resolve_policy(p, s) for s, p in jobs}  # fail fast on bad names or paths
    records, traces = [], {}
    for scen, pol in _progress(jobs, len(jobs), "runs", progress):
        recs, tr = run_policy(resolved[(scen, pol)], scen, seeds, trace=trace)
        records += recs
        if tr is not None:
            traces[(scen, pol)] = tr
    return records, traces


def _write_plots(summary, traces, out: Path) -> list[Path]:
    from agents.plots import plot_comparison, plot_run
    from ramp_env.network import paper_network

    net = paper_network()
    storage_m = [float(r.queue_length_m(r.storage_veh)) for r in net.onramps]
    paths = [plot_comparison(summary, out / "comparison.png")]
    for (scen, pol), tr in traces.items():
        label = Path(pol).name  # a model folder's name, or the policy name
        paths += plot_run(tr, 0, net.segment_names, net.ramp_names, storage_m, out / "figures", f"{Path(scen).stem}_{label}")
    return paths


def cmd_compare(args: argparse.Namespace) -> int:
    from agents.evaluation import markdown_table, resolve_policy, summarize, write_results

    seeds = seed_ranges.parse_seeds(args.seeds)
    scenarios = [_check_scenario(s) for s in args.scenarios.split(",")]
    policies = args.policies.split(",")
    if "ppo" in policies:
        missing = [s for s in scenarios if not _ppo_available(s, resolve_policy)]
        if missing:
            print(f"ramp-env: note: no shipped PPO model for {missing}; comparing without 'ppo'", file=sys.stderr)
            policies = [p for p in policies if p != "ppo"]
    records, traces = _run_all(policies, scenarios, seeds, not args.no_progress, trace=True)
    summary = summarize(records)
    out = Path(args.out)
    paths = write_results(records, summary, out)
    np.savez_compressed(out / "traces.npz", **{f"{s}|{p}|{k}": v for (s, p), tr in traces.items() for k, v in tr.items()})
    plots = _write_plots(summary, {k: v for k, v in traces.items() if k[1] in ("no-metering", "alinea", "ip", "ppo")}, out)
    print(markdown_table(summary))
    print(f"wrote {', '.join(str(p) for p in paths.values())}, {out / 'traces.npz'} and {len(plots)} figures", file=sys.stderr)
    return 0


def _ppo_available(scenario: str, resolve) -> bool:
    try:
        resolve("ppo", scenario)
        return True
    except ValueError:
        return False


def cmd_evaluate(args: argparse.Namespace) -> int:
    from agents.evaluation import markdown_table, summarize, write_results

    seeds = seed_ranges.parse_seeds(args.seeds)
    scenario = _check_scenario(args.scenario)
    records, _ = _run_all(args.policy.split(","), [scenario], seeds, progress=not (args.json or args.no_progress), trace=False)
    if args.json:
        print(json.dumps(records))
        return 0
    summary = summarize(records)
    if args.out:
        write_results(records, summary, Path(args.out))
    print(markdown_table(summary))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from agents.training import train

    _check_scenario(args.scenario)
    env_options = {"action": args.action, "observation": args.observation, "congestion_penalty": args.congestion_penalty}
    out = train(args.scenario, args.timesteps, args.preset, args.out, seed=args.seed, eval_every_steps=args.eval_every,
                progress_bar=not args.no_progress, env_options=env_options)
    print(json.dumps(json.loads((out / "meta.json").read_text()), indent=2))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from agents.plots import plot_comparison, plot_learning_curves
    from ramp_env.task import EnvConfig

    res = Path(args.results)
    written = []
    if (res / "runs.json").is_file():
        summary = json.loads((res / "runs.json").read_text())["summary"]
        written.append(plot_comparison(summary, res / "comparison.png"))
        if (res / "traces.npz").is_file():
            data = np.load(res / "traces.npz")
            traces: dict = {}
            for key in data.files:
                scen, pol, k = key.split("|")
                traces.setdefault((scen, pol), {})[k] = data[key]
            written += _write_plots(summary, traces, res)
    curves = {p.parent.parent.name: p for p in sorted(res.glob("**/eval/evaluations.npz"))}
    if curves:
        written.append(plot_learning_curves(curves, EnvConfig().reward_scale, res / "learning_curves.png"))
    if not written:
        raise ValueError(f"{res}: no runs.json (from compare/evaluate --out) or eval/evaluations.npz (from train) found")
    print("\n".join(str(p) for p in written))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from agents.bench import env_report, simulator_report

    print(json.dumps({"simulator": simulator_report(args.seconds), "env": env_report(args.seconds, args.ppo_steps)}, indent=2))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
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
    ap = argparse.ArgumentParser(prog="ramp-env", description="Ramp-metering benchmark on a Godunov LWR motorway "
                                 "(Join, Abouaissa & Fliess 2021). Policies: no-metering, fixed-time, "
                                 "alinea-critical, alinea, pi-alinea, ip, mpc (model-predictive, privileged), "
                                 "oracle (hindsight optimum, non-causal), ppo (shipped model) or a PPO model folder.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("compare", help="every controller and the shipped PPO models on both scenarios (the main job)")
    p.add_argument("--seeds", default="0-19", help="test demand-day seeds, e.g. 0-19 or 1,2,3 (default 0-19; test range 0-99)")
    p.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated scenario names or TOML files")
    p.add_argument("--policies", default=",".join(DEFAULT_COMPARE_POLICIES), help="comma-separated policies")
    p.add_argument("--out", default="results", help="folder for runs.json, runs.csv, summary.md, figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("evaluate", help="evaluate policies on one scenario over seeds")
    p.add_argument("--policy", required=True, help="comma-separated controller names, 'mpc', 'oracle', 'ppo', "
                   "or PPO model folders")
    p.add_argument("--scenario", default="nominal", help="'nominal', 'lane-drop' or a scenario TOML file")
    p.add_argument("--seeds", default="0-9", help="demand-day seeds, e.g. 0-9 (test range 0-99)")
    p.add_argument("--json", action="store_true", help="print only a JSON list of run records "
                   "(tts veh h, ttd veh km, mean_speed km/h, queues veh, ...)")
    p.add_argument("--out", default=None, help="also write runs.json, runs.csv, summary.md here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("train", help="train PPO (stable-baselines3) on a scenario")
    p.add_argument("--scenario", default="nominal", help="'nominal', 'lane-drop' or a scenario TOML file")
    p.add_argument("--timesteps", type=int, default=2_000_000, help="environment steps (40 s signal cycles)")
    p.add_argument("--preset", default="fast", choices=("default", "fast"), help="SB3 defaults on 8 envs, or the batched preset")
    p.add_argument("--out", default="runs/ppo", help="output folder (model.zip, vecnormalize.pkl, meta.json, logs)")
    p.add_argument("--seed", type=int, default=0, help="training seed (policy init and training demand days)")
    p.add_argument("--eval-every", type=int, default=100_000, help="validation every this many timesteps")
    p.add_argument("--action", default="normalized", choices=("normalized", "seconds", "discrete"),
                   help="env action space: Box(-1, 1) onto [15, 29] s, Box(15, 29) s, or MultiDiscrete 1 s steps")
    p.add_argument("--observation", default="default", choices=("default", "rich"), help="env observation variant")
    p.add_argument("--congestion-penalty", type=float, default=0.0,
                   help="reward shaping: penalty per %% point of detector occupancy above critical, per cycle")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("plot", help="figures from a results folder (compare/evaluate --out) or training folders")
    p.add_argument("results", help="folder with runs.json/traces.npz, or with training runs (eval/evaluations.npz)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("bench", help="throughput benchmarks (JSON)")
    p.add_argument("--seconds", type=float, default=2.0, help="measuring time per case (s)")
    p.add_argument("--ppo-steps", type=int, default=0, help="also measure PPO training throughput with this many steps")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("simulate", help="simulate one day with fixed greens or no metering; print KPIs (JSON)")
    p.add_argument("--scenario", default="nominal", help="'nominal', 'lane-drop' or a scenario TOML file")
    p.add_argument("--network", default=None, help="network TOML file (default: the paper's motorway)")
    p.add_argument("--seed", type=int, default=None, help="demand-day seed (default: the nominal day)")
    p.add_argument("--green", type=float, default=None, help="fixed green in s per 40 s cycle (default: no metering)")
    p.add_argument("--capacity-drop", type=float, default=0.1, help="capacity drop, a fraction in [0, 1)")
    p.set_defaults(func=cmd_simulate)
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
