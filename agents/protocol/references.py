"""Shipped references of every suite task: dark signals, the best known plan, every shipped causal policy.

Per task (:data:`ramp_env.suite.TASKS`) and test day, ``ramp-env references`` runs every shipped
causal policy (:func:`shipped_policies`: the classical controllers, the tuned ones where their
parameters ship for the task's plant and scenario, ``mpc``, and ``ppo`` where a model ships), then
searches the day's **best known plan** (:func:`baselines.oracle.plan_days` with
:data:`SETUP`'s search), warm-started from the realised greens of exactly those policies (a fixed
set, so a new submission does not move the reference), and replays it in the env. The best known
plan is an upper bound on the optimum's TTS, not the optimum: a stronger search may lower it; the
per-day minimum over every computation is kept (:func:`merge_best`, it only improves).

Written to ``agents/protocol/data/references/<task>.json`` (the records as ``evaluate`` writes them, policy
``reference`` for the best known plan, the search, the days, the ramp-env version and the plant
fingerprint) and ``<task>_plan.npz`` (the plan's greens per day, cycle and ramp, s, and on a task with speed limits
its limits per day, cycle and gantry, km/h; float64 exactly as searched: rounding them, even to 0.1 s, can tip a plan that holds a merge just below its breakdown
flow into a breakdown; a whole cycle, 40 s, is dark), so that anyone can replay the reference
(:func:`replay_reference`). :func:`fingerprint` hashes what a reference depends on (the task's env
options, the network, scenario and plant configuration, and dark signals' TTS of one day); a test
fails when the shipped fingerprint no longer matches the code, i.e. when a plant change has
invalidated the references.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

import ramp_env
from agents import files, seeds as seed_ranges
from agents.actors import CLASSICAL, MTFC_CONTROLLERS, PLAN_KEYS, ReplayActor, plan_of
from agents.evaluation import run_task
from agents.protocol import DATA_DIR
from agents.registry import agent_kinds, resolve_policy
from agents.rollout import Policy, RunSpec, run_policy
from baselines.oracle import OracleParams, plan_task
from baselines.tuned import TUNED, is_available
from ramp_env.road.provenance import machine
from ramp_env.suite import TASKS, SuiteTask, context_key, get_task
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

#: Where score version 1's references ship (one JSON and one plan file per task).
REFERENCES_DIR = DATA_DIR / "references"
#: Where ``ramp-env references`` writes by default (the shipped files change only with ``--update-shipped``).
RESULTS_DIR = Path("results/references")
#: The data files' layout version (a change of layout, not of numbers).
FORMAT = 1
#: The policy name of the best known plan in the records.
REFERENCE = "reference"
#: The dark-signal policy every score is measured from.
DARK = "no-metering"


@dataclass(frozen=True)
class ReferenceSetup:
    """The one place the reference computation is set: the test ``days`` (a seed range, the same
    for every task), the best-known-plan ``search`` (its budget: evaluations per day =
    ``search.search_evaluations`` + one per warm start), and the bootstrap of the score
    (docs/references_and_score.md): 4 seeds, because 2 -> 4 seeds still moved nominal's mean gain
    by 0.55 points on validation days and 4 -> 8 by 0.07-0.10 on three tasks; 20 days, about an
    hour for the 10 tasks on 2 cores (100 days would take about 5 h)."""

    days: str = "0-19"
    search: OracleParams = field(default_factory=lambda: OracleParams(
        popsize=32, generations=80, runs=2, seeds=4, start_margin=0.05, boundary="reflect"))
    bootstrap_resamples: int = 10_000
    bootstrap_seed: int = 0


SETUP = ReferenceSetup()


# ------------------------------------------------------------------ what the references depend on
#: Significant digits a float array keeps in a fingerprint: what defines a thing, not a CPU's last bits.
FINGERPRINT_DIGITS = 12
#: How far (relative) a recomputed TTS of a classical controller or a replayed plan may lie from the
#: stored one on a machine other than the one that stored it (measured Intel Xeon -> AMD EPYC by
#: scripts/recompute_shipped.py: at most 3e-15; a learned policy's float32 actions move more, see
#: :data:`agents.protocol.leaderboard.REPLAY_RTOL`).
RTOL_ELSEWHERE = 1e-9
#: How far (relative) dark signals' TTS on day 0 may move from the stored fingerprint's on another
#: machine (CPU maths in the last bits; docs/references_and_score.md, "Other machines").
DARK_TTS_RTOL = 1e-6


def canonical(obj: Any) -> Any:
    """A JSON-able, order-stable form of configs, networks and scenarios: a diagram as its
    definition (:attr:`ramp_env.road.diagrams.Diagram.definition`: a law and its parameters, or its
    samples' digest), not its tabulated speeds; other float arrays as their values to
    :data:`FINGERPRINT_DIGITS` significant digits; a dataclass field marked ``omit_at_default``
    (field metadata) left out where it is at its default."""
    if getattr(obj, "definition", ""):
        return {"__type__": type(obj).__name__, "definition": obj.definition,
                "vehicle_length_km": canonical(getattr(obj, "vehicle_length_km", None))}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        # a field added later that is at its default leaves the thing what it was (``omit_at_default``)
        return {"__type__": type(obj).__name__, **{f.name: canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                                                   if not (f.metadata.get("omit_at_default") and getattr(obj, f.name) == f.default)}}
    if isinstance(obj, np.ndarray):
        values = obj.ravel().tolist()
        text = json.dumps([f"{v:.{FINGERPRINT_DIGITS}g}" if isinstance(v, float) else v for v in values])
        return {"__array__": str(obj.dtype), "shape": list(obj.shape), "sha": hashlib.sha256(text.encode()).hexdigest()}
    if isinstance(obj, dict):
        return {str(k): canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [canonical(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return repr(float(obj))
    if isinstance(obj, (np.integer, int, bool, str)) or obj is None:
        return obj.item() if isinstance(obj, np.generic) else obj
    return repr(obj)


def _sha(obj: Any) -> str:
    return hashlib.sha256(json.dumps(canonical(obj), sort_keys=True).encode()).hexdigest()[:16]


def task_options(task: SuiteTask) -> dict[str, Any]:
    """``task``'s env options with its scenario and network files by name: their content is hashed
    apart (``network``, ``scenario``), and where they lie differs by checkout."""
    return {k: Path(v).name if k in ("scenario", "network") and str(v).endswith(".toml") else v
            for k, v in task.env_options().items()}


def fingerprint(task: SuiteTask) -> dict[str, Any]:
    """What a task's references depend on: the ramp-env version, hashes of the task's env options,
    of its network and scenario (their definitions: files' values, laws and samples, not a fit's
    last bits) and of its plant configuration, with ``sha`` over them; beside it, not hashed,
    dark signals' TTS on day 0 (veh h: a check that the plant's code still gives the same day,
    compared within :data:`DARK_TTS_RTOL` by :func:`fingerprint_mismatch`)."""
    cfg = EnvConfig(**task.env_options())
    network, scenario = cfg.network_and_scenario()
    if scenario.network is not None:  # the file's content is hashed as `network`; its absolute path varies by checkout
        scenario = dataclasses.replace(scenario, network=Path(scenario.network).name)
    records, _ = run_policy(resolve_policy(DARK, task.scenario), RunSpec(task.env_options()), [0])
    parts = {"ramp_env": ramp_env.__version__, "options": _sha(task_options(task)), "network": _sha(network),
             "scenario": _sha(scenario), "plant": _sha(cfg.sim_config())}
    return {**parts, "sha": hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16],
            "dark_tts_day0": float(records[0]["tts"])}


def fingerprint_mismatch(stored: dict[str, Any], now: dict[str, Any]) -> str | None:
    """Why a stored fingerprint does not describe the code's task now (the hashed parts that
    differ, or dark signals' day-0 TTS beyond :data:`DARK_TTS_RTOL`), or None where it does."""
    parts = [k for k in now if k not in ("sha", "dark_tts_day0") and stored.get(k) != now[k]]
    if parts or stored.get("sha") != now["sha"]:
        return f"{', '.join(parts) or 'sha'} differ ({stored.get('sha')} stored, {now['sha']} now)"
    dark = stored.get("dark_tts_day0")
    if not isinstance(dark, (int, float)) or abs(dark - now["dark_tts_day0"]) > DARK_TTS_RTOL * abs(now["dark_tts_day0"]):
        return f"dark signals' TTS on day 0 is {now['dark_tts_day0']!r} veh h now, {dark!r} stored"
    return None


# ------------------------------------------------------------------ the policies
def task_policy(name: str, task: SuiteTask) -> Policy:
    """``name`` as a policy on ``task`` (``ppo``: the model shipped for the task; ValueError where none ships)."""
    return resolve_policy(name, task.scenario, task=task.name)


def shipped_policies(task: SuiteTask) -> list[str]:
    """Every shipped causal policy of ``task``, the fixed warm-start set of its reference: the
    classical controllers (:data:`agents.actors.CLASSICAL`, the tuned ones where their
    parameters ship for the task's traffic context, :func:`ramp_env.suite.context_key`; with speed
    limits also the ``+mtfc`` ones), ``mpc``, and the registered agents that warm-start the references
    (:attr:`agents.registry.AgentKind.warm_start`: ``ppo``) where they run on the task."""
    context = context_key(EnvConfig(**task.env_options()))
    names = [p for p in CLASSICAL if p not in TUNED or is_available(p.removesuffix("-tuned"), context)]
    if task.options.get("vsl"):
        names += list(MTFC_CONTROLLERS)
    names.append("mpc")
    return names + [name for name, kind in agent_kinds().items()
                    if kind.warm_start and kind.unavailable(task.scenario, task.name) is None]


def replay_policy(plan: dict[str, np.ndarray], name: str = REFERENCE) -> Policy:
    """A non-causal policy replaying ``plan`` (:data:`PLAN_KEYS` -> (days, cycles, ...)) on the days run, in order."""
    return Policy(name, {}, lambda venv, seeds: ReplayActor(venv, plan), privileged=True, causal=False)


# ------------------------------------------------------------------ computing
def best_known_plan(task: SuiteTask, days: Sequence[int], warm: dict[str, np.ndarray], params: OracleParams,
                    warm_limits: dict[str, np.ndarray] | None = None):
    """The search's best plan (:class:`baselines.oracle.OracleResult`) of ``days`` of ``task`` from
    the realised greens ``warm`` (name -> (days, cycles, ramps) s) and, with speed limits, the
    realised limits ``warm_limits`` (name -> (days, cycles, gantries) km/h)."""
    venv = RampMeteringVectorEnv(len(days), **task.env_options())
    venv.reset(seed=[int(d) for d in days])
    return plan_task(venv.task, warm, params, day_keys=list(days), warm_limits=warm_limits)


def compute_task(task: SuiteTask, days: Sequence[int], setup: ReferenceSetup = SETUP,
                 progress: Callable[[str], None] | None = None) -> tuple[dict, dict[str, np.ndarray]]:
    """Every shipped policy's records on ``days`` of ``task``, the best known plan and its record;
    returns (the data file's content, the plan :data:`PLAN_KEYS` -> (days, cycles, ...))."""
    say = progress or (lambda msg: None)
    records, warm, warm_limits, wall = [], {}, {}, {}
    for name in shipped_policies(task):
        say(f"{task.name}: {name}")
        t0 = time.perf_counter()
        recs, trace = run_task(task_policy(name, task), task, days, trace=True)
        wall[name] = time.perf_counter() - t0
        records += recs
        warm[name] = np.swapaxes(trace["green_s"], 0, 1)
        if "speed_limit_kmh" in trace:
            warm_limits[name] = np.swapaxes(trace["speed_limit_kmh"], 0, 1)
    say(f"{task.name}: best known plan ({setup.search.search_evaluations} evaluations per day)")
    result = best_known_plan(task, days, warm, setup.search, warm_limits or None)
    wall["search"] = result.wall_s
    plan = plan_of(result)
    ref = run_task(replay_policy(plan), task, days)[0]
    for r, source in zip(ref, result.source):
        r["source"] = source
    records += ref
    data = {
        "format": FORMAT, "task": task.name, "env_options": canonical(task_options(task)), "days": [int(d) for d in days],
        "fingerprint": fingerprint(task), "machine": machine(), "search": dataclasses.asdict(setup.search),
        "policies": shipped_policies(task), "wall_s": wall, "records": records,
    }
    return data, plan


def merge_best(new: tuple[dict, dict[str, np.ndarray]], old: tuple[dict, dict[str, np.ndarray]] | None
               ) -> tuple[dict, dict[str, np.ndarray]]:
    """``new`` merged with the shipped ``old`` of the same fingerprint: on a day both hold, the
    reference of lower search objective (TTS + the storage penalty x veh h above storage) is kept
    (the reference only improves); a day only ``old`` holds is kept as it is, so days can be added
    (the wall times add up). ValueError, and nothing is dropped, when ``old`` has another
    fingerprint (its task, plant or version differ: its days are not comparable) or when its days
    were computed with other policies or another search (recompute them too)."""
    data, plan = new
    if old is None:
        return new
    old_data, old_plan = old
    why = fingerprint_mismatch(old_data["fingerprint"], data["fingerprint"])
    if why is not None:
        raise ValueError(f"{data['task']}: the stored references (days {seed_ranges.format_seeds(old_data['days'])}) "
                         f"were computed for another task definition or version ({why}); they are kept: write the new "
                         "ones elsewhere (--out DIR), or remove the old files to replace them")
    only_old = [d for d in old_data["days"] if d not in data["days"]]
    if only_old and (old_data["policies"] != data["policies"] or old_data["search"] != data["search"]):
        raise ValueError(f"{data['task']}: the shipped days {seed_ranges.format_seeds(only_old)} were computed with "
                         "other policies or another search: recompute them as well (--days covering them)")
    penalty = data["search"]["storage_penalty"]

    def objective(r: dict) -> float:
        return r["tts"] + penalty * r["excess"]

    old_ref = {r["seed"]: r for r in old_data["records"] if r["policy"] == REFERENCE}
    kept_old = {d for d in data["days"] if d in old_ref and objective(old_ref[d]) < objective(
        next(r for r in data["records"] if r["policy"] == REFERENCE and r["seed"] == d))}
    days = sorted({*data["days"], *only_old})
    from_old = set(only_old)
    records = [r for r in data["records"] if r["seed"] not in from_old and not (r["policy"] == REFERENCE and r["seed"] in kept_old)]
    records += [r for r in old_data["records"] if r["seed"] in from_old or (r["policy"] == REFERENCE and r["seed"] in kept_old)]
    order = {p: i for i, p in enumerate([*data["policies"], REFERENCE])}
    records.sort(key=lambda r: (order.get(r["policy"], len(order)), r["seed"]))
    merged_plan = {}
    for k in plan:
        rows = [old_plan[k][old_data["days"].index(d)] if d in from_old or d in kept_old else plan[k][data["days"].index(d)]
                for d in days]
        merged_plan[k] = np.stack(rows)
    wall = {k: data["wall_s"].get(k, 0.0) + (old_data["wall_s"].get(k, 0.0) if only_old else 0.0)
            for k in {*data["wall_s"], *(old_data["wall_s"] if only_old else ())}}
    mixed = old_data["machine"] != data["machine"] and (from_old or kept_old)
    machine_ = {"mixed": [old_data["machine"], data["machine"]]} if mixed else data["machine"]
    return {**data, "days": days, "records": records, "wall_s": wall, "machine": machine_}, merged_plan


def paths(name: str, directory: Path = REFERENCES_DIR) -> tuple[Path, Path]:
    """The data file and the plan file of task ``name``."""
    return directory / f"{name}.json", directory / f"{name}_plan.npz"


def write(data: dict, plan: dict[str, np.ndarray], directory: Path = REFERENCES_DIR, stem: str | None = None
          ) -> tuple[Path, Path]:
    """Write a task's references (JSON, and the plan: greens in s, limits in km/h, float64) as
    ``<stem>.json`` and ``<stem>_plan.npz`` (``stem`` default: the task's name), each file
    atomically (:mod:`agents.files`), the plan first: the JSON names the days the plan holds."""
    js, npz = paths(stem or data["task"], directory)
    files.write_npz(npz, days=np.asarray(data["days"], dtype=np.int64),
                    **{k: np.asarray(v, dtype=np.float64) for k, v in plan.items()})
    files.write_json(js, data)
    return js, npz


def read_pair(js: Path, npz: Path, fmt: int, missing: Callable[[], str]) -> tuple[dict, dict[str, np.ndarray]]:
    """A shipped JSON file and every array of its ``.npz``, checked: ValueError with the message
    ``missing()`` where the JSON is absent, and where its format is not ``fmt`` or the two files hold other days."""
    if not js.is_file():
        raise ValueError(missing())
    data = json.loads(js.read_text())
    if data.get("format") != fmt:
        raise ValueError(f"{js}: format {data.get('format')!r}, this code reads format {fmt}")
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    if list(arrays["days"]) != data["days"]:
        raise ValueError(f"{npz}: days differ from {js}")
    return data, arrays


def load(name: str, directory: Path = REFERENCES_DIR) -> tuple[dict, dict[str, np.ndarray]]:
    """A task's shipped references (its data, its plan :data:`PLAN_KEYS` -> (days, cycles, ...));
    ValueError naming the tasks that have them when this one has none."""
    js, npz = paths(name, directory)
    data, arrays = read_pair(js, npz, FORMAT, lambda: (
        f"no references for task {name!r} (no file {js}); shipped for: "
        f"{sorted(p.stem for p in directory.glob('*.json')) if directory.is_dir() else []}; "
        f"make them with `ramp-env references --tasks {name}`"))
    return data, {k: arrays[k] for k in PLAN_KEYS if k in arrays}


def shipped_tasks(directory: Path = REFERENCES_DIR) -> list[str]:
    """The tasks whose references ship, in :data:`ramp_env.suite.TASKS` order."""
    return [t for t in TASKS if paths(t, directory)[0].is_file()]


def replay_reference(name: str, days: Sequence[int] | None = None, directory: Path = REFERENCES_DIR) -> list[dict]:
    """The records of the shipped best known plan of task ``name`` replayed on ``days`` (default: all)."""
    data, plan = load(name, directory)
    days = data["days"] if days is None else [int(d) for d in days]
    rows = [data["days"].index(d) for d in days]
    return run_task(replay_policy({k: v[rows] for k, v in plan.items()}), name, days)[0]


def load_or_none(name: str, directory: Path) -> tuple[dict, dict[str, np.ndarray]] | None:
    """:func:`load`, or None where ``directory`` holds no references of ``name``."""
    return load(name, directory) if paths(name, directory)[0].is_file() else None


def store(new: tuple[dict, dict[str, np.ndarray]], directory: Path) -> tuple[Path, Path]:
    """Merge ``new`` into the references of its task in ``directory`` (:func:`merge_best`: a day's
    reference only improves, no day is dropped) under the folder's lock, and write them atomically."""
    with files.locked(directory):
        return write(*merge_best(new, load_or_none(new[0]["task"], directory)), directory)


def checkpoint_dir(name: str, out: Path) -> Path:
    """The folder of task ``name``'s finished days of an unfinished run into ``out``."""
    return Path(out) / f"{name}.days"


def checkpointed_days(name: str, out: Path) -> list[int]:
    """The finished days of task ``name``'s unfinished run into ``out`` (its :func:`checkpoint_dir`)."""
    return sorted(int(p.name[4:-5]) for p in checkpoint_dir(name, out).glob("day-*.json"))


def compute(names: Sequence[str], days: Sequence[int], setup: ReferenceSetup | None = None, out: Path = RESULTS_DIR,
            ship: bool = False, progress: Callable[[str], None] | None = None, ray: str | None = None
            ) -> list[tuple[Path, Path]]:
    """Compute the references of the tasks ``names`` (only those) on ``days``, one day at a time
    (with ``ray``, an address or ``"local"``: each day a Ray task, :mod:`agents.protocol.fanout`), each
    finished day checkpointed in :func:`checkpoint_dir` (a rerun of an interrupted run resumes
    there), then stored in ``out`` (:func:`store`) and, with ``ship``, in the package's
    :data:`REFERENCES_DIR`, each merged with what is there. A day's result does not depend on the
    other days computed with it (per-day search streams, batch-independent policies), so per-day
    checkpoints give the batch's numbers. ``setup``: default :data:`SETUP`. Returns the files written.
    A second run on the same ``out`` while this one runs is refused (:func:`agents.files.sole_run`)."""
    setup = setup or SETUP
    tasks = [get_task(n) for n in names]
    from_files = [str(t.source) for t in tasks if t.source is not None]
    if ship and from_files:
        raise ValueError(f"--update-shipped: {from_files} are task files: their references go to --out only")
    with files.sole_run(Path(out), "ramp-env references"):
        return _compute(tasks, days, setup, Path(out), ship, progress or (lambda msg: None), ray)


def _compute(tasks: Sequence[SuiteTask], days: Sequence[int], setup: ReferenceSetup, out: Path, ship: bool,
             say: Callable[[str], None], ray: str | None) -> list[tuple[Path, Path]]:
    """:func:`compute`'s run, under its output folder's :func:`~agents.files.sole_run`."""
    from agents.protocol import fanout

    todo = [(str(t.source) if t.source is not None else t.name, int(d), setup) for t in tasks for d in days
            if not _checkpointed(t, d, setup, checkpoint_dir(t.name, out), say)]

    def done(args: tuple, result: tuple[dict, dict[str, np.ndarray]]) -> None:
        write(*result, checkpoint_dir(result[0]["task"], out), f"day-{args[1]}")
        say(f"{result[0]['task']}: day {args[1]} done")

    fanout.run(_reference_day, todo, done, address=ray)
    written = []
    for task in tasks:
        parts = [load(f"day-{d}", checkpoint_dir(task.name, out)) for d in days]
        new = parts[0]
        for part in parts[1:]:
            new = merge_best(part, new)
        written.append(store(new, Path(out)))
        if ship:
            written.append(store(new, REFERENCES_DIR))
        shutil.rmtree(checkpoint_dir(task.name, out), ignore_errors=True)
    return written


def _checkpointed(task: SuiteTask, day: int, setup: ReferenceSetup, folder: Path, say: Callable[[str], None]) -> bool:
    """Whether day ``day`` of ``task`` lies in its checkpoint folder, of the same fingerprint, search and policies."""
    found = load_or_none(f"day-{day}", folder)
    if found is not None and found[0]["search"] == dataclasses.asdict(setup.search) and \
            found[0]["policies"] == shipped_policies(task) and \
            fingerprint_mismatch(found[0]["fingerprint"], fingerprint(task)) is None:
        say(f"{task.name}: day {day} from its checkpoint")
        return True
    return False


def _reference_day(task: str, day: int, setup: ReferenceSetup) -> tuple[dict, dict[str, np.ndarray]]:
    """Day ``day`` of a task's references (a job that may run in another process; ``task``: a suite name or a task file)."""
    found = get_task(task)
    return compute_task(found, [day], setup, lambda msg: None)


def parse_days(text: str | None) -> list[int]:
    """Test days from a seed range (default :data:`SETUP`'s); ValueError on validation or training days."""
    days = seed_ranges.parse_seeds(text or SETUP.days)
    if any(d >= 100 for d in days):
        raise ValueError(f"--days: references are for test days 0-99, got {text!r}")
    return days

