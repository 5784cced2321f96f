"""Numbers nobody can fool or lose: the task fixes the traffic, submissions are checked before they
are shown, and no command drops or silently replaces shipped data (atomic writes, a lock, per-day
checkpoints, --out by default)."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents import cli, files, tuning
from agents.evaluation import run_task
from agents.protocol import references
from agents.protocol.leaderboard import SUBMISSIONS_DIR, check_submission, leaderboard_rows, load_submission, submitted
from agents.protocol.references import REFERENCE, ReferenceSetup, load, shipped_tasks
from agents.rollout import Policy
from agents.shipped_agents import MODELS_DIR
from baselines.oracle import OracleParams
from baselines.tuned import PARAMS_DIR
from ramp_env.suite import get_task

SHIPPED = shipped_tasks()
#: A search of a handful of candidates: what the file handling is tested with, not a reference.
TINY = ReferenceSetup(search=OracleParams(popsize=4, generations=1, runs=1, seeds=1))


def _shipped_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.startswith(".")}


# ------------------------------------------------------------------ the task fixes the traffic
def test_a_model_folder_cannot_choose_the_traffic_it_is_scored_on(tmp_path):
    """meta.json's demand_variation=false once made `score` run the nominal day (a weak agent scored
    1.33 on nominal): the traffic is the task's, whatever the model folder says."""
    doctored = tmp_path / "nominal-model"
    shutil.copytree(MODELS_DIR / "nominal", doctored, ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    meta = json.loads((doctored / "meta.json").read_text())
    meta["env_options"] = {**meta["env_options"], "demand_variation": False, "demand_scale": 0.5}
    (doctored / "meta.json").write_text(json.dumps(meta))
    days = [0, 1]
    as_shipped = {r["seed"]: r["tts"] for r in run_task("ppo", "nominal", days)[0]}
    doctored_runs = {r["seed"]: r["tts"] for r in run_task(str(doctored), "nominal", days)[0]}
    assert doctored_runs == as_shipped


def test_a_policy_that_sets_traffic_is_refused_naming_the_option():
    with pytest.raises(ValueError, match=r"\['demand_variation'\]: traffic"):
        Policy("mine", {"demand_variation": False}, lambda venv, seeds: None)
    with pytest.raises(ValueError, match=r"\['capacity_drop', 'scenario'\]"):
        Policy("mine", {"scenario": "lane-drop", "capacity_drop": 0.0, "observation": "rich"}, lambda venv, seeds: None)
    Policy("fine", {"observation": "rich", "history_cycles": 4, "action": "setpoint", "vsl": True}, lambda venv, seeds: None)


# ------------------------------------------------------------------ submissions are checked
def _copy_submissions(tmp_path: Path) -> Path:
    folder = tmp_path / "submissions"
    shutil.copytree(SUBMISSIONS_DIR, folder)
    return folder


@pytest.mark.slow
def test_a_forged_submission_is_named_and_left_out_and_the_rest_still_builds(tmp_path):
    folder = _copy_submissions(tmp_path)
    real = load_submission("ppo-residual")
    task = sorted(real["tasks"])[0]
    forged = json.loads(json.dumps(real))
    forged["policy"] = "forged"  # the method stays ppo-residual: its replay gives the real TTS
    for r in forged["records"]:
        r["policy"], r["tts"] = "forged", r["tts"] - 300.0
    (folder / "forged.json").write_text(json.dumps(forged))
    wrong_sha = json.loads(json.dumps(forged))
    wrong_sha["policy"] = "wrong-sha"
    for r in wrong_sha["records"]:
        r["policy"] = "wrong-sha"
    wrong_sha["tasks"] = {t: "0000000000000000" for t in wrong_sha["tasks"]}
    (folder / "wrong-sha.json").write_text(json.dumps(wrong_sha))
    (folder / "broken.json").write_text("{not json")
    (folder / "no-method.json").write_text(json.dumps({k: v for k, v in real.items() if k != "method"}))
    rows, left_out = leaderboard_rows([task], [folder], replay=1)
    why = {Path(w.split(": ", 1)[0]).name: w.split(": ", 1)[1] for w in left_out}
    assert set(why) == {"forged.json", "wrong-sha.json", "broken.json", "no-method.json"}
    assert "replayed TTS" in why["forged.json"] and "fingerprint 0000000000000000" in why["wrong-sha.json"]
    assert "not JSON" in why["broken.json"] and "no 'method' key" in why["no-method.json"]
    policies = {r["policy"] for r in rows}
    assert "ppo-residual" in policies and REFERENCE in policies and not policies & {"forged", "wrong-sha"}


def test_a_submission_missing_days_or_with_foreign_records_is_refused():
    real = load_submission("ppo-residual")
    task = sorted(real["tasks"])[0]
    short = {**real, "records": [r for r in real["records"] if not (r["task"] == task and r["seed"] == 0)]}
    assert "the references' days" in check_submission(short, replay=0)
    foreign = {**real, "records": [{**real["records"][0], "policy": "someone-else"}, *real["records"][1:]]}
    assert "not of the submission's" in check_submission(foreign, replay=0)
    assert "tts" in check_submission({**real, "records": [{**real["records"][0], "tts": float("nan")}]}, replay=0)


@pytest.mark.slow
@pytest.mark.parametrize("policy", submitted())
def test_every_shipped_submission_passes_its_check(policy):
    assert check_submission(load_submission(policy)) is None


# ------------------------------------------------------------------ no command loses shipped data
def _part(data: dict, plan: dict, days: list[int]) -> tuple[dict, dict]:
    rows = [data["days"].index(d) for d in days]
    return ({**data, "days": days, "records": [r for r in data["records"] if r["seed"] in days]},
            {k: v[rows] for k, v in plan.items()})


def test_references_of_another_fingerprint_are_kept_not_dropped(tmp_path):
    """A fingerprint mismatch once made `references --days 0-3` replace 20 shipped days by 4."""
    data, plan = load(SHIPPED[0])
    references.write(data, plan, tmp_path)
    before = _shipped_bytes(tmp_path)
    other = json.loads(json.dumps(data))
    other["fingerprint"] = {**other["fingerprint"], "plant": "0000", "sha": "changed"}
    with pytest.raises(ValueError, match="they are kept"):
        references.store(_part(other, plan, data["days"][:4]), tmp_path)
    assert _shipped_bytes(tmp_path) == before


def _store_day(args: tuple[str, int, str]) -> None:
    name, day, folder = args
    data, plan = load(name)
    references.store(_part(data, plan, [day]), Path(folder))


@pytest.mark.slow
def test_concurrent_writers_both_keep_their_days(tmp_path):
    """Two `references` runs into one folder once both said "wrote", and one's day was lost."""
    name = SHIPPED[0]
    days = load(name)[0]["days"][:8]
    with multiprocessing.get_context("spawn").Pool(4) as pool:
        pool.map(_store_day, [(name, d, str(tmp_path)) for d in days])
    assert load(name, tmp_path)[0]["days"] == days
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_an_atomic_write_leaves_the_old_file_when_it_fails(tmp_path):
    path = files.write_json(tmp_path / "a.json", {"kept": True})

    class Boom:
        def __repr__(self):
            raise RuntimeError("boom")

    with pytest.raises(TypeError):
        files.write_json(path, {"x": Boom()})
    assert json.loads(path.read_text()) == {"kept": True} and [p.name for p in tmp_path.iterdir()] == ["a.json"]


def _hold_run_lock(folder: str, ready, release) -> None:
    with files.sole_run(Path(folder), "test"):
        ready.set()
        release.wait(30)


def test_a_second_references_run_on_the_same_out_stops_at_once_and_keeps_the_first_ones_checkpoints(tmp_path, capsys):
    """Two runs shared one --out: the second stored its tasks and removed the first's checkpoint folders."""
    kept = files.write_json(references.checkpoint_dir("light", tmp_path) / "day-0.json", {"a checkpoint": True})
    ctx = multiprocessing.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    first = ctx.Process(target=_hold_run_lock, args=(str(tmp_path), ready, release))
    first.start()
    try:
        assert ready.wait(60)
        argv = ["references", "--tasks", "light", "--days", "0", "--out", str(tmp_path), "--no-progress"]
        assert cli.main(argv) != 0
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "another ramp-env references run is writing there" in err[0]
        with pytest.raises(ValueError, match="another ramp-env references --grid run"):
            from agents.protocol import stochastic_plan
            stochastic_plan.compute(["light"], [0], [0], out=tmp_path)
    finally:
        release.set()
        first.join(30)
    assert json.loads(kept.read_text()) == {"a checkpoint": True}
    with files.sole_run(tmp_path, "test"):  # released when its holder ended
        pass


@pytest.mark.slow
def test_per_day_references_are_the_batchs(tmp_path):
    task = get_task("light")
    batch = references.compute_task(task, [0, 1], TINY)
    references.compute(["light"], [0, 1], TINY, out=tmp_path)
    data, plan = load("light", tmp_path)
    strip = lambda recs: [{k: v for k, v in r.items()} for r in recs]  # noqa: E731
    assert data["days"] == [0, 1] and strip(data["records"]) == strip(batch[0]["records"])
    for k in plan:
        np.testing.assert_array_equal(plan[k], batch[1][k])
    assert not references.checkpoint_dir("light", tmp_path).exists()


@pytest.mark.slow
def test_an_interrupted_references_run_resumes_from_its_checkpoints(tmp_path, monkeypatch, capsys):
    real = references.compute_task
    calls = []

    def interrupted_on_day_1(task, days, setup, progress=None):
        calls.append(list(days))
        if days == [1] and len(calls) == 2:
            raise KeyboardInterrupt
        return real(task, days, setup, progress)

    monkeypatch.setattr(references, "compute_task", interrupted_on_day_1)
    monkeypatch.setattr(references, "SETUP", TINY)
    argv = ["references", "--tasks", "light", "--days", "0-1", "--out", str(tmp_path), "--no-progress"]
    assert cli.main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted" in err[0] and "light.days (1 day)" in err[0] and "resumes" in err[0]
    assert not references.paths("light", tmp_path)[0].exists()
    assert cli.main(argv) == 0
    assert calls == [[0], [1], [1]]  # day 0 came from its checkpoint
    assert load("light", tmp_path)[0]["days"] == [0, 1]


@pytest.mark.slow
def test_references_write_to_out_and_merge_into_the_shipped_files_only_when_asked(tmp_path, monkeypatch):
    shipped = _shipped_bytes(references.REFERENCES_DIR)
    references.compute(["light"], [0], TINY, out=tmp_path / "out")
    assert load("light", tmp_path / "out")[0]["days"] == [0]
    assert _shipped_bytes(references.REFERENCES_DIR) == shipped
    ship = tmp_path / "ship"  # a copy of the shipped files, as --update-shipped would see them
    ship.mkdir()
    for p in references.paths("light"):
        shutil.copy(p, ship / p.name)
    monkeypatch.setattr(references, "REFERENCES_DIR", ship)
    copy = _shipped_bytes(ship)
    with pytest.raises(ValueError, match="recompute them as well"):  # days of another search are not dropped
        references.compute(["light"], [0], TINY, out=tmp_path / "out2", ship=True)
    assert _shipped_bytes(ship) == copy
    for p in references.paths("light", ship):
        p.unlink()
    references.compute(["light"], [0], TINY, out=tmp_path / "out3", ship=True)
    assert load("light", ship)[0]["days"] == [0]


def test_tune_writes_to_out_and_never_replaces_a_better_shipped_file(tmp_path):
    """A 4-trial `tune` once replaced the shipped 120-trial nominal-alinea.json."""
    shipped = _shipped_bytes(PARAMS_DIR)
    out = tmp_path / "tuned"
    assert cli.main(["tune", "--policy", "alinea", "--task", "nominal", "--trials", "2", "--days", "2",
                     "--out", str(out), "--no-progress"]) == 0
    assert _shipped_bytes(PARAMS_DIR) == shipped
    result = json.loads((out / "nominal-alinea.json").read_text())
    # into a folder holding a better file of the same days: kept; of other days: refused
    better = {**result, "objective_tuned_vehh": result["objective_tuned_vehh"] - 1.0}
    files.write_json(tmp_path / "ship" / "nominal-alinea.json", better)
    path, what = tuning.store(result, tmp_path / "ship")
    assert what.startswith("kept") and json.loads(path.read_text()) == better
    files.write_json(tmp_path / "ship" / "nominal-alinea.json", {**better, "validation_days": "100-149"})
    with pytest.raises(ValueError, match="not comparable"):
        tuning.store(result, tmp_path / "ship")
    worse = {**result, "objective_tuned_vehh": result["objective_tuned_vehh"] + 1.0}
    files.write_json(tmp_path / "ship" / "nominal-alinea.json", worse)
    assert tuning.store(result, tmp_path / "ship")[1].startswith("wrote")


def test_the_data_generators_check_by_default_and_write_only_when_asked(monkeypatch, capsys):
    """scripts/generate_synthetic_detectors.py and scripts/make_corridor.py compare with the shipped
    files unless given --write (the shipped samples are what the seed gives, on this machine too)."""
    from conftest import load_script

    data = Path(__file__).resolve().parents[1] / "ramp_env" / "data"
    before = _shipped_bytes(data)
    monkeypatch.setattr("sys.argv", ["generate_synthetic_detectors.py"])
    assert load_script("generate_synthetic_detectors").main() == 0
    assert "is what seed" in capsys.readouterr().out
    monkeypatch.setattr("sys.argv", ["make_corridor.py"])
    load_script("make_corridor").main()
    assert _shipped_bytes(data) == before


@pytest.mark.slow
def test_references_run_on_a_local_ray_cluster_give_the_serial_plans(tmp_path):
    pytest.importorskip("ray")
    from agents.protocol import fanout

    # its workers run at this process's priority (Ray's default niceness 15 starved them on a busy machine)
    assert fanout.run(lambda: os.nice(0), [()], lambda a, r: None, address="local", num_cpus=1) == [os.nice(0)]
    references.compute(["light"], [0, 1], TINY, out=tmp_path / "serial")
    references.compute(["light"], [0, 1], TINY, out=tmp_path / "ray-tiny", ray="local")
    serial, ray_ = load("light", tmp_path / "serial"), load("light", tmp_path / "ray-tiny")
    assert ray_[0]["records"] == serial[0]["records"]
    for k in serial[1]:
        np.testing.assert_array_equal(ray_[1][k], serial[1][k])
