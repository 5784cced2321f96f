"""The benchmark suite: every task makes by its Gymnasium id and passes the env checker; ``--task``
runs a task on every command, its name in the records; tuned parameters are per task."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents.rollout
import agents.tuning as tuning
import baselines.tuned as tuned
import baselines.oracle as oracle
from agents import seeds as seed_ranges
from agents.actors import CLASSICAL
from agents.cli import main
from agents.evaluation import run_task
from agents.registry import resolve_policy
from agents.results import markdown_table
from agents.rollout import RunSpec, run_policy
from agents.statistics import summarize
from baselines import ControllerContext, make_controller
from ramp_env.suite import AGENT_OPTIONS, TASKS, context_key, get_task, task_names, task_of, tasks_markdown
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

DOC = Path(__file__).resolve().parents[1] / "docs" / "tasks.md"


@pytest.mark.parametrize("name", list(TASKS))
def test_every_task_makes_by_its_id_and_passes_the_env_checker(name):
    task = TASKS[name]
    env = gym.make(task.env_id)
    assert task_of(env.unwrapped.config) is task  # the id runs the task's options
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_get_task_and_task_names_list_the_valid_names():
    with pytest.raises(ValueError, match=r"unknown task 'heavvy'; valid: \[.*'nominal'.*'heavy'.*\]"):
        get_task("heavvy")
    assert task_names("all") == list(TASKS) and task_names("heavy, light") == ["heavy", "light"]
    with pytest.raises(ValueError, match="valid"):
        task_names("heavy,nope")


def test_the_traffic_context_names_the_task_and_ignores_agent_side_options():
    assert context_key(EnvConfig(**get_task("heavy").env_options(observation="rich", action="seconds"))) == "heavy"
    assert context_key(EnvConfig(scenario="nominal", plant="metanet")) == "nominal-metanet"
    assert context_key(EnvConfig(scenario="lane-drop", plant="metanet")) == "lane-drop-metanet"  # outside the suite
    assert context_key(EnvConfig(demand_scale=1.2)) == ""  # no task: nothing may ship for it
    assert context_key(EnvConfig(demand_scale=1.1, capacity_drop=0.2)) == ""  # heavy's demand, another plant setting


def _json_records(capsys, argv) -> list[dict]:
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_by_task_runs_its_options_and_records_its_name(capsys):
    heavy = _json_records(capsys, ["evaluate", "--task", "heavy", "--policy", "no-metering", "--seeds", "0", "--json"])
    nominal = _json_records(capsys, ["evaluate", "--policy", "no-metering", "--seeds", "0", "--json"])
    assert [r["task"] for r in heavy] == ["heavy"] and heavy[0]["scenario"] == "nominal"
    assert "task" not in nominal[0]  # run by scenario
    # heavy is nominal x 1.1: the same day with more vehicles
    assert heavy[0]["throughput"] > nominal[0]["throughput"] and heavy[0]["tts"] > nominal[0]["tts"]
    by_options, _ = run_policy(resolve_policy("no-metering", "nominal"), RunSpec.of_scenario("nominal", demand_scale=1.1), [0])
    assert by_options[0]["tts"] == heavy[0]["tts"] == run_task("no-metering", "heavy", [0])[0][0]["tts"]


def test_explicit_options_that_contradict_the_task_fail_clearly(capsys):
    for argv, flag in ((["--task", "nominal-metanet", "--plant", "ctm"], "--plant"),
                       (["--task", "heavy", "--scenario", "lane-drop"], "--scenario")):
        capsys.readouterr()
        assert main(["evaluate", "--policy", "no-metering", "--seeds", "0", *argv]) == 2
        err = capsys.readouterr().err
        assert f"{flag} " in err and "contradicts task" in err
    assert main(["evaluate", "--task", "nominal-metanet", "--plant", "metanet", "--policy", "no-metering", "--seeds", "0",
                 "--json"]) == 0  # repeating the task's own option is fine
    capsys.readouterr()
    assert main(["evaluate", "--task", "nope", "--policy", "no-metering", "--seeds", "0"]) == 2
    assert "valid: ['nominal'" in capsys.readouterr().err
    assert main(["map", "--task", "heavy", "--seeds", "0"]) == 2  # the map sweeps the demand scale itself
    assert "sweeps the demand scale" in capsys.readouterr().err
    with pytest.raises(ValueError, match="not the task's"):  # a traffic override changes the task
        run_task("no-metering", "heavy", [0], env_overrides={"demand_scale": 1.3})


def test_conflicting_options_are_reported_with_the_flag(capsys):
    assert main(["simulate", "--task", "heavy", "--capacity-drop", "0.2"]) == 2
    err = capsys.readouterr().err
    assert "--capacity-drop 0.2 contradicts task 'heavy'" in err and "capacity_drop=0.1" in err


def test_summaries_keep_tasks_apart_even_on_one_scenario():
    recs = run_task("no-metering", "heavy", [0, 1])[0] + run_task("alinea", "heavy", [0, 1])[0]
    recs += run_policy(resolve_policy("no-metering", "nominal"), RunSpec.of_scenario("nominal"), [0, 1])[0]
    rows = summarize(recs)
    assert [(r.get("task"), r["policy"]) for r in rows] == [(None, "no-metering"), ("heavy", "no-metering"),
                                                             ("heavy", "alinea")]
    heavy_ref = np.mean([r["tts"] for r in recs if r.get("task") == "heavy" and r["policy"] == "no-metering"])
    assert rows[2]["tts_diff_vs_ref_pct"] == pytest.approx(100 * (rows[2]["tts"] - heavy_ref) / heavy_ref)
    table = markdown_table(rows)
    assert table.startswith("| task | scenario | policy |") and "| heavy | nominal | alinea |" in table
    assert "| — | nominal | no-metering |" in table


def test_ppo_resolves_the_shipped_model_of_a_task():
    metanet = resolve_policy("ppo", "nominal", task="nominal-metanet")  # agents/models/metanet-nominal
    assert metanet.name == "ppo" and set(metanet.env_options) <= AGENT_OPTIONS  # the traffic is the task's
    assert resolve_policy("ppo", "lane-drop", task="lane-drop").name == "ppo"
    assert resolve_policy("ppo", "nominal", task="heavy").name == "ppo"  # agents/models/heavy
    with pytest.raises(ValueError, match="no shipped ppo model for task 'light'.*shipped:"):
        resolve_policy("ppo", "nominal", task="light")  # never nominal's model


def test_tuned_parameters_for_heavy_are_its_own(monkeypatch):
    heavy = get_task("heavy")
    ctx = ControllerContext.from_env(RampMeteringVectorEnv(1, observation="rich", **heavy.env_options()))
    assert ctx.context == "heavy" != ControllerContext.from_env(RampMeteringVectorEnv(1, observation="rich")).context
    assert set(tuned.TUNABLE) - set(tuned.tunable_policies()) == {"alinea-weather", "hero-weather", "alinea-calendar",
                                                                  "hero-calendar", "alinea-roadworks", "hero-roadworks"}
    for policy in tuned.tunable_policies():
        data = tuned.load_tuned(policy, "heavy")
        assert data["task"] == "heavy" and data["env_options"] == dict(heavy.env_options())
        assert data["validation_days"] == "100-149" and data["command"].startswith(f"ramp-env tune --policy {policy} --task heavy")
        assert data["objective_tuned_vehh"] <= data["objective_default_vehh"]
    ctrl = make_controller("alinea-tuned", ctx)
    assert ctrl.params.k_i_s_per_pct == pytest.approx(tuned.load_tuned("alinea", "heavy")["params"]["k_i_s_per_pct"])
    # a demand no task has: no tuned parameters, rather than another context's
    other = ControllerContext.from_env(RampMeteringVectorEnv(1, observation="rich", demand_scale=1.2))
    with pytest.raises(ValueError, match="options no task has"):
        make_controller("alinea-tuned", other)
    # the oracle warm-starts from heavy's tuned controllers
    starts: list[set] = []

    class Planned(Exception):
        pass

    def fake_plan(snapshots, network, scenario, config, warm, params, day_keys=None, draws=1, optimizer="cmaes"):
        starts.append(set(warm))
        raise Planned

    monkeypatch.setattr(oracle, "plan_days", fake_plan)
    with pytest.raises(Planned):
        run_task("oracle", "heavy", [100])
    assert starts[-1] == set(CLASSICAL) - set(tuned.INFORMED_TUNED)


def test_tuning_a_task_reads_validation_days_only_and_writes_its_file(tmp_path, monkeypatch):
    monkeypatch.setattr(tuned, "PARAMS_DIR", tmp_path)
    seen: list[tuple[int, ...]] = []

    def fake_run(policy, spec, seeds, trace=False, draws=None):
        seen.append(tuple(seeds))
        assert dict(spec.options) == {"scenario": "nominal", "demand_scale": 0.9}
        return [{"tts": 900.0 + np.random.default_rng(len(seen)).random()} for _ in seeds], None

    monkeypatch.setattr(agents.rollout, "run_policy", fake_run)
    assert main(["tune", "--task", "light", "--policy", "ip", "--trials", "7", "--days", "50", "--no-progress",
                 "--out", str(tmp_path / "out"), "--update-shipped"]) == 0
    data = json.loads((tmp_path / "light-ip.json").read_text())
    assert data == json.loads((tmp_path / "out" / "light-ip.json").read_text())
    assert data["context"] == data["task"] == "light" and data["budget"]["trials"] == 7
    assert {s for run in seen for s in run} == set(range(100, 150)) <= set(seed_ranges.VALIDATION)
    with pytest.raises(ValueError, match="validation days only"):
        tuning.objective("ip", get_task("light").env_options(), [0, 100], {})
    assert main(["tune", "--task", "light", "--scenario", "nominal"]) == 2  # a task names its scenario
    with pytest.raises(ValueError, match="per suite task or built-in scenario"):
        tuning.tune("ip", {"scenario": "nominal", "demand_scale": 1.2}, trials=1, days=1)


def test_the_task_table_renders_every_task_and_the_doc_has_it(capsys):
    table = tasks_markdown()
    capsys.readouterr()
    assert main(["tasks"]) == 0 and capsys.readouterr().out == table
    for task in TASKS.values():
        assert f"| `{task.name}` | `{task.env_id}` |" in table
    assert "do-no-harm" in table and "share of the reference" in table
    assert table in DOC.read_text(), "docs/tasks.md: paste `ramp-env tasks` (the table from TASKS)"
