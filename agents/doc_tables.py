"""The documentation site's generated tables (``docs/``), from the code they describe.

Each generator returns a MyST Markdown snippet; :data:`GENERATED` names them, and the site's build
(``docs/conf.py``) writes every one to ``docs/_generated/<name>.md`` for the pages to include, so a
page never carries a hand-typed copy of a table the code holds:

* ``options``: the env options, from the :class:`ramp_env.task.config.EnvConfig` dataclass (type, default)
  and its fields' metadata (unit, allowed values, meaning: :mod:`ramp_env.options`);
* ``observation-default``, ``observation-rich``: the observation entries, from ``observation_layout()``;
* ``actions``: the action kinds, from :data:`ramp_env.task.actions.ACTION_TYPES` (space, parameters);
* ``info``: the info keys, from :data:`ramp_env.task.info.ENTRIES` and :data:`INFO`;
* ``tasks``, ``leaderboard``: the suite's tasks, from :data:`ramp_env.suite.TASKS`.

``tests/test_docs.py`` fails when an option, action kind, observation entry or info key is missing
from these pages or described by none of the tables here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
import importlib
from typing import Any, Callable

from ramp_env.task.actions import ACTION_TYPES
from ramp_env.task.info import ENTRIES
from ramp_env.options import spec_of
from ramp_env.suite import TASKS
from ramp_env.task.config import EnvConfig


#: Unit and meaning of every info key: the entries of :data:`ramp_env.task.info.ENTRIES`, then the keys the
#: faces add after a step (``tts``, ``cost``) and at the episode's end (``kpis``).
INFO: dict[str, tuple[str, str]] = {
    "time_h": ("h", "time of day at the cycle's end"),
    "occupancy_pct": ("%", "detector occupancy at each segment's entry (noisy with `sensor_noise`)"),
    "speed_kmh": ("km/h", "detector speed"),
    "flow_vehph": ("veh/h", "detector flow"),
    "ramp_demand_vehph": ("veh/h", "measured arrivals at each ramp"),
    "ramp_flow_vehph": ("veh/h", "flow out of each ramp"),
    "queue_veh": ("veh", "ramp queue"),
    "queue_m": ("m", "ramp queue length"),
    "green_s": ("s", "applied green of the cycle"),
    "override": ("—", "True where the queue override gave the full cycle"),
    "detector_fault": ("—", "per segment, True where the station's reading is flagged as faulty (held); only with `sensor_faults`"),
    "speed_limit_kmh": ("km/h", "per gantry, the limit shown in the cycle; only with `vsl`"),
    "rain_capacity_loss": ("share", "the capacity share the rain took in the cycle just run (0 when dry); only on a scenario with weather"),
    "rain_forecast": ("h, h, share", "the day's forecast rain spell: start, end (h of day), capacity share; only on a scenario with weather"),
    "snow_capacity_loss": ("share", "the capacity share the snow took in the cycle just run (0 when dry); only on a scenario with snow"),
    "snow_forecast": ("h, h, share", "the day's forecast snow spell: start, end (h of day), capacity share; only on a scenario with snow"),
    "day_type": ("—", "the day's type, one-hot over workday, holiday, event; only on a scenario with a calendar"),
    "event_start_h": ("h", "a planned event's published start (h of day; 0 without one); only on a scenario with a calendar"),
    "work_zone_plan": ("—, h, share", "the day's published lane closure: segment index, pick-up (h of day), capacity share it takes; "
                       "only on a scenario with roadworks"),
    "work_zone_loss": ("share", "the capacity share the lane closure took in the cycle just run (0 once lifted; at reset the "
                       "published one); only on a scenario with roadworks"),
    "origin_queue_veh": ("veh", "queue at the mainline origin (no vehicle is dropped)"),
    "vehicles": ("veh", "vehicles now in cells and queues"),
    "entered": ("veh", "vehicles entered since reset"),
    "exited": ("veh", "vehicles exited since reset"),
    "tts": ("veh·h", "total time spent in the cycle (after a step)"),
    "cost": ("veh·h", "queue above storage in the cycle, for constrained RL (after a step)"),
    "kpis": ("—", "the episode's KPIs, `ramp_env.plants.kpis` (`tts_vehh`, `ttd_vehkm`, `mean_speed_kmh`, ...; last step only)"),
}
INFO_KINDS = {"segment": "per segment", "ramp": "per ramp", "scalar": "scalar"}


def table(header: tuple[str, ...], rows: list[tuple]) -> str:
    """A Markdown table; ``|`` inside a cell escaped."""
    def cell(x) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def options_table() -> str:
    """Every env option: name, type and default, unit, allowed values and meaning, from the
    :class:`ramp_env.task.config.EnvConfig` dataclass and its fields' :class:`ramp_env.options.OptionSpec`."""
    missing = [f.name for f in dataclasses.fields(EnvConfig) if spec_of(f) is None]
    if missing:
        raise ValueError(f"env option(s) {missing} have no OptionSpec: declare them with ramp_env.options.option or forward")
    rows = []
    for f in dataclasses.fields(EnvConfig):
        spec = spec_of(f)
        rows.append((f"`{f.name}`", f"`{f.type}` = `{f.default!r}`", spec.unit, spec.allowed_text(), spec.doc))
    return table(("option", "type = default", "unit", "allowed", "meaning"), rows)


def observation_table(observation: str, history_cycles: int = 1) -> str:
    """The observation entries of ``observation`` on the paper's motorway, from ``observation_layout()``."""
    from ramp_env.envs.env import RampMeteringEnv

    task = RampMeteringEnv(observation=observation, history_cycles=history_cycles).task
    rows = [(i, f"`{e.name}`", e.feature, e.kind, e.subject or "—") for i, e in enumerate(task.observation_records())]
    return table(("index", "entry", "feature", "kind", "subject"), rows)


def actions_table() -> str:
    """Every action kind: its name, its space on the paper's motorway, its parameters and what it does."""
    from ramp_env.envs.env import RampMeteringEnv

    rows = []
    for name, cls in ACTION_TYPES.items():
        doc = " ".join((cls.__doc__ or "").split())
        if not doc:
            raise ValueError(f"action kind {name!r} ({cls.__name__}) has no docstring")
        params = ", ".join(f"`{f.name}={f.default!r}`" for f in dataclasses.fields(cls.params_class)) or "—"
        space = RampMeteringEnv(action=name).action_space
        rows.append((f"`{name}`", f"`{space}`", params, doc))
    return table(("kind", "space", "parameters", "what it sets"), rows)


def info_table() -> str:
    """Every info key: name, shape (per segment, per ramp, scalar), unit, meaning."""
    kinds = dict(ENTRIES) | {"detector_fault": "segment", "speed_limit_kmh": "per gantry", "rain_capacity_loss": "scalar",
                             "rain_forecast": "3 values", "snow_capacity_loss": "scalar", "snow_forecast": "3 values",
                             "day_type": "3 values", "event_start_h": "scalar",
                             "work_zone_plan": "3 values", "work_zone_loss": "scalar", "tts": "scalar", "cost": "scalar", "kpis": "dict"}
    missing = [k for k in kinds if k not in INFO]
    if missing:
        raise ValueError(f"info key(s) {missing} have no entry in agents.doc_tables.INFO")
    rows = [(f"`{k}`", INFO_KINDS.get(kind, kind), *INFO[k]) for k, kind in kinds.items()]
    return table(("key", "shape", "unit", "meaning"), rows)


def informed_tuning_table(context: str) -> str:
    """The tuned controllers of a task with more than detectors to read (weather, a calendar, roadworks), blind
    and with a setpoint schedule: their tuned knobs and mean TTS (veh h) on the tuning days at the
    defaults and tuned, from the shipped files."""
    from baselines.tuned import TUNABLE, is_available, load_tuned

    rows = []
    for policy in TUNABLE:
        if not is_available(policy, context):
            continue
        d = load_tuned(policy, context)
        knobs = ", ".join(f"{k} {v:.4g}" for k, v in d["params"].items())
        rows.append((f"`{policy}-tuned`", knobs, f"{d['objective_default_vehh']:.1f}", f"{d['objective_tuned_vehh']:.1f}",
                     d["validation_days"]))
    return table(("controller", "tuned knobs", "mean TTS at the defaults (veh·h)", "tuned (veh·h)", "tuning days"), rows)


def tasks_table() -> str:
    """The suite's tasks: name, Gymnasium id, options, scoring, what each tests, its sizing rule."""
    rows = [(f"`{t.name}`", f"`{t.env_id}`", ", ".join(f"`{k}={v!r}`" for k, v in t.options.items()),
             "do no harm" if t.do_no_harm else "share of the reference's gain", t.tests, t.sizing) for t in TASKS.values()]
    return table(("task", "id", "options", "scored as", "tests", "sizing"), rows)


def leaderboard_table() -> str:
    """The leaderboard: every shipped policy's score per task, from the shipped references
    and the verified submissions (:func:`agents.protocol.leaderboard.leaderboard_rows`; no runs but the
    submissions' checks, no figure typed by hand; a submission that fails its check is named)."""
    from agents.protocol.leaderboard import leaderboard_rows
    from agents.protocol.references import shipped_tasks
    from agents.protocol.score import markdown

    tasks = shipped_tasks()
    if not tasks:
        return "No references ship yet: `ramp-env references --tasks all` makes them.\n"
    missing = [t for t in TASKS if t not in tasks]
    note = (f"\n\nNo references ship yet for {', '.join(f'`{t}`' for t in missing)}." if missing else "")
    rows, left_out = leaderboard_rows(tasks)
    note += "".join(f"\n\nLeft out: `{why}`." for why in left_out)
    return markdown(rows, cis_apart=True) + note + "\n"


def references_table() -> str:
    """Per task with shipped references: its days, warm-start policies, what the computation took
    (s, the files' ``wall_s``), dark signals' mean TTS, the room (the best known plan's gain, % of
    dark signals' TTS, paired bootstrap 95 % CI) and how it is scored."""
    import json

    from agents.protocol.leaderboard import leaderboard_rows
    from agents.protocol.references import REFERENCE, paths, shipped_tasks
    from agents.seeds import format_seeds

    tasks = shipped_tasks()
    if not tasks:
        return "No references ship yet: `ramp-env references --tasks all` makes them.\n"
    refs = {r["task"]: r for r in leaderboard_rows(tasks)[0] if r["policy"] == REFERENCE}
    rows = []
    for name in tasks:
        data, r = json.loads(paths(name)[0].read_text()), refs[name]
        lo, hi = r["reference_gain_pct_ci95"]
        rows.append((f"`{name}`", format_seeds(data["days"]), len(data["policies"]), f"{data['wall_s']['search']:.0f}",
                     f"{sum(data['wall_s'].values()):.0f}", f"{r['dark_tts']:.0f}",
                     f"{r['reference_gain_pct']:.1f} [{lo:.1f}, {hi:.1f}]",
                     "do no harm" if r["do_no_harm"] else "share of the gain"))
    return table(("task", "test days", "warm-start policies", "search (s)", "all (s)", "dark signals' TTS (veh·h)",
                  "room: best known plan's gain, % [95 % CI]", "scored as"), rows)


#: The speed-limit comparisons on the suite's test days: (label, (task, policy), (task, policy)) per
#: speed-limit task, the second pair what the first is compared with.
VSL_COMPARISONS = {
    "nominal-vsl": (("best known plan with limits − without", ("nominal-vsl", "reference"), ("nominal", "reference")),
                    ("`hero+mtfc` − `hero`", ("nominal-vsl", "hero+mtfc"), ("nominal-vsl", "hero")),
                    ("`alinea+mtfc` − `alinea`", ("nominal-vsl", "alinea+mtfc"), ("nominal-vsl", "alinea")),
                    ("`mpc` with limits − without", ("nominal-vsl", "mpc"), ("nominal", "mpc")),
                    ("PPO with limits − PPO without (`agents/models/nominal`)", ("nominal-vsl", "ppo"), ("nominal", "ppo")),
                    ("PPO with limits − `hero-tuned`", ("nominal-vsl", "ppo"), ("nominal-vsl", "hero-tuned"))),
    "lane-drop-vsl": (("best known plan with limits − without", ("lane-drop-vsl", "reference"), ("lane-drop", "reference")),
                      ("`hero+mtfc` − `hero`", ("lane-drop-vsl", "hero+mtfc"), ("lane-drop-vsl", "hero")),
                      ("`alinea+mtfc` − `alinea`", ("lane-drop-vsl", "alinea+mtfc"), ("lane-drop-vsl", "alinea")),
                      ("`mpc` with limits − without", ("lane-drop-vsl", "mpc"), ("lane-drop", "mpc"))),
}


def vsl_suite_table() -> str:
    """Paired TTS differences (veh·h, mean ± 95 % CI across the shared test days) of the speed-limit
    comparisons :data:`VSL_COMPARISONS`, from the shipped references."""
    from agents.protocol.references import load, shipped_tasks
    from agents.statistics import mean_ci

    shipped = set(shipped_tasks())
    rows = []
    for vsl_task, comparisons in VSL_COMPARISONS.items():
        for label, a, b in comparisons:
            if not {a[0], b[0]} <= shipped:
                continue
            tts = {t: {(r["policy"], r["seed"]): r["tts"] for r in load(t)[0]["records"]} for t in {a[0], b[0]}}
            days = sorted(d for (p, d) in tts[a[0]] if p == a[1] and (b[1], d) in tts[b[0]])
            if not days:
                continue
            mean, ci = mean_ci([tts[a[0]][(a[1], d)] - tts[b[0]][(b[1], d)] for d in days])
            rows.append((f"`{vsl_task}`", label, f"{mean:+.1f} ± {ci:.1f}", len(days)))
    return table(("task", "comparison", "ΔTTS (veh·h)", "days"), rows)


#: The rows of docs/vsl.md's Hegyi table: label -> the runs (metering, metering + VSL) of
#: ``scripts/hegyi_vsl_benchmark.py`` (None: not run).
HEGYI_ROWS = {"none": ("no-control", None), "alinea / alinea+mtfc": ("alinea", "alinea+mtfc"),
              "mpc (replan 320 s, CMA-ES 16 × 8)": ("mpc metering", "mpc metering+vsl"),
              "mpc, dark signals allowed (rate up to 1)": ("mpc-dark metering", "mpc-dark metering+vsl"),
              "oracle (600 s blocks)": ("oracle metering", "oracle metering+vsl"),
              "oracle (360 s blocks)": ("oracle-360s metering", "oracle-360s metering+vsl")}
HEGYI_FILE = Path(__file__).resolve().parents[1] / "docs" / "hegyi_vsl.json"


def hegyi_vsl_table() -> str:
    """docs/vsl.md's Hegyi benchmark (``hegyi2005``, METANET, one deterministic day): TTS (veh·h) of
    each controller without control, with metering, with metering + VSL, from the shipped
    ``docs/hegyi_vsl.json`` (``python scripts/hegyi_vsl_benchmark.py --out docs/hegyi_vsl.json``),
    and the machine it was run on."""
    import json

    data = json.loads(HEGYI_FILE.read_text())
    tts = {r["run"]: r["tts_vehh"] for r in data["runs"]}
    cell = (lambda run: "—" if run is None or run not in tts else f"{tts[run]:.1f}")  # noqa: E731
    rows = [("none", cell("no-control"), "—", "—")]
    rows += [(label, "—", cell(m), cell(v)) for label, (m, v) in HEGYI_ROWS.items() if label != "none"]
    m = data["machine"]
    gain = tts["mpc metering+vsl"] - tts["mpc metering"]
    return (table(("controller", "no control", "metering", "metering + VSL"), rows)
            + f"\nRun on {m['cpu']} (numpy {m['numpy']}, numba {m['numba']}); mpc's VSL gain there: {gain:+.1f} veh·h "
              f"({100 * gain / tts['mpc metering']:+.1f} %).\n")


def toml_schema(module: Any) -> str:
    """The TOML schema block of a loader module's docstring (after ``... schema ...::``), as a fenced block."""
    doc = module.__doc__ or ""
    body = doc.split("::\n", 1)[1]
    lines = []
    for line in body.splitlines()[1:]:
        if line and not line.startswith("    "):
            break
        lines.append(line[4:])
    return "```text\n" + "\n".join(lines).strip("\n") + "\n```\n"


def task_file_table() -> str:
    """A task file's keys (:data:`ramp_env.suite.TASK_FILE_KEYS`), what each holds."""
    from ramp_env.suite import TASK_FILE_KEYS

    return table(("key", "what it holds"), [(f"`{k}`", v) for k, v in TASK_FILE_KEYS.items()])


#: Issue 26's bar on a task with room: score and paired TTS change against the best classical.
AGENT_TARGET_SCORE, AGENT_TARGET_CHANGE_PCT = 0.7, -3.0


def agents_table() -> str:
    """Per task: the best shipped agent (the registered ones, :func:`agents.registry.agent_kinds`;
    by score, by ΔTTS on a do-no-harm task), the best causal classical controller
    on the same test days, the paired TTS change of the agent against it (%, 95 % CI) and whether
    the agents' bar is met, from the shipped references and submissions."""
    from agents.protocol.references import load, shipped_tasks
    from agents.protocol.leaderboard import shipped_records
    from agents.protocol.score import best_classical, by_policy, cell, paired_change_pct, score_records, training_note
    from agents.registry import agent_kinds

    rows = []
    for name in shipped_tasks():
        data = load(name)[0]
        records, days = shipped_records(name), data["days"]
        agents = [p for p in agent_kinds() if any(r["policy"] == p for r in records)]
        classical = best_classical(records, days)
        classical_cell = f"`{classical}` {cell(score_records(records, data, [classical])[0])}"
        if not agents:
            rows.append((f"`{name}`", "—", "", classical_cell, "", "no agent"))
            continue
        scored = score_records(records, data, agents)
        key = (lambda r: r["delta_tts_pct"]) if scored[0]["do_no_harm"] else (lambda r: r["score"])
        best = max(scored, key=key)
        change, (lo, hi) = paired_change_pct(by_policy(records, best["policy"], days), by_policy(records, classical, days))
        if best["do_no_harm"]:
            met = best["delta_tts_pct"] >= -0.5
        else:
            met = best["score"] >= AGENT_TARGET_SCORE and hi < 0 and change <= AGENT_TARGET_CHANGE_PCT
        rows.append((f"`{name}`", f"`{best['policy']}` {cell(best)}", training_note(best["policy"], [name]),
                     classical_cell, f"{change:+.1f} [{lo:+.1f}, {hi:+.1f}]", "yes" if met else "no"))
    return table(("task", "best agent: score [95 % CI] (ΔTTS % on do-no-harm tasks)", "its training (2 cores)",
                  "best causal classical, same days", "agent vs classical: paired ΔTTS % [95 % CI]",
                  "bar met (≥ 0.7 and ≤ −3 %; do no harm ≥ −0.5 %)"), rows)


#: Issue 36's bar under score 2: the best agent's paired difference against the task's best classical
#: controller must have its upper 95 % end below this (% of dark signals' TTS), and on a do-no-harm task
#: its TTS change against dark signals must be at least ``-AGENT_V2_LIMIT_PCT``.
AGENT_V2_LIMIT_PCT = 0.5


#: Each task's agent for issue 36's bar, chosen on validation cases no agent's selection used
#: (``python scripts/agent_selection.py --write``).
AGENT_SELECTION_FILE = Path(__file__).resolve().parents[1] / "docs" / "agent_selection.json"


def agents_table_v2() -> str:
    """Per task of score 2's grid: the agent chosen on validation days (the lowest paired difference
    against the task's best classical controller of the frozen protocol on
    :data:`AGENT_SELECTION_FILE`'s cases, as the protocol chose that controller on validation days),
    its difference there, its difference on the test grid with its 95 % CI (the shipped submissions,
    no runs), whether it is not significantly worse (upper end below +:data:`AGENT_V2_LIMIT_PCT` %; do
    no harm: and at least -0.5 % against dark) and significantly ahead (upper end below 0), and the
    agent that would look best on the test grid where it is another (a pick on test days, not fair)."""
    import json

    import numpy as np

    from agents.protocol import stochastic_plan
    from agents.protocol.grid_leaderboard import agent_submissions
    from agents.protocol.grid_score import protocol, score_task

    proto = protocol()
    chosen = json.loads(AGENT_SELECTION_FILE.read_text())["tasks"]
    subs = agent_submissions()
    rows = []
    for name in proto["tasks"]:
        if not stochastic_plan.paths(name, stochastic_plan.GRID_DIR)[0].is_file():
            continue
        data = stochastic_plan.load(name, stochastic_plan.GRID_DIR)[0]
        scored = {p: score_task(name, p, np.asarray(s["records"][name], dtype=float), data, proto)
                  for p, s in subs.items() if name in s["records"]}
        pick = chosen.get(name, {}).get("selected")
        if pick is None:
            rows.append((f"`{name}`", "—", "", proto["tasks"][name]["comparison"], "", "no agent chosen", "", ""))
            continue
        if pick not in scored:
            raise ValueError(f"{AGENT_SELECTION_FILE.name}: {name}'s pick {pick!r} has no score-2 submission there "
                             f"(submitted: {sorted(scored)}); rerun scripts/agent_selection.py --tasks {name} --write")
        r, val = scored[pick], chosen[name]["diff_vs_comparison"][pick]
        lo, hi = r["diff_vs_comparison_pct_ci95"]
        level = hi < AGENT_V2_LIMIT_PCT and (not r["do_no_harm"] or r["delta_tts_pct"] >= -AGENT_V2_LIMIT_PCT)
        on_test = min(scored.values(), key=lambda q: q["diff_vs_comparison_pct"])
        rows.append((f"`{name}`", f"`{pick}`", f"{val['diff_pct']:+.2f} [{val['diff_pct_ci95'][0]:+.2f}, {val['diff_pct_ci95'][1]:+.2f}]",
                     f"`{r['comparison']}`", f"{r['diff_vs_comparison_pct']:+.2f} [{lo:+.2f}, {hi:+.2f}]",
                     "yes" if level else "no", "yes" if hi < 0 else "no",
                     "same" if on_test["policy"] == pick else f"`{on_test['policy']}` {on_test['diff_vs_comparison_pct']:+.2f}"))
    return table(("task", "agent (chosen on validation days)", "on those days: agent − classical, % of dark TTS [95 % CI]",
                  "best classical (frozen protocol)", "test grid: agent − classical, % of dark TTS [95 % CI]",
                  f"not significantly worse (upper end < +{AGENT_V2_LIMIT_PCT:g})", "significantly ahead",
                  "best agent on the test grid (not a fair pick)"), rows)


#: The frozen protocol's study on validation days (``python scripts/protocol_study.py``): each task's causal room.
PROTOCOL_STUDY_FILE = Path(__file__).resolve().parents[1] / "docs" / "protocol_study.json"


def agents_room_v2() -> str:
    """Per task: the causal room (the stochastic plan's gain over the best classical controller, % of dark
    signals' TTS) on the protocol study's validation days with its 95 % CI, the same on score 2's test
    grid, the validation-chosen agent's gain over that controller there, and the share of the room it
    takes where the validation room is significant (issue 36's second bar: at least half)."""
    import json

    import numpy as np

    from agents.protocol import stochastic_plan
    from agents.protocol.grid_leaderboard import agent_submissions
    from agents.protocol.grid_score import grid, protocol, score_task

    proto = protocol()
    study = json.loads(PROTOCOL_STUDY_FILE.read_text())["tasks"]
    chosen = json.loads(AGENT_SELECTION_FILE.read_text())["tasks"]
    subs = agent_submissions()
    rows = []
    for name in proto["tasks"]:
        pick = chosen.get(name, {}).get("selected")
        if pick not in subs or name not in subs[pick]["records"] or name not in study:
            continue
        data = stochastic_plan.load(name, stochastic_plan.GRID_DIR)[0]
        plan = grid(data["records"], stochastic_plan.STOCHASTIC_PLAN, data["days"], data["draws"])
        room = -score_task(name, stochastic_plan.STOCHASTIC_PLAN, plan, data, proto)["diff_vs_comparison_pct"]
        gain = -score_task(name, pick, np.asarray(subs[pick]["records"][name], dtype=float), data, proto)["diff_vs_comparison_pct"]
        val, (lo, hi) = study[name]["causal_room_pct"], study[name]["causal_room_pct_ci95"]
        significant = lo > 0.0
        share = f"{gain / room:.2f}" if significant and room > 0.0 else "—"
        rows.append((f"`{name}`", f"{val:+.2f} [{lo:+.2f}, {hi:+.2f}]{' *' if significant else ''}", f"{room:+.2f}",
                     f"`{pick}` {gain:+.2f}", share))
    return table(("task", "causal room, validation days (protocol study) [95 % CI]", "causal room, test grid",
                  "chosen agent's gain over the best classical, test grid", "share of the room taken (where * )"), rows)


#: Every generated snippet: name (``docs/_generated/<name>.md``) -> its generator.
GENERATED: dict[str, Callable[[], str]] = {
    "options": options_table,
    "observation-default": lambda: observation_table("default"),
    "observation-rich": lambda: observation_table("rich"),
    "actions": actions_table,
    "info": info_table,
    "tasks": tasks_table,
    "weather-tuning": lambda: informed_tuning_table("rain"),
    "snow-tuning": lambda: informed_tuning_table("snow"),
    "calendar-tuning": lambda: informed_tuning_table("calendar"),
    "roadworks-tuning": lambda: informed_tuning_table("roadworks"),
    "leaderboard": leaderboard_table,
    "references": references_table,
    "vsl-suite": vsl_suite_table,
    "hegyi-vsl": hegyi_vsl_table,
    "network-schema": lambda: toml_schema(importlib.import_module("ramp_env.road.network")),
    "scenario-schema": lambda: toml_schema(importlib.import_module("ramp_env.road.scenarios")),
    "task-file": task_file_table,
    "agents": agents_table,
    "agents-v2": agents_table_v2,
    "agents-room-v2": agents_room_v2,
}


def write_generated(folder: Path) -> list[Path]:
    """Write every snippet of :data:`GENERATED` to ``folder/<name>.md``; the paths written."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in GENERATED.items():
        path = folder / f"{name}.md"
        text = make()
        if not path.is_file() or path.read_text() != text:  # unchanged files keep their time: no rebuild
            path.write_text(text)
        paths.append(path)
    return paths
