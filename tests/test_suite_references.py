"""Shipped references (agents/protocol/data/references) and the normalized score: fingerprint, replay, score
math, CLI."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import ramp_env
from ramp_env.road import diagrams

from agents import cli
from agents.evaluation import run_task
from agents.protocol.grid_leaderboard import SUBMISSIONS_DIR as SUBMISSIONS_V2
from agents.protocol.leaderboard import REPLAY_RTOL, leaderboard_rows, load_submission, submitted
from agents.protocol.references import (DARK, REFERENCE, RTOL_ELSEWHERE, fingerprint, fingerprint_mismatch, load, machine,
                               merge_best, replay_reference, shipped_policies, shipped_tasks, task_policy)
from agents.protocol.score import aggregate, aggregate_markdown, bootstrap_ci, markdown, resolve_on, run_scores, score_records, task_score
from agents.protocol.stochastic_plan import shipped_tasks as grid_shipped_tasks
from agents.registry import agent_kinds
from agents.shipped_agents import SHARED_FOLDER
from baselines.cmaes import BatchedCMAES, reflect
from ramp_env.suite import DO_NO_HARM_ROOM_PCT, TASKS, get_task

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = shipped_tasks()
#: The replay sample: the first days of two shipped tasks.
SAMPLE = SHIPPED[:2]
SAMPLE_DAYS = 2


def test_references_ship_for_at_least_two_tasks():
    assert len(SHIPPED) >= 2, f"references ship for {SHIPPED}: run `ramp-env references --tasks all`"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_fingerprint_matches_the_code(name):
    stored = load(name)[0]["fingerprint"]
    why = fingerprint_mismatch(stored, fingerprint(get_task(name)))
    assert why is None, (f"the references of {name!r} were computed for another plant, task or version ({why}): "
                         f"recompute them with `ramp-env references --tasks {name} --update-shipped`")


def test_fingerprint_changes_with_the_plant_and_the_task():
    task = get_task("nominal")
    base = fingerprint(task)
    heavier = fingerprint(dataclasses.replace(task, options={**task.options, "demand_scale": 1.01}))
    other_drop = fingerprint(dataclasses.replace(task, options={**task.options, "capacity_drop": 0.12}))
    assert len({base["sha"], heavier["sha"], other_drop["sha"]}) == 3
    assert heavier["options"] != base["options"] and other_drop["plant"] != base["plant"]


def test_fingerprint_does_not_depend_on_where_the_files_lie(tmp_path):
    """A scenario naming its network file (corridor) hashes the same from any checkout."""
    data = Path(ramp_env.__file__).parent / "data"
    for name in ("corridor_network.toml", "corridor_scenario.toml"):
        shutil.copy(data / name, tmp_path / name)
    task = get_task("corridor")
    moved = dataclasses.replace(task, options={**task.options, "scenario": str(tmp_path / "corridor_scenario.toml")})
    here, there = fingerprint(task), fingerprint(moved)
    assert (here["network"], here["scenario"]) == (there["network"], there["scenario"])


def _same(stored: dict[int, float], now: dict[int, float], data: dict) -> None:
    """Bit for bit on the machine that stored ``data``; elsewhere within :data:`RTOL_ELSEWHERE`."""
    assert sorted(now) == sorted(stored)
    if data["machine"] == machine():
        assert now == stored
    else:
        for day, tts in stored.items():
            assert now[day] == pytest.approx(tts, rel=RTOL_ELSEWHERE), day


@pytest.mark.parametrize("name", SAMPLE)
def test_replaying_the_shipped_best_known_plan_gives_its_tts(name):
    data, plan = load(name)
    days = data["days"][:SAMPLE_DAYS]
    replayed = {r["seed"]: r["tts"] for r in replay_reference(name, days)}
    _same({r["seed"]: r["tts"] for r in data["records"] if r["policy"] == REFERENCE and r["seed"] in days}, replayed, data)
    assert plan["green_s"].dtype == np.float64 and plan["green_s"].max() <= 40.0
    assert ("speed_limit_kmh" in plan) == bool(get_task(name).options.get("vsl"))


@pytest.mark.parametrize("name", SAMPLE)
def test_dark_signals_tts_recomputes(name):
    data = load(name)[0]
    days = data["days"][:SAMPLE_DAYS]
    task = get_task(name)
    recs = run_task(task_policy(DARK, task), task, days)[0]
    _same({r["seed"]: r["tts"] for r in data["records"] if r["policy"] == DARK and r["seed"] in days},
          {r["seed"]: r["tts"] for r in recs}, data)


def test_another_cpu_emulated_keeps_fingerprints_replays_and_scores(monkeypatch):
    """Every diagram's tabulated speeds one ulp up (what another CPU's maths does to a fit's last
    bits): the fingerprints still match, the plan and dark signals replay within RTOL_ELSEWHERE, the
    scores hold."""
    original = diagrams.Diagram.__post_init__
    before = diagrams.synthetic_diagram("S4").speed_kmh.copy()

    def nudged(self):
        object.__setattr__(self, "speed_kmh", np.nextafter(np.asarray(self.speed_kmh, dtype=float), np.inf))
        original(self)

    monkeypatch.setattr(diagrams.Diagram, "__post_init__", nudged)
    diagrams.synthetic_diagram.cache_clear()
    try:
        assert not np.array_equal(diagrams.synthetic_diagram("S4").speed_kmh, before)  # the plant did move
        for name in SAMPLE:
            data = load(name)[0]
            assert fingerprint_mismatch(data["fingerprint"], fingerprint(get_task(name))) is None
            days = data["days"][:SAMPLE_DAYS]
            for policy, records in ((REFERENCE, replay_reference(name, days)),
                                    (DARK, run_task(task_policy(DARK, get_task(name)), name, days)[0])):
                stored = {r["seed"]: r["tts"] for r in data["records"] if r["policy"] == policy and r["seed"] in days}
                for r in records:
                    assert r["tts"] == pytest.approx(stored[r["seed"]], rel=RTOL_ELSEWHERE), (name, policy)
            rows = score_records([{**r, "policy": "replayed"} for r in replay_reference(name, days)],
                                 {**data, "days": days}, ["replayed"])
            if not rows[0]["do_no_harm"]:
                assert rows[0]["score"] == pytest.approx(1.0, abs=1e-9)
    finally:
        monkeypatch.undo()
        diagrams.synthetic_diagram.cache_clear()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_references_hold_every_policy_and_agree_with_the_task(name):
    data = load(name)[0]
    task = get_task(name)
    assert data["policies"] == shipped_policies(task)
    for p in [*data["policies"], REFERENCE]:
        assert sorted(r["seed"] for r in data["records"] if r["policy"] == p) == data["days"], p
    rows = score_records(data["records"], data, [DARK])
    assert rows[0]["do_no_harm"] == task.do_no_harm, (
        f"{name}: the reference gain is {rows[0]['reference_gain_pct']:.2f} % of dark signals' TTS (do-no-harm below "
        f"{DO_NO_HARM_ROOM_PCT} %), but the task says do_no_harm={task.do_no_harm}")
    # the best known plan is never worse (in the search's objective) than any warm start
    pen = data["search"]["storage_penalty"]
    obj = {(r["policy"], r["seed"]): r["tts"] + pen * r["excess"] for r in data["records"]}
    for d in data["days"]:
        best_warm = min(obj[(p, d)] for p in data["policies"])
        assert obj[(REFERENCE, d)] <= best_warm, (name, d)


def test_dark_signals_score_zero_and_the_reference_one_by_construction():
    name = SHIPPED[0]
    data = load(name)[0]
    dark_rows, records, skipped = run_scores([DARK], [name])
    assert not skipped
    # on the machine that stored the references these are exact; elsewhere the last bits of TTS move
    if not get_task(name).do_no_harm:
        assert dark_rows[0]["score"] == pytest.approx(0.0, abs=1e-9)
    assert dark_rows[0]["delta_tts_pct"] == pytest.approx(0.0, abs=1e-9) and not dark_rows[0]["violation"]
    replayed = [{**r, "policy": REFERENCE} for r in replay_reference(name)]
    ref_row = score_records(replayed, data, [REFERENCE])[0]
    if not ref_row["do_no_harm"]:
        assert ref_row["score"] == pytest.approx(1.0, abs=1e-9)
    assert {r["seed"] for r in records} == set(data["days"])


def test_score_math_on_synthetic_days():
    rng = np.random.default_rng(3)
    dark = rng.uniform(3000, 3400, 30)
    ref = dark * (1 - rng.uniform(0.05, 0.12, 30))
    pol = dark - 0.5 * (dark - ref) + rng.normal(0, 5, 30)
    row = task_score("t", "p", pol, dark, ref)
    assert not row["do_no_harm"]
    lo, hi = row["score_ci95"]
    assert lo < row["score"] < hi and 0.3 < row["score"] < 0.7
    assert row["delta_tts_pct_ci95"][0] < row["delta_tts_pct"] < row["delta_tts_pct_ci95"][1]
    assert task_score("t", "ref", ref, dark, ref)["score"] == 1.0
    assert task_score("t", "dark", dark, dark, ref)["score"] == 0.0
    # a task with less room than DO_NO_HARM_ROOM_PCT is do-no-harm: TTS change and a violation flag instead
    small = dark * (1 - 0.5 * DO_NO_HARM_ROOM_PCT / 100)
    harm = task_score("t", "harm", dark * 1.01, dark, small)
    assert harm["do_no_harm"] and harm["score"] is None and harm["violation"]
    assert harm["delta_tts_pct"] == pytest.approx(-1.0)
    ok = task_score("t", "ok", dark * 0.999, dark, small)
    assert not ok["violation"]
    agg = aggregate([row, harm, ok | {"policy": "p"}])
    assert agg[0]["policy"] == "p" and agg[0]["tasks_with_room"] == 1 and agg[0]["violations"] == 0
    assert agg[1]["violations"] == 1
    assert "✗" in markdown([row, harm])
    # the bootstrap is seeded: same draws, same interval
    stat = lambda i: dark[i].mean(1)  # noqa: E731
    assert bootstrap_ci(stat, 30) == bootstrap_ci(stat, 30)


def test_merge_keeps_the_better_reference_day():
    name = SHIPPED[0]
    data, plan = load(name)
    worse = json.loads(json.dumps(data))
    day = data["days"][0]
    for r in worse["records"]:
        if r["policy"] == REFERENCE and r["seed"] == day:
            r["tts"] += 10.0
    worse_plan = {k: v.copy() for k, v in plan.items()}
    worse_plan["green_s"][0] = 40.0
    merged, merged_plan = merge_best((worse, worse_plan), (data, plan))
    kept = next(r for r in merged["records"] if r["policy"] == REFERENCE and r["seed"] == day)
    assert kept["tts"] == next(r["tts"] for r in data["records"] if r["policy"] == REFERENCE and r["seed"] == day)
    np.testing.assert_array_equal(merged_plan["green_s"][0], plan["green_s"][0])
    other = json.loads(json.dumps(data))
    other["fingerprint"] = {**other["fingerprint"], "sha": "changed"}
    with pytest.raises(ValueError, match="they are kept"):  # another task definition: refused, nothing dropped
        merge_best((worse, worse_plan), (other, plan))


def _subset(data: dict, plan: dict, days: list[int]) -> tuple[dict, dict]:
    rows = [data["days"].index(d) for d in days]
    return ({**data, "days": days, "records": [r for r in data["records"] if r["seed"] in days]},
            {k: v[rows] for k, v in plan.items()})


def test_merge_adds_days_and_refuses_days_of_another_setup():
    data, plan = load(SHIPPED[0])
    first, second = data["days"][:4], data["days"][4:]
    merged, merged_plan = merge_best(_subset(data, plan, second), _subset(data, plan, first))
    assert merged["days"] == data["days"] and merged["records"] == data["records"]
    for k in plan:
        np.testing.assert_array_equal(merged_plan[k], plan[k])
    other = _subset(data, plan, first)
    other[0]["policies"] = other[0]["policies"][:-1]
    with pytest.raises(ValueError, match="recompute them as well"):
        merge_best(_subset(data, plan, second), other)


def test_reflecting_boundary_keeps_samples_in_the_box_and_leaves_a_corner_start():
    np.testing.assert_allclose(reflect(np.array([1.2, -0.3, 0.5, 2.5])), [0.8, 0.3, 0.5, 0.5])
    rng = np.random.default_rng(0)
    target = np.full((1, 12), 0.6)
    es = BatchedCMAES(np.ones((1, 12)), 0.3, 12, [rng], boundary="reflect")  # a start in the corner, as dark signals
    for _ in range(120):
        x = es.ask()
        assert x.min() >= 0.0 and x.max() <= 1.0
        es.tell(((x - target[:, None]) ** 2).sum(-1))
    np.testing.assert_allclose(es.mean, target, atol=1e-3)
    with pytest.raises(ValueError, match="boundary"):
        BatchedCMAES(np.ones((1, 2)), 0.3, 4, [rng], boundary="wrap")


def test_cli_score_json_and_unknown_task(capsys):
    name = SHIPPED[0]
    assert cli.main(["score", "--score-version", "1", "--policy", "no-metering", "--tasks", name, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"tasks", "aggregate", "skipped"} and out["tasks"][0]["task"] == name
    assert {"score", "score_ci95", "reference_gain_pct", "do_no_harm", "delta_tts_pct", "violation"} <= set(out["tasks"][0])
    assert out["aggregate"][0]["policy"] == "no-metering" and out["skipped"] == []
    assert cli.main(["score", "--policy", "no-metering", "--tasks", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert "unknown task 'nowhere'" in err and "nominal" in err
    assert cli.main(["references", "--tasks", "nominal", "--days", "100-101"]) == 2
    assert "test days" in capsys.readouterr().err


def test_score_skips_what_does_not_run_on_a_task():
    light, vsl = get_task("light"), get_task("nominal-vsl")
    assert resolve_on("ppo", light)[0] is None and "no shipped ppo model" in resolve_on("ppo", light)[1]
    faults = get_task("sensor-faults")  # the shared model's local view has no fault flags
    assert resolve_on("ppo-shared", faults)[0] is None and "36 entries" in resolve_on("ppo-shared", faults)[1]
    assert resolve_on("ppo-shared", vsl)[0] is None and "gantries" in resolve_on("ppo-shared", vsl)[1]
    assert resolve_on("ppo", vsl)[0] is not None
    assert resolve_on("hero+mtfc", light)[0] is None and "vsl" in resolve_on("hero+mtfc", light)[1]
    assert resolve_on("hero+mtfc", vsl)[0] is not None
    with pytest.raises(ValueError, match="unknown policy"):
        resolve_on("nowhere", light)
    rows = [task_score("a", "p", np.ones(3), np.full(3, 2.0), np.zeros(3)), task_score("b", "q", np.ones(3), np.full(3, 2.0), np.zeros(3))]
    table = markdown(rows)  # a policy missing on a task is a dash, not an error
    assert "| p | 0.50" in table and "— |" in table


@pytest.mark.slow
def test_the_readme_leaderboard_is_the_shipped_one():
    block = (ROOT / "README.md").read_text().split("<!-- table: leaderboard -->\n")[1].split("<!-- /table -->")[0]
    assert block == aggregate_markdown(leaderboard_rows(SHIPPED)[0]), (
        "README.md's leaderboard differs from the shipped references: python scripts/readme_tables.py --only leaderboard --write")


@pytest.mark.slow
def test_leaderboard_scores_every_shipped_policy_from_the_files(tmp_path, capsys):
    assert cli.main(["leaderboard", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "leaderboard.json").read_text())
    for name in SHIPPED:
        data = load(name)[0]
        submissions = {p for p in submitted() if name in load_submission(p)["tasks"]}
        assert {r["policy"] for r in rows if r["task"] == name} == {*data["policies"], REFERENCE, *submissions}
        ref = next(r for r in rows if r["task"] == name and r["policy"] == REFERENCE)
        assert ref["delta_tts_pct"] == pytest.approx(ref["reference_gain_pct"])
    assert (tmp_path / "leaderboard.png").stat().st_size > 0
    assert "| policy |" in (tmp_path / "leaderboard.md").read_text()


def test_a_task_gets_the_tuned_controllers_and_ppo_shipped_for_it_only():
    light = shipped_policies(get_task("light"))  # tuned for light traffic; no PPO model trained on it
    assert "mpc" in light and "ppo" not in light and "hero-tuned" in light
    assert "ppo" in shipped_policies(get_task("corridor"))  # its per-ramp model; the shared one is a submission
    assert "ppo-shared" not in shipped_policies(get_task("nominal"))
    other = dataclasses.replace(get_task("nominal"), name="own", options={"scenario": "nominal", "demand_scale": 0.97})
    names = shipped_policies(other)
    assert "ppo" not in names and not any(n.endswith("-tuned") for n in names)


def test_only_a_shipped_submittable_name_is_submitted_and_before_anything_runs(capsys):
    assert cli.main(["score", "--score-version", "1", "--policy", "alinea", "--tasks", "nominal", "--submit"]) != 0
    assert "--submit: one shipped policy name of ['ppo-shared', 'recurrent-ppo', 'ppo-residual', 'es-residual', 'es-shared']" in capsys.readouterr().err


def test_the_shared_policy_ships_with_its_submission():
    assert (SHARED_FOLDER / "model.zip").is_file() == ("ppo-shared" in submitted())


@pytest.mark.slow
@pytest.mark.parametrize("policy", submitted())
def test_shipped_submissions_are_for_the_shipped_references_and_replay(policy):
    sub = load_submission(policy)
    assert sub["tasks"], "a submission covers at least one task"
    for task, sha in sub["tasks"].items():
        assert sha == load(task)[0]["fingerprint"]["sha"], f"{policy} on {task}: rerun `ramp-env score --policy {policy} --submit`"
    task = sorted(sub["tasks"])[0]
    stored = {r["seed"]: r["tts"] for r in sub["records"] if r["task"] == task}
    now = {r["seed"]: r["tts"] for r in run_task(policy, task, sorted(stored)[:3])[0]}
    if sub["machine"] == machine():  # bit for bit on the machine that ran it, whatever the batch (row-wise inference)
        assert now == {d: stored[d] for d in now}
    else:
        for day, tts in now.items():
            assert tts == pytest.approx(stored[day], rel=REPLAY_RTOL["other machine"]), day


@pytest.mark.parametrize("policy", ["recurrent-ppo", "ppo-residual", "es-residual"])
def test_the_per_task_models_of_a_submission_ship_with_it(policy):
    """Each score version's submission covers every task whose model ships and which has that version's references."""
    folder = agent_kinds()[policy].model_folder
    shipped = {t for t in TASKS if (folder(t) / "model.zip").is_file()}
    tasks = set(load_submission(policy)["tasks"]) if policy in submitted() else set()
    assert shipped & set(shipped_tasks()) == tasks
    grid = SUBMISSIONS_V2 / f"{policy}.json"
    grid_tasks = set(json.loads(grid.read_text())["tasks"]) if grid.is_file() else set()
    assert shipped & set(grid_shipped_tasks()) == grid_tasks


@pytest.mark.slow
@pytest.mark.parametrize("policy", submitted())
def test_the_leaderboard_scores_each_task_of_a_submission_from_that_tasks_records(policy):
    sub = load_submission(policy)
    for row in (r for r in leaderboard_rows(list(sub["tasks"]))[0] if r["policy"] == policy):
        mine = [r["tts"] for r in sub["records"] if r["task"] == row["task"]]
        implied = row["dark_tts"] * (1.0 - row["delta_tts_pct"] / 100.0)  # the row's mean TTS, veh h
        assert implied == pytest.approx(np.mean(mine), rel=1e-9), row["task"]
