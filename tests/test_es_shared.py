"""The shared per-ramp linear correction (agents/es_shared.py): its zero head is its base on any
motorway, one head acts the same at every ramp, candidates share their cases, a search's folder runs
as the policy it validated, and tasks whose ramps' views differ are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.es_shared import SharedEsConfig, mismatch, ramp_columns, run_heads, search, shared_es_policy, view_width
from agents.evaluation import run_task
from agents.residual import ResidualSpec
from agents.es_residual import ENV_OPTIONS
from agents.registry import resolve_policy
from agents.rollout import RunSpec
from agents.shipped_agents import shared_es_unavailable
from ramp_env.envs.vector_env import RampMeteringVectorEnv

DAYS, DRAWS = [100, 101, 102], [1, 2, 1]


@pytest.mark.parametrize("task, scope", [("nominal", "local"), ("corridor", "local"), ("corridor", "neighbours")])
def test_zero_head_is_the_base_bit_for_bit(task, scope):
    width = view_width(task, scope)
    tts, _ = run_heads(task, ResidualSpec("hero-tuned"), np.zeros(width), np.ones(width), np.zeros((1, width + 1)),
                       DAYS, DRAWS, scope=scope)
    base = [r["tts"] for r in run_task("hero-tuned", task, DAYS, draws=DRAWS, env_overrides={"action": "seconds"})[0]]
    assert tts[0].tolist() == base


def test_each_ramp_sees_its_own_merge_and_its_own_proposed_green():
    venv = RampMeteringVectorEnv(1, **RunSpec.of_task("corridor", **ENV_OPTIONS).options)
    cols = ramp_columns(venv)
    names = venv.task.observation_layout()
    width = venv.single_observation_space.shape[0]
    assert cols.shape == (venv.task.n_ramps, view_width("nominal"))
    for r, ramp in enumerate(venv.task.network.ramp_names):
        assert cols[r, -1] == width + r  # the ramp's own proposal, appended after the env's entries
        assert {names[c].split(" ")[1] for c in cols[r, :-1] if names[c].startswith("queue/storage")} == {ramp}
    wide = ramp_columns(venv, "neighbours")
    ramps = venv.task.network.ramp_names
    for r, ramp in enumerate(ramps):  # its own queue and its nearest neighbours' queues
        seen = {names[c].split(" ")[1] for c in wide[r, :-1] if names[c].startswith("queue/storage")}
        assert {ramp} < seen <= set(ramps[max(r - 1, 0):r + 2])


def test_candidates_run_on_common_cases_whatever_runs_beside_them():
    width = view_width("nominal")
    heads = np.random.default_rng(3).normal(0.0, 0.3, (3, width + 1))
    spec, mean, scale = ResidualSpec("hero-tuned"), np.zeros(width), np.ones(width)
    together, _ = run_heads("nominal", spec, mean, scale, heads, DAYS, DRAWS)
    alone, _ = run_heads("nominal", spec, mean, scale, heads[1:2], DAYS, DRAWS)
    # bit for bit on one machine; a tolerance for other CPUs' SIMD paths
    assert together[1] == pytest.approx(alone[0], rel=1e-12)
    assert not np.allclose(together[0], together[2])  # the heads act


@pytest.mark.slow
def test_search_writes_a_folder_that_runs_as_it_validated(tmp_path):
    cfg = SharedEsConfig(tasks=("nominal", "light"), generations=2, cases=2, popsize=3, stats_days=2, validate_every=1,
                         validation_days=(100, 101), validation_draws=(1,))
    out = search(cfg, tmp_path / "es", progress=lambda msg: None)
    meta = json.loads((out / "meta.json").read_text())
    assert [v["generation"] for v in meta["validations"]] == [0, 1, 2]
    assert meta["validations"][0]["vs_base_pct"] == 0.0
    chosen = meta["selected"]
    assert chosen["validation_vs_base_pct"] == min(v["vs_base_pct"] for v in meta["validations"])
    picked = next(v for v in meta["validations"] if v["generation"] == chosen["generation"])
    policy = shared_es_policy(out)
    for task in cfg.tasks:
        records, _ = run_task(policy, task, [100, 101], draws=[1, 1])
        assert np.mean([r["tts"] for r in records]) == pytest.approx(picked["tts_vehh"][task], abs=0.01)
    with pytest.raises(ValueError, match="holds a search already"):
        search(cfg, out, progress=lambda msg: None)


def test_a_neighbours_head_keeps_its_scope(tmp_path):
    cfg = SharedEsConfig(tasks=("light",), generations=1, cases=1, popsize=2, stats_days=1, validate_every=1,
                         validation_days=(100,), validation_draws=(1,), scope="neighbours")
    out = search(cfg, tmp_path / "es", progress=lambda msg: None)
    assert json.loads((out / "head.json").read_text())["observation_scope"] == "neighbours"
    assert len(json.loads((out / "head.json").read_text())["mean"]) == view_width("light", "neighbours")
    records, _ = run_task(shared_es_policy(out), "corridor", [100], draws=[1])  # its scope's columns there too
    assert records[0]["tts"] > 0
    with pytest.raises(ValueError, match="scope: unknown value 'global'; valid"):
        SharedEsConfig(scope="global")


@pytest.mark.slow
def test_two_workers_give_the_serial_search(tmp_path):
    cfg = SharedEsConfig(tasks=("light", "lane-drop"), generations=2, cases=2, popsize=3, stats_days=2,
                         validate_every=1, validation_days=(100, 101, 102), validation_draws=(1,))
    found = []
    for workers in (1, 2):
        out = search(cfg, tmp_path / f"w{workers}", progress=lambda msg: None, workers=workers)
        meta = json.loads((out / "meta.json").read_text())
        found.append((meta["selected"]["generation"], [v["vs_base_pct"] for v in meta["validations"]],
                      json.loads((out / "head.json").read_text())["w"]))
    assert found[0][0] == found[1][0]
    assert found[0][1] == pytest.approx(found[1][1], abs=1e-4) and found[0][2] == pytest.approx(found[1][2], abs=1e-9)


def test_the_shipped_head_runs_zero_shot_on_corridor_and_refuses_other_views():
    policy = resolve_policy("es-shared", "corridor", task="corridor")
    records, _ = run_task(policy, "corridor", [100], draws=[1])
    assert records[0]["tts"] > 0
    assert "es-shared does not run on task 'sensor-faults'" in shared_es_unavailable("sensor-faults", "sensor-faults")


@pytest.mark.parametrize("tasks, message", [
    (("nominal", "sensor-faults"), "views differ in size|entries"),
    (("nominal", "nominal-vsl"), "task 'nominal-vsl'"),
    (("nominal", "nominal"), "distinct"),
])
def test_tasks_whose_ramps_cannot_share_a_head_are_refused(tasks, message):
    with pytest.raises(ValueError, match=message):
        SharedEsConfig(tasks=tasks)


def test_mismatch_names_the_sizes():
    assert mismatch("nominal", view_width("nominal")) is None
    assert "entries here, the head's 3" in mismatch("corridor", 3)


@pytest.mark.slow
def test_the_docs_zero_shot_row_is_what_the_shipped_head_gives_on_its_held_out_cases():
    from conftest import ROOT, load_script

    study = load_script("es_residual_study")
    page = (ROOT / "docs" / "agents.md").read_text()
    block = page.split("<!-- es-shared-study -->")[1].split("<!-- /es-shared-study -->")[0]
    row = study.shared_study(ROOT / "agents" / "models" / "shared-es", ["corridor"], list(range(140, 180)), [1, 2, 3, 4])[0]
    assert not row["trained_on"] and row["base"] == "hero-tuned"
    line = next(r.strip() for r in block.splitlines() if r.strip().startswith("| corridor | no (zero-shot) |"))
    shown = [float(v) for v in line.split("|")[3].replace("*", "").split("±")]
    assert row["agent_minus_base_pct_of_dark"] == pytest.approx(shown, abs=0.006)  # 2 decimals; any CPU
    diff, half = row["agent_minus_base_pct_of_dark"]
    assert line.endswith("* |") == (abs(diff) > half)  # the page's mark: the CI excludes 0
