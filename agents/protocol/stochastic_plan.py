"""The demand-knowing stochastic plan: the "1" of score version 2 (docs/protocol.md).

A test case is a (demand day, draw) pair (the env's reset option ``draw``): the day fixes the
demand, the draw what a causal controller cannot know ahead (breakdown flows, the incident, sensor
noise and faults). Per day, the stochastic plan is the open-loop green schedule (and on a task
with speed limits, limits) that minimises the mean objective (TTS + the storage penalty) over
the day's :data:`PLAN_DRAWS`, sampled draws that are never test draws (a sample-average
approximation): it knows the day's demand, not its luck. It is searched by the oracle's CMA-ES
(:func:`baselines.oracle.plan_task` with ``draws``) from the realised schedules of the classical
controllers on those draws (a fixed set: the plan depends on no learning agent), then run on
every test draw of the day. Not an optimum: a policy that reacts well can score above it.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from agents import files
from agents.actors import CLASSICAL, MTFC_CONTROLLERS, PLAN_KEYS, ReplayActor, plan_of
from agents.evaluation import run_task
from agents.protocol import DATA_DIR
from agents.protocol.references import canonical, fingerprint, fingerprint_mismatch, read_pair, task_options
from agents.rollout import Policy
from baselines.oracle import OracleParams, OracleResult, plan_task
from baselines.tuned import TUNED, is_available
from ramp_env.road.provenance import machine
from ramp_env.suite import TASKS, SuiteTask, context_key, get_task
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: Where the grid references ship (one JSON and one plan file per task) and where a run writes by default.
GRID_DIR = DATA_DIR / "grid"
RESULTS_DIR = Path("results/grid")
#: The data files' layout version.
FORMAT = 2
#: The policy name of the stochastic plan in the records.
STOCHASTIC_PLAN = "stochastic-plan"
#: The draws the plan is optimised over (never a test draw: those are 0, 1, ...).
PLAN_DRAWS = tuple(range(1000, 1008))
#: The plan's search: 32 x 25 x 2 = 1 600 candidate plans per day, each run on the 8 draws.
SEARCH = OracleParams(popsize=32, generations=25, runs=2, seeds=1, start_margin=0.05, boundary="reflect")


def cases(days: Sequence[int], draws: Sequence[int]) -> tuple[list[int], list[int]]:
    """The (day, draw) grid, day-major, as the seeds and draws of :func:`agents.evaluation.run_task`."""
    return [int(d) for d in days for _ in draws], [int(k) for _ in days for k in draws]


def warm_policies(task: SuiteTask) -> list[str]:
    """The classical controllers whose realised schedules warm-start the plan on ``task``: those of
    :data:`agents.actors.CLASSICAL` whose parameters ship for its traffic context, and with
    speed limits the ``+mtfc`` ones."""
    context = context_key(EnvConfig(**task.env_options()))
    names = [p for p in CLASSICAL if p not in TUNED or is_available(p.removesuffix("-tuned"), context)]
    return names + (list(MTFC_CONTROLLERS) if task.options.get("vsl") else [])


def plan_days(task: SuiteTask, days: Sequence[int], search: OracleParams = SEARCH, plan_draws: Sequence[int] = PLAN_DRAWS,
              scenario_overrides: Mapping[str, Any] | None = None,
              optimizer: str = "cmaes") -> tuple[dict[str, np.ndarray], OracleResult]:
    """The stochastic plans of ``days`` of ``task``: (plan :data:`agents.actors.PLAN_KEYS` ->
    (days, cycles, ...), the search's result). A day's plan does not depend on the other days
    searched with it (per-day search streams, batch-independent controllers). ``scenario_overrides``:
    the reset option ``scenario`` of every run (warm starts and search), None: the task as it is;
    ``optimizer``: the search's CMA-ES (:data:`baselines.oracle.OPTIMIZERS`)."""
    seeds, draws = cases(days, plan_draws)
    k = len(plan_draws)
    warm, warm_limits = {}, {}
    for name in warm_policies(task):
        _, trace = run_task(name, task, seeds, trace=True, draws=draws, scenario_overrides=scenario_overrides)
        per_day = lambda series: np.swapaxes(series, 0, 1).reshape(len(days), k, series.shape[0], -1)  # noqa: E731
        greens = per_day(trace["green_s"])
        limits = per_day(trace["speed_limit_kmh"]) if "speed_limit_kmh" in trace else None
        for j, draw in enumerate(plan_draws):
            warm[f"{name}@{draw}"] = greens[:, j]
            if limits is not None:
                warm_limits[f"{name}@{draw}"] = limits[:, j]
    venv = RampMeteringVectorEnv(len(seeds), **task.env_options())
    venv.reset(seed=seeds, options={"draw": draws, **({"scenario": dict(scenario_overrides)} if scenario_overrides else {})})
    result = plan_task(venv.task, warm, search, day_keys=list(days), warm_limits=warm_limits or None, draws=k,
                       optimizer=optimizer)
    return plan_of(result), result


def replay_on_draws(plan: dict[str, np.ndarray], n_draws: int, name: str = STOCHASTIC_PLAN) -> Policy:
    """A non-causal policy replaying each day's plan on ``n_draws`` consecutive cases (the grid's day-major order)."""
    per_case = {key: np.repeat(v, n_draws, axis=0) for key, v in plan.items()}
    return Policy(name, {}, lambda venv, seeds: ReplayActor(venv, per_case), privileged=True, causal=False)


def compute_day(task: SuiteTask, day: int, draws: Sequence[int], extra: Sequence[str] = (),
                search: OracleParams = SEARCH, plan_draws: Sequence[int] = PLAN_DRAWS
                ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Day ``day`` of ``task`` on the test ``draws``: the stochastic plan, and the records of it,
    of every :func:`warm_policies` controller (dark signals included) and of the ``extra``
    policies on each (day, draw); returns (the data, the plan :data:`PLAN_KEYS` -> (1, cycles, ...))."""
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    plan, result = plan_days(task, [day], search, plan_draws)
    wall[STOCHASTIC_PLAN] = time.perf_counter() - t0
    seeds, case_draws = cases([day], draws)
    records = []
    for name in [*warm_policies(task), *extra, STOCHASTIC_PLAN]:
        t0 = time.perf_counter()
        policy = replay_on_draws(plan, len(draws)) if name == STOCHASTIC_PLAN else name
        records += run_task(policy, task, seeds, draws=case_draws)[0]
        wall[name] = wall.get(name, 0.0) + time.perf_counter() - t0
    data = {"format": FORMAT, "task": task.name, "env_options": canonical(task_options(task)), "days": [int(day)],
            "draws": [int(d) for d in draws], "fingerprint": fingerprint(task), "machine": machine(),
            "search": dataclasses.asdict(search), "plan_draws": [int(d) for d in plan_draws],
            "policies": [*warm_policies(task), *extra], "plan_objective": [float(result.objective[0])],
            "wall_s": wall, "records": records}
    return data, plan


def paths(stem: str, directory: Path) -> tuple[Path, Path]:
    """The data file and the plan file ``<stem>.json``, ``<stem>_plan.npz`` in ``directory``."""
    return Path(directory) / f"{stem}.json", Path(directory) / f"{stem}_plan.npz"


def shipped_tasks(directory: Path = GRID_DIR) -> list[str]:
    """The tasks whose grid references lie in ``directory``, in :data:`ramp_env.suite.TASKS` order."""
    return [t for t in TASKS if paths(t, directory)[0].is_file()]


#: The KPIs a grid reference keeps per policy and case (float64, in the plan file): TTS (veh h), the
#: veh h of ramp queue above storage, TTD (veh km), mean speed (km/h). The full records of 12
#: policies x 2 560 cases would be 18 MB of JSON a task.
RECORD_KEYS = ("tts", "excess", "ttd", "mean_speed")


def write(data: dict, plan: dict[str, np.ndarray], directory: Path, stem: str | None = None) -> None:
    """Write grid references atomically: the plan and the records' :data:`RECORD_KEYS` as arrays
    (policies, days, draws) first, then the JSON (everything else; it names the days the arrays hold)."""
    js, npz = paths(stem or data["task"], directory)
    names = [*data["policies"], STOCHASTIC_PLAN]
    at = {(r["policy"], r["seed"], r["draw"]): r for r in data["records"]}
    kpis = {f"kpi_{k}": np.array([[[at[(p, d, w)][k] for w in data["draws"]] for d in data["days"]] for p in names], np.float64)
            for k in RECORD_KEYS}
    files.write_npz(npz, days=np.asarray(data["days"], dtype=np.int64), **kpis,
                    **{k: np.asarray(v, np.float64) for k, v in plan.items()})
    files.write_json(js, {**{k: v for k, v in data.items() if k != "records"}, "record_keys": list(RECORD_KEYS)})


def load(stem: str, directory: Path = GRID_DIR) -> tuple[dict, dict[str, np.ndarray]]:
    """Grid references ``stem`` of ``directory`` (their records rebuilt from the arrays: policy, task,
    seed, draw and :data:`RECORD_KEYS`); ValueError naming the tasks that have them when it has none."""
    js, npz = paths(stem, directory)
    data, arrays = read_pair(js, npz, FORMAT, lambda: (
        f"no grid references {stem!r} in {directory} (have: "
        f"{sorted(p.stem for p in Path(directory).glob('*.json') if p.stem != 'protocol') if Path(directory).is_dir() else []}); "
        f"make them with `ramp-env references --grid --tasks {stem}`"))
    kpis = {k: arrays[f"kpi_{k}"] for k in data["record_keys"]}
    plan = {k: arrays[k] for k in PLAN_KEYS if k in arrays}
    data["records"] = [{"policy": p, "task": data["task"], "seed": d, "draw": w,
                        **{k: float(kpis[k][i, j, m]) for k in kpis}}
                       for i, p in enumerate([*data["policies"], STOCHASTIC_PLAN])
                       for j, d in enumerate(data["days"]) for m, w in enumerate(data["draws"])]
    return data, plan


def join(parts: Sequence[tuple[dict, dict[str, np.ndarray]]]) -> tuple[dict, dict[str, np.ndarray]]:
    """Days computed apart (same task, draws, search and policies) as one data file and plan, days sorted;
    ValueError where they differ or repeat a day."""
    parts = sorted(parts, key=lambda p: p[0]["days"][0])
    first = parts[0][0]
    for data, _ in parts[1:]:
        for key in ("task", "draws", "search", "plan_draws", "policies"):
            if data[key] != first[key]:
                raise ValueError(f"grid references of {first['task']}: days {first['days']} and {data['days']} differ in {key}")
    days = [d for data, _ in parts for d in data["days"]]
    if len(set(days)) != len(days):
        raise ValueError(f"grid references of {first['task']}: a day appears twice in {days}")
    wall: dict[str, float] = {}
    for data, _ in parts:
        for k, v in data["wall_s"].items():
            wall[k] = wall.get(k, 0.0) + v
    machines = [p[0]["machine"] for p in parts]
    data = {**first, "days": days, "plan_objective": [v for p, _ in parts for v in p["plan_objective"]], "wall_s": wall,
            "machine": machines[0] if all(m == machines[0] for m in machines) else {"mixed": machines},
            "records": [r for p, _ in parts for r in p["records"]]}
    plan = {k: np.concatenate([p[1][k] for p in parts]) for k in parts[0][1]}
    return data, plan


def compute(names: Sequence[str], days: Sequence[int], draws: Sequence[int], out: Path = RESULTS_DIR,
            extra: Sequence[str] = (), progress: Callable[[str], None] | None = None,
            search: OracleParams = SEARCH, plan_draws: Sequence[int] = PLAN_DRAWS,
            ray: str | None = None) -> list[Path]:
    """The grid references of the tasks ``names`` on ``days`` x ``draws``, one day at a time (with
    ``ray``, an address or ``"local"``: each day a Ray task, :mod:`agents.protocol.fanout`), each finished
    day checkpointed in ``<out>/<task>.days/`` (a rerun resumes there; a checkpoint of another
    fingerprint, draws, policies or search is recomputed), then joined into ``<out>/<task>.json``
    and ``_plan.npz``. Returns the data files written. A second run on the same ``out`` while this
    one runs is refused (:func:`agents.files.sole_run`)."""
    with files.sole_run(Path(out), "ramp-env references --grid"):
        return _compute([get_task(n) for n in names], days, draws, Path(out), extra, progress or (lambda msg: None),
                        search, plan_draws, ray)


def _compute(tasks: Sequence[SuiteTask], days: Sequence[int], draws: Sequence[int], out: Path, extra: Sequence[str],
             say: Callable[[str], None], search: OracleParams, plan_draws: Sequence[int], ray: str | None) -> list[Path]:
    """:func:`compute`'s run, under its output folder's :func:`~agents.files.sole_run`."""
    from agents.protocol import fanout

    todo = []
    for task in tasks:
        now, folder = fingerprint(task), Path(out) / f"{task.name}.days"
        for day in days:
            found = load(f"day-{day}", folder) if paths(f"day-{day}", folder)[0].is_file() else None
            if found is not None and found[0]["draws"] == list(draws) and found[0]["policies"] == [*warm_policies(task), *extra] \
                    and found[0]["search"] == dataclasses.asdict(search) and found[0]["plan_draws"] == list(plan_draws) \
                    and fingerprint_mismatch(found[0]["fingerprint"], now) is None:
                say(f"{task.name}: day {day} from its checkpoint")
            else:
                todo.append((task.name, int(day), list(draws), list(extra), search, list(plan_draws)))

    def done(args: tuple, result: tuple[dict, dict[str, np.ndarray]]) -> None:
        write(*result, Path(out) / f"{args[0]}.days", f"day-{args[1]}")
        say(f"{args[0]}: day {args[1]} done")

    fanout.run(_day, todo, done, address=ray)
    written = []
    for task in tasks:
        folder = Path(out) / f"{task.name}.days"
        write(*join([load(f"day-{d}", folder) for d in days]), Path(out))
        written.append(paths(task.name, Path(out))[0])
    return written


def _day(name: str, day: int, draws: list[int], extra: list[str], search: OracleParams, plan_draws: list[int]):
    """One day of :func:`compute` (a job that may run in another process)."""
    return compute_day(get_task(name), day, draws, extra, search, plan_draws)


def ship(name: str, out: Path, directory: Path = GRID_DIR) -> list[Path]:
    """Copy task ``name``'s grid references from ``out`` into the shipped ``directory``; ValueError,
    and nothing written, where shipped ones of other days, draws or records exist (they are the
    frozen protocol's: remove them by hand to replace them)."""
    data, plan = load(name, out)
    js, _ = paths(name, directory)
    if js.is_file():
        old = load(name, directory)[0]
        if (old["days"], old["draws"], old["records"]) != (data["days"], data["draws"], data["records"]):
            raise ValueError(f"{js} exists with other days, draws or records: the shipped grid references are kept "
                             "(remove the file by hand to replace it)")
    write(data, plan, directory)
    return list(paths(name, directory))
