"""Score version 2's submissions and leaderboard: a method's TTS on the frozen protocol's (day, draw)
grid, checked, then scored beside the grid references' controllers (:mod:`agents.protocol.grid_score`).

A score-2 submission (``ramp-env score --policy P --submit``; your own method: ``--submit --name NAME
--submissions DIR``) is one JSON file, ``<name>.json`` in :data:`SUBMISSIONS_DIR` (the shipped agents')
or in DIR, versioned apart from score 1's (:mod:`agents.protocol.leaderboard`, ``data/submissions/``):

- ``score_version`` 2 and ``format`` (:data:`FORMAT`);
- ``policy``: the name its rows carry; ``method``: what runs (``policy``, a name or model folder
  ``resolve_policy`` accepts or ``MODULE:FACTORY``, and its agent-side ``env_options``);
- ``protocol``: the frozen protocol's ``version`` and ``sha`` (:func:`protocol_sha`: everything but
  its task rules, which each task carries);
- ``tasks``: per task, the protocol's ``rule`` for it (how it is scored, against which controller),
  the grid references' task ``fingerprint`` (its ``sha``) and ``references``
  (:func:`references_digest`, their records), the case grid (``days``, ``draws``) and the run's
  ``code_version``, ``machine`` and ``command``;
- ``records``: per task, TTS (veh h) per case: a list over ``days`` of lists over ``draws``.

A new run of a method replaces the tasks it ran in its file and keeps the others
(:func:`write_submission`); a file of another method or protocol is never replaced. Before a row is
shown, :func:`check_submission` checks the layout, the protocol and each task's rule, fingerprint,
references and grid (a mismatch names what differs), and replays :data:`REPLAY_CASES` sampled cases
per task within :data:`agents.protocol.leaderboard.REPLAY_RTOL`; a file that fails is left out with
its reason and the rest still builds (:func:`leaderboard_rows`).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any, Sequence

import ramp_env
from agents import files
from agents.protocol import DATA_DIR
from agents.protocol.grid_score import aggregate, aggregate_markdown, grid, protocol, shipped_rows
from agents.protocol.grid_score import markdown as task_markdown
from agents.protocol.leaderboard import (key_problem, method_problem, replay_rtol, rerun_method, sample, shown_submissions,
                                         submission_label, submission_path)
from agents.protocol.stochastic_plan import GRID_DIR, load
from agents.registry import agent_kinds
from agents.seeds import format_seeds
from ramp_env.road.provenance import machine

#: Shipped score-2 submissions of the registered agents and the causal planners.
SUBMISSIONS_DIR = DATA_DIR / "submissions_v2"
#: The score version of these files, and their layout version within it.
SCORE_VERSION = 2
FORMAT = 1
#: Sampled (day, draw) cases per task a check replays.
REPLAY_CASES = 2
#: The keys of a submission and their types; of each of its tasks.
KEYS: dict[str, type | tuple[type, ...]] = {"score_version": int, "format": int, "policy": str, "method": dict,
                                            "protocol": dict, "tasks": dict, "records": dict}
TASK_KEYS: dict[str, type | tuple[type, ...]] = {"rule": dict, "fingerprint": str, "references": str, "days": list,
                                                 "draws": list, "code_version": str, "machine": dict,
                                                 "command": (str, type(None))}


def protocol_sha(proto: dict) -> str:
    """The frozen protocol's fingerprint: a hash of all of it but its per-task rules (a task frozen
    later leaves the other tasks' submissions valid; each task's rule is checked on its own)."""
    rest = {k: v for k, v in proto.items() if k != "tasks"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()[:16]


def references_digest(data: dict) -> str:
    """A hash of a task's grid references' records (policy, day, draw, TTS): what its rows are scored against."""
    cases = [[r["policy"], r["seed"], r["draw"], r["tts"]] for r in data["records"]]
    return hashlib.sha256(json.dumps(cases).encode()).hexdigest()[:16]


#: The causal planners score 2's grid references leave out (a plan per scenario, replanned through the
#: day: about a hundred times a rule's CPU on the grid), shipped as submissions like the agents.
CAUSAL_PLANNERS = ("mpc",)


def agent_submissions(directory: Path = SUBMISSIONS_DIR) -> dict[str, dict]:
    """The score-2 submissions in ``directory`` whose method is a registered agent
    (:func:`agents.registry.agent_kinds`), by policy name (files read in name order; no check: see
    :func:`check_submission`)."""
    from agents.registry import agent_kinds

    subs = (json.loads(p.read_text()) for p in sorted(Path(directory).glob("*.json")))
    return {s["policy"]: s for s in subs if s["policy"] in agent_kinds()}


def submittable() -> list[str]:
    """The registered agents (:func:`agents.registry.agent_kinds`) and :data:`CAUSAL_PLANNERS`: score
    2's grid references hold the classical controllers, so these ship as submissions."""
    return [*agent_kinds(), *CAUSAL_PLANNERS]


def submission(records: Sequence[dict], method: dict, label: str, command: str | None = None,
               references: Path = GRID_DIR) -> dict:
    """The submission ``label`` of ``method`` from its run records (``task``, ``seed``, ``draw``,
    ``tts``, one policy) on the grids of the references in ``references``; ValueError naming a missing case."""
    proto = protocol(Path(references) / "protocol.json")
    tasks, grids = {}, {}
    for name in dict.fromkeys(r["task"] for r in records):
        data = load(name, references)[0]
        mine = [r for r in records if r["task"] == name]
        grids[name] = grid(mine, mine[0]["policy"], data["days"], data["draws"]).tolist()
        tasks[name] = {"rule": proto["tasks"][name], "fingerprint": data["fingerprint"]["sha"],
                       "references": references_digest(data), "days": data["days"], "draws": data["draws"],
                       "code_version": ramp_env.__version__, "machine": machine(), "command": command}
    return {"score_version": SCORE_VERSION, "format": FORMAT, "policy": label, "method": method,
            "protocol": {"version": proto["version"], "sha": protocol_sha(proto)}, "tasks": tasks, "records": grids}


def target(policy: str, name: str | None, directory: Path, references: Path = GRID_DIR) -> tuple[Path, dict, dict]:
    """Where the submission of ``policy`` goes (a shipped agent's name, :func:`submittable`, as
    ``<policy>.json``; with ``name`` any method, as ``<name>.json``), its method, and the file's
    submission there to merge into ({} where none); ValueError, before anything runs, where the file
    is not a score-2 submission of that method under the shipped protocol (remove it by hand)."""
    label = submission_label(policy, name, submittable())
    path, method = submission_path(label, directory), {"policy": policy, "env_options": {}}
    if not path.is_file():
        return path, method, {}
    try:
        old = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        old = f"is not JSON ({err})"
    proto = protocol(Path(references) / "protocol.json")
    why = old if isinstance(old, str) else format_problem(old)
    if why is None and old["method"] != method:
        why = f"holds the method {old['method']}, not {method}"
    if why is None and old["protocol"]["sha"] != protocol_sha(proto):
        why = f"is for the protocol {old['protocol']['sha']}, not the shipped {protocol_sha(proto)}"
    if why is not None:
        raise ValueError(f"{path} exists and {why}: it is kept (remove it by hand, or give another --name)")
    return path, method, old


def write_submission(policy: str, records: Sequence[dict], directory: Path = SUBMISSIONS_DIR, command: str | None = None,
                     name: str | None = None, references: Path = GRID_DIR) -> tuple[Path, str]:
    """Write the submission of ``policy`` from its run records atomically into ``directory``
    (:func:`target`; under the folder's lock): the tasks run replace the file's, its other tasks are
    kept. Returns the file and what changed (e.g. ``"nominal replaced; 8 tasks kept (...)"``)."""
    with files.locked(directory):
        path, method, old = target(policy, name, directory, references)
        new = submission(records, method, path.stem, command, references)
        kept = [t for t in old.get("tasks", {}) if t not in new["tasks"]]
        order = [*old.get("tasks", {}), *(t for t in new["tasks"] if t not in old.get("tasks", {}))]  # the file's first
        files.write_json(path, {**new, **{key: {t: (old if t in kept else new)[key][t] for t in order}
                                          for key in ("tasks", "records")}})
    said = {t: "new" if t not in old.get("records", {}) else "unchanged" if old["records"][t] == new["records"][t]
            else "replaced" for t in new["tasks"]}
    note = "; ".join(f"{', '.join(t for t in said if said[t] == how)} {how}" for how in ("new", "replaced", "unchanged")
                     if how in said.values())
    return path, note + (f"; {len(kept)} task{'s' * (len(kept) != 1)} kept ({', '.join(kept)})" if kept else "")


def format_problem(data: Any) -> str | None:
    """Why ``data`` is not a score-2 submission in this code's layout (keys, types, the TTS grids), or None."""
    if isinstance(data, dict) and "score_version" not in data and "format" in data:
        return "no 'score_version' key: a score-1 submission (ramp-env leaderboard --score-version 1)"
    why = key_problem(data, KEYS)
    if why is None and (data["score_version"], data["format"]) != (SCORE_VERSION, FORMAT):
        why = (f"score version {data['score_version']}, format {data['format']}: this code reads score version "
               f"{SCORE_VERSION}'s format {FORMAT}")
    why = why or method_problem(data) or key_problem(data["protocol"], {"version": int, "sha": str}, "protocol")
    if why is None and set(data["records"]) != set(data["tasks"]):
        why = f"records of tasks {sorted(data['records'])}, not of its tasks {sorted(data['tasks'])}"
    for name in data["tasks"] if why is None else ():
        entry, tts = data["tasks"][name], data["records"][name]
        why = key_problem(entry, TASK_KEYS, f"tasks.{name}")
        if why is None and not (isinstance(tts, list) and len(tts) == len(entry["days"]) and all(
                isinstance(row, list) and len(row) == len(entry["draws"]) and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in row)
                for row in tts)):
            why = f"records.{name}: not {len(entry['days'])} days x {len(entry['draws'])} draws of positive TTS (veh h)"
        if why is not None:
            break
    return why


def check_submission(data: Any, replay: int = REPLAY_CASES, references: Path = GRID_DIR,
                     tasks: Sequence[str] | None = None) -> str | None:
    """Why the score-2 submission ``data`` cannot be shown against the grid references and protocol
    in ``references`` (:func:`format_problem`; the protocol's fingerprint; a task's rule,
    fingerprint, references or grid; a replayed case off its recorded TTS by more than
    :data:`agents.protocol.leaderboard.REPLAY_RTOL`), or None where it holds. ``replay``: sampled
    cases per task to rerun (0: none); ``tasks``: check only these of its tasks (default: all)."""
    why = format_problem(data)
    if why is not None:
        return why
    proto = protocol(Path(references) / "protocol.json")
    if data["protocol"]["sha"] != protocol_sha(proto):
        return (f"protocol: run under fingerprint {data['protocol']['sha']} (version {data['protocol']['version']}), "
                f"the shipped protocol's is {protocol_sha(proto)} (version {proto['version']})")
    for name, entry in data["tasks"].items():
        if tasks is not None and name not in tasks:
            continue
        if name not in proto["tasks"]:
            return f"task {name!r} has no rule in the protocol (its tasks: {sorted(proto['tasks'])})"
        if entry["rule"] != proto["tasks"][name]:
            return f"task {name!r}: run under the rule {entry['rule']}, the protocol's is {proto['tasks'][name]}"
        try:
            ref = load(name, references)[0]
        except ValueError as err:
            return f"task {name!r}: {err}"
        now = {"fingerprint": ref["fingerprint"]["sha"], "references": references_digest(ref), "days": ref["days"],
               "draws": ref["draws"]}
        differs = [k for k in now if entry[k] != now[k]]
        if differs:
            shown = (lambda v: format_seeds(v) if isinstance(v, list) and all(type(x) is int for x in v) else v)  # noqa: E731
            return (f"task {name!r}: {differs[0]} {shown(entry[differs[0]])}, the grid references' in {references} "
                    f"are {shown(now[differs[0]])}")
        if replay:
            n = len(ref["draws"])
            picked = sample(data, name, len(ref["days"]) * n, replay)
            rerun, why = rerun_method(data["method"], name, [ref["days"][i // n] for i in picked],
                                      [ref["draws"][i % n] for i in picked])
            if why is not None:
                return why
            rtol, recorded = replay_rtol(entry["machine"]), {(d, k): row[j] for d, row in zip(ref["days"], data["records"][name])
                                                                 for j, k in enumerate(ref["draws"])}
            for r in rerun:
                was = recorded[(r["seed"], r["draw"])]
                if abs(r["tts"] - was) > rtol * was:
                    return (f"task {name!r} day {r['seed']} draw {r['draw']}: replayed TTS {r['tts']:.2f} veh h, "
                            f"recorded {was:.2f} (tolerance {rtol:g} relative)")
    return None


def leaderboard_rows(tasks: Sequence[str], directories: Sequence[Path] = (SUBMISSIONS_DIR,), replay: int = REPLAY_CASES,
                     references: Path = GRID_DIR) -> tuple[list[dict], list[str]]:
    """Score-2 rows on ``tasks`` of every controller in the grid references (``references``: the
    shipped ones by default) and of the verified submissions of ``directories`` (the shipped folder,
    and yours), scored by :func:`agents.protocol.grid_score.shipped_rows` (no runs but the checks'
    replays), and the files left out with why (:func:`agents.protocol.leaderboard.shown_submissions`)."""
    subs, left_out = shown_submissions(tasks, directories, replay, references, check_submission)
    extra = {t: {s["policy"]: s["records"][t] for s in subs if t in s["records"]} for t in tasks}
    return shipped_rows(tasks, references, extra), left_out


def markdown(rows: Sequence[dict]) -> str:
    """The leaderboard: every row per task (:func:`agents.protocol.grid_score.markdown`), then the
    aggregate, one table per task count (a policy's aggregate compares only with those over as many tasks)."""
    summary = aggregate(rows)
    parts = [task_markdown(rows)]
    for n in sorted({a["tasks"] for a in summary}, reverse=True):
        parts.append(f"Policies on {n} task{'s' * (n != 1)}:\n\n" + aggregate_markdown([a for a in summary if a["tasks"] == n]))
    return "\n".join(parts)
