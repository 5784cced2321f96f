"""The leaderboard: the shipped references' records and the verified submissions, scored without runs.

A *submission* (``ramp-env score --score-version 1 --policy P --submit``) holds a method's run records on the
references' test days with what it takes to check them (:data:`FORMAT` 2): the method (a policy name
or model folder ``resolve_policy`` accepts, and the agent-side env options it ran with), the code
version, each task's reference fingerprint (``sha``), the machine and the command. Before a row is
shown :func:`check_submission` checks the file's format, that its fingerprints are those of the
shipped references and that it covers every test day, and replays :data:`REPLAY_DAYS` sampled
days per task (the sample seeded by the records' own digest) within :data:`REPLAY_RTOL` of the
recorded TTS. A file that fails is named with its reason and left out; the rest of the leaderboard
still builds (:func:`leaderboard_rows`). This is score version 1's; score version 2's
(:mod:`agents.protocol.grid_leaderboard`) shares its pieces (names, layout checks, the sample, the
replay and its tolerance, the verified files of a folder).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

import ramp_env
from agents import files
from agents.evaluation import run_task
from agents.protocol import DATA_DIR
from agents.protocol.references import REFERENCES_DIR, load, load_or_none
from agents.protocol.score import resolve_on, score_records
from agents.registry import agent_kinds
from ramp_env.road.provenance import machine
from ramp_env.suite import FILE_TASKS, TASKS, get_task

#: Shipped run records of agents scored like any new method (not warm starts of the references).
SUBMISSIONS_DIR = DATA_DIR / "submissions"
#: The submissions' layout version.
FORMAT = 2
#: Sampled days per task a check replays.
REPLAY_DAYS = 2
#: Relative TTS tolerance of a replayed day: on the machine that made the file (the same numbers but
#: for the last bits), and on another (a learned policy's float32 actions move with the CPU: up to
#: 4e-4 measured by scripts/recompute_shipped.py, docs/references_and_score.md "Other machines").
REPLAY_RTOL = {"same machine": 1e-9, "other machine": 1e-2}
#: The keys of a submission and their types; of each of its records.
KEYS: dict[str, type | tuple[type, ...]] = {"format": int, "policy": str, "method": dict, "code_version": str, "tasks": dict,
                                            "skipped": list, "machine": dict, "command": (str, type(None)), "records": list}
RECORD_KEYS: dict[str, type | tuple[type, ...]] = {"policy": str, "task": str, "seed": int, "tts": (int, float),
                                                   "excess": (int, float)}


def submittable() -> list[str]:
    """The registered agents whose records ship as submissions: those that are not warm starts of
    the references (:attr:`agents.registry.AgentKind.warm_start`)."""
    return [name for name, kind in agent_kinds().items() if not kind.warm_start]


def submission_path(policy: str, directory: Path = SUBMISSIONS_DIR) -> Path:
    """The file of ``policy``'s submission in ``directory``."""
    return Path(directory) / f"{policy}.json"


def submission_label(policy: str, name: str | None, shipped: Sequence[str]) -> str:
    """The name a submission of ``policy`` carries: ``policy`` itself, one of the ``shipped``
    agents' names, without ``name``; else ``name`` (:func:`check_name`). ValueError otherwise."""
    if name is None:
        if policy not in shipped:
            raise ValueError(f"submission: {policy!r} is not a shipped policy name to submit; valid: {list(shipped)} "
                             "(or give --name NAME for your own method)")
        return policy
    check_name(name)
    return name


def submission(policy: str, records: Sequence[dict], skipped: Sequence[str], env_options: dict[str, Any] | None = None,
               command: str | None = None, references: Path = REFERENCES_DIR) -> dict:
    """The submission of ``policy`` (a name or model folder ``resolve_policy`` accepts) from its run
    records on the days of the references in ``references`` (:data:`FORMAT`)."""
    ran = sorted({r["task"] for r in records})
    return {"format": FORMAT, "policy": policy, "method": {"policy": policy, "env_options": dict(env_options or {})},
            "code_version": ramp_env.__version__, "tasks": {t: load(t, references)[0]["fingerprint"]["sha"] for t in ran},
            "skipped": list(skipped), "machine": machine(), "command": command, "records": list(records)}


def write_submission(policy: str, records: Sequence[dict], skipped: Sequence[str], directory: Path = SUBMISSIONS_DIR,
                     command: str | None = None, name: str | None = None, references: Path = REFERENCES_DIR) -> Path:
    """Write the submission of ``policy`` atomically; returns the file. Without ``name``: a shipped
    policy that is not one of the references' warm starts (:func:`submittable`), as
    ``<policy>.json``. With ``name``: any method (a model folder, ``MODULE:FACTORY``), its records
    and file named ``name`` (:func:`check_name`)."""
    label = submission_label(policy, name, submittable())
    if name is None:
        return files.write_json(submission_path(policy, directory), submission(policy, records, skipped, command=command))
    data = submission(policy, [{**r, "policy": label} for r in records], skipped, command=command, references=references)
    return files.write_json(submission_path(label, directory), {**data, "policy": label})


def check_name(name: str) -> None:
    """ValueError unless ``name`` can name a submission: letters, digits, ``.``, ``_``, ``-``, and
    none of the names the shipped references' (both score versions') and submissions' rows already carry."""
    import re

    from agents.actors import CLASSICAL, MTFC_CONTROLLERS
    from agents.protocol.references import REFERENCE
    from agents.protocol.stochastic_plan import STOCHASTIC_PLAN
    from agents.registry import policy_names

    taken = {*policy_names(), *CLASSICAL, *MTFC_CONTROLLERS, REFERENCE, STOCHASTIC_PLAN}
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}", name):
        raise ValueError(f"--name: {name!r}: letters, digits, '.', '_', '-' (at most 64, a letter or digit first)")
    if name in taken:
        raise ValueError(f"--name: {name!r} is a shipped policy's name; taken: {sorted(taken)}")


def submitted(directory: Path = SUBMISSIONS_DIR) -> list[str]:
    """The policies with a submission file in ``directory``."""
    return sorted(p.stem for p in Path(directory).glob("*.json"))


def load_submission(policy: str, directory: Path = SUBMISSIONS_DIR) -> dict:
    """A submission's content as stored (unchecked: :func:`check_submission`); ValueError naming
    the shipped ones, or the file and its parse error."""
    path = submission_path(policy, directory)
    if not path.is_file():
        raise ValueError(f"no shipped submission of {policy!r}; shipped: {submitted(directory)}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not JSON ({err})") from None


def key_problem(data: Any, keys: dict[str, type | tuple[type, ...]], where: str = "") -> str | None:
    """Why ``data`` is not an object with every key of ``keys`` of its type (``where``: the object's
    place, for the message), or None."""
    if not isinstance(data, dict):
        return f"{where or 'the file'} is not a JSON object"
    for key, kind in keys.items():
        if key not in data:
            return f"no {key!r} key{f' in {where}' if where else ''}"
        if not isinstance(data[key], kind):
            return f"{where + '.' if where else ''}{key!r} is a {type(data[key]).__name__}"
    return None


def method_problem(data: dict) -> str | None:
    """Why a submission's ``method`` is not ``{"policy": str, "env_options": object}``, or None."""
    if not isinstance(data["method"].get("policy"), str) or not isinstance(data["method"].get("env_options", {}), dict):
        return "'method' needs 'policy' (a string) and 'env_options' (an object)"
    return None


def _format_problem(data: Any) -> str | None:
    if isinstance(data, dict) and data.get("score_version", 1) != 1:
        return f"a score-version-{data['score_version']} submission (ramp-env leaderboard --score-version {data['score_version']})"
    why = key_problem(data, KEYS)
    if why is None and data["format"] != FORMAT:
        why = f"format {data['format']}, this code reads format {FORMAT}"
    why = why or method_problem(data)
    if why is not None:
        return why
    for i, r in enumerate(data["records"]):
        if not isinstance(r, dict):
            return f"records[{i}] is not an object"
        for key, kind in RECORD_KEYS.items():
            if not isinstance(r.get(key), kind) or isinstance(r.get(key), bool):
                return f"records[{i}].{key} is missing or not a {getattr(kind, '__name__', 'number')}"
        if not (math.isfinite(r["tts"]) and r["tts"] > 0):
            return f"records[{i}].tts is {r['tts']!r}"
        if r["policy"] != data["policy"] or r["task"] not in data["tasks"]:
            return f"records[{i}] is of policy {r['policy']!r} on task {r['task']!r}, not of the submission's"
    return None


def sample(data: dict, task: str, n: int, k: int) -> list[int]:
    """``k`` of the indices ``range(n)``, sorted, drawn by a generator seeded from the digest of
    ``data``'s records and ``task``: any edit of a record moves the sample."""
    digest = hashlib.sha256(json.dumps(data["records"], sort_keys=True).encode() + task.encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    return sorted(int(i) for i in rng.choice(n, size=min(k, n), replace=False))


def replay_rtol(machine_then: Any) -> float:
    """:data:`REPLAY_RTOL` of records made on ``machine_then`` (:func:`ramp_env.road.provenance.machine`) replayed here."""
    return REPLAY_RTOL["same machine" if machine_then == machine() else "other machine"]


def rerun_method(method: dict, task: str, seeds: Sequence[int], draws: Sequence[int] | None = None) -> tuple[list[dict], str | None]:
    """The records of a submission's ``method`` (``policy``, agent-side ``env_options``) rerun on
    ``task``'s ``seeds`` (with ``draws``: those (day, draw) cases), or no records and why it does not run."""
    try:
        policy, skip = resolve_on(method["policy"], get_task(task))
    except ValueError as err:
        return [], f"its method: {err}"
    if policy is None:
        return [], f"task {task!r}: the method does not run there ({skip})"
    if method.get("env_options"):  # Policy refuses any but the agent-side options
        policy = dataclasses.replace(policy, env_options={**policy.env_options, **method["env_options"]})
    return run_task(policy, get_task(task), list(seeds), draws=None if draws is None else list(draws))[0], None


def check_submission(data: Any, replay: int = REPLAY_DAYS, references: Path = REFERENCES_DIR,
                     tasks: Sequence[str] | None = None) -> str | None:
    """Why the submission ``data`` cannot be shown (its format, a fingerprint that is not the
    references' in ``references``, missing or extra days, a replayed day off its recorded TTS by
    more than :data:`REPLAY_RTOL`), or None where it holds. ``replay``: sampled days per task to
    rerun (0: none); ``tasks``: check (and show) only these of its tasks (default: all)."""
    why = _format_problem(data)
    if why is not None:
        return why
    rtol = replay_rtol(data["machine"])
    for name, sha in data["tasks"].items():
        if tasks is not None and name not in tasks:
            continue
        if name not in TASKS and name not in FILE_TASKS:
            return f"unknown task {name!r} (a task file's: name the file in --tasks)"
        refs = load_or_none(name, references)
        if refs is None:
            return f"no references for task {name!r} in {references}"
        ref_data = refs[0]
        if sha != ref_data["fingerprint"]["sha"]:
            return (f"task {name!r}: run against references of fingerprint {sha}, those in {references} are "
                    f"{ref_data['fingerprint']['sha']}")
        tts = {r["seed"]: r["tts"] for r in data["records"] if r["task"] == name}
        if sorted(tts) != ref_data["days"] or len(tts) != sum(r["task"] == name for r in data["records"]):
            return f"task {name!r}: records on days {sorted(tts)}, the references' days are {ref_data['days']} (once each)"
        if replay:
            days = [ref_data["days"][i] for i in sample(data, name, len(ref_data["days"]), replay)]
            rerun, why = rerun_method(data["method"], name, days)
            if why is not None:
                return why
            for r in rerun:
                if abs(r["tts"] - tts[r["seed"]]) > rtol * tts[r["seed"]]:
                    return (f"task {name!r} day {r['seed']}: replayed TTS {r['tts']:.2f} veh h, recorded "
                            f"{tts[r['seed']]:.2f} (tolerance {rtol:g} relative)")
    return None


#: A submission check: (data, replay, references' folder, tasks or None) -> why it fails, or None.
Check = Callable[[Any, int, Path, "Sequence[str] | None"], "str | None"]


@lru_cache(maxsize=None)
def _checked(check: Check, path: str, digest: str, replay: int, references: str, tasks: tuple[str, ...] | None
             ) -> tuple[dict | None, str | None]:
    try:
        data = json.loads(Path(path).read_text())
    except json.JSONDecodeError as err:
        return None, f"not JSON ({err})"
    if tasks is not None and isinstance(data, dict) and isinstance(data.get("tasks"), dict) and not set(data["tasks"]) & set(tasks):
        return None, None  # none of the tasks shown: nothing to check, nothing to show
    why = check(data, replay, Path(references), tasks)
    return (None, why) if why is not None else (data, None)


def verified_submissions(directory: Path = SUBMISSIONS_DIR, replay: int = REPLAY_DAYS, references: Path = REFERENCES_DIR,
                         tasks: Sequence[str] | None = None, check: Check = check_submission) -> tuple[list[dict], list[str]]:
    """The submissions in ``directory`` that pass ``check`` (score 1's :func:`check_submission` by
    default) against the references in ``references`` (on ``tasks``, default all of theirs; a
    submission for none of ``tasks`` is passed over), and for each that does not, ``"<file>: <why>"``
    (checked once per file content and process), in the order of their names."""
    good, left_out = [], []
    for path in sorted(Path(directory).glob("*.json"), key=lambda p: p.stem):  # by name: ppo before ppo-residual
        data, why = _checked(check, str(path), hashlib.sha256(path.read_bytes()).hexdigest(), replay, str(references),
                             None if tasks is None else tuple(tasks))
        if data is None and why is None:
            continue
        if why is None:
            good.append(data)
        else:
            left_out.append(f"{path}: {why}")
    return good, left_out


def shown_submissions(tasks: Sequence[str], directories: Sequence[Path], replay: int, references: Path,
                      check: Check = check_submission) -> tuple[list[dict], list[str]]:
    """The verified submissions of ``directories`` on ``tasks`` (:func:`verified_submissions` with
    ``check``), the first of a name in the order of ``directories``, and the files left out with why
    (a name already shown is left out too)."""
    subs, left_out = [], []
    for directory in directories:
        good, bad = verified_submissions(Path(directory), replay, references, tasks, check)
        left_out += bad
        for sub in good:
            if any(s["policy"] == sub["policy"] for s in subs):
                left_out.append(f"{submission_path(sub['policy'], directory)}: the name {sub['policy']!r} is shown already")
            else:
                subs.append(sub)
    return subs, left_out


def leaderboard_rows(tasks: Sequence[str], directories: Sequence[Path] = (SUBMISSIONS_DIR,), replay: int = REPLAY_DAYS,
                     references: Path = REFERENCES_DIR) -> tuple[list[dict], list[str]]:
    """Score rows of every policy in the references' records (``references``: the shipped ones by
    default) and in the verified submissions of ``directories`` (the shipped folder, and yours) on
    ``tasks`` (no runs but the checks' replays), and the files left out with why
    (:func:`shown_submissions`)."""
    subs, left_out = shown_submissions(tasks, directories, replay, references)
    rows = []
    for name in tasks:
        data = load(name, references)[0]
        rows += score_records(data["records"], data, list(dict.fromkeys(r["policy"] for r in data["records"])))
        for sub in subs:
            if name in sub["tasks"]:
                rows += score_records([r for r in sub["records"] if r["task"] == name], data, [sub["policy"]])
    return rows, left_out


def shipped_records(task: str, directory: Path = SUBMISSIONS_DIR) -> list[dict]:
    """The run records of ``task`` in its shipped references and in every verified submission."""
    records = list(load(task)[0]["records"])
    for sub in verified_submissions(directory)[0]:
        records += [r for r in sub["records"] if r["task"] == task]
    return records
