"""Tuned classical controllers: tuning reads validation days only, writes a self-describing file,
and the ``-tuned`` policies read the shipped file of the env's traffic context (its task)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import agents.rollout
import agents.tuning as tuning
import baselines.tuned as tuned
from agents import seeds as seed_ranges
from agents.actors import CLASSICAL
from agents.cli import main
from agents.registry import resolve_policy
from agents.rollout import RunSpec, run_policy
from baselines import CONTROLLERS, ControllerContext, make_controller
from baselines.tuned import TUNABLE, TUNED, INFORMED_TUNED, tunable_policies
from ramp_env.suite import context_key
from ramp_env.task.config import EnvConfig
from ramp_env.envs.vector_env import RampMeteringVectorEnv

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_motorway"


@pytest.fixture
def params_dir(tmp_path, monkeypatch):
    """An empty parameter folder in place of the shipped one."""
    monkeypatch.setattr(tuned, "PARAMS_DIR", tmp_path)
    return tmp_path


def test_tuning_never_reads_a_test_seed(params_dir, monkeypatch):
    seen: list[int] = []

    def fake_run(policy, spec, seeds, trace=False, draws=None):
        seen.extend(seeds)
        return [{"tts": 1000.0 + np.random.default_rng(len(seen)).random()} for _ in seeds], None

    monkeypatch.setattr(agents.rollout, "run_policy", fake_run)
    for policy in tunable_policies():
        tuning.tune(policy, {"scenario": "nominal", "plant": "ctm"}, trials=8, days=100)
    with pytest.raises(ValueError, match="reads the weather"):
        tuning.tune("hero-weather", {"scenario": "nominal", "plant": "ctm"}, trials=8, days=100)
    # 'all' (policies None): in each context the controllers it has the readings for
    assert tuning.readings({"scenario": "nominal"}) == () and tuning.readings({"scenario": "rain"}) == ("weather",)
    assert tuning.readings({"scenario": "calendar"}) == ("calendar",)
    assert tunable_policies(("weather",)) == [*tunable_policies(), "alinea-weather", "hero-weather"]
    ran = [r["tunes"] for r in tuning.tune_all(None, [("nominal", {"scenario": "nominal"})], trials=2, days=2)]
    assert ran == tunable_policies() == ["alinea", "pi-alinea", "ip", "hero"]
    assert seen and set(seen) <= set(seed_ranges.VALIDATION)
    assert not set(seen) & set(seed_ranges.TEST) and not set(seen) & set(range(1000, 2000))
    with pytest.raises(ValueError, match="validation days only"):
        tuning.objective("alinea", {"scenario": "nominal"}, [5, 100], {})
    with pytest.raises(ValueError, match="--days"):
        tuning.validation_days(101)


def test_tune_writes_the_file_the_tuned_policy_reads(params_dir, tmp_path):
    assert main(["tune", "--policy", "alinea", "--scenario", "nominal", "--trials", "7", "--days", "3",
                 "--no-progress", "--out", str(tmp_path / "out"), "--update-shipped"]) == 0
    data = json.loads((params_dir / "nominal-alinea.json").read_text())
    assert data == json.loads((tmp_path / "out" / "nominal-alinea.json").read_text())
    assert data["validation_days"] == "100-102" and data["budget"]["trials"] == 7 and data["budget"]["days"] == 3
    assert data["command"].startswith("ramp-env tune --policy alinea --scenario nominal --plant ctm --trials 7 --days 3")
    assert data["objective_tuned_vehh"] <= data["objective_default_vehh"]  # the default is the first trial
    assert {"date", "ramp_env_version", "params"} <= set(data)
    # the tuned policy runs with exactly those parameters and reproduces the objective
    venv = RampMeteringVectorEnv(1, observation="rich")
    ctrl = make_controller("alinea-tuned", ControllerContext.from_env(venv))
    assert ctrl.params.setpoint_fraction == pytest.approx(data["params"]["setpoint_fraction"])
    assert ctrl.adaptive is None
    recs, _ = run_policy(resolve_policy("alinea-tuned", "nominal"), RunSpec.of_scenario("nominal"), [100, 101, 102])
    assert np.mean([r["tts"] for r in recs]) == pytest.approx(data["objective_tuned_vehh"], abs=0.006)


def test_missing_parameters_name_the_file_and_list_the_shipped_ones(params_dir):
    (params_dir / "nominal-hero.json").write_text(json.dumps({"params": {}}))
    venv = RampMeteringVectorEnv(1, observation="rich", plant="metanet")
    with pytest.raises(ValueError, match=r"nominal-metanet-ip\.json.*shipped: \['nominal-hero'\].*ramp-env tune "
                                         r"--policy ip --task nominal-metanet"):
        make_controller("ip-tuned", ControllerContext.from_env(venv))
    venv = RampMeteringVectorEnv(1, observation="rich", scenario=str(EXAMPLE / "scenario.toml"),
                                 network=str(EXAMPLE / "network.toml"))
    with pytest.raises(ValueError, match="not for a scenario file, another network"):
        make_controller("hero-tuned", ControllerContext.from_env(venv))
    assert main(["evaluate", "--policy", "ip-tuned", "--seeds", "100", "--plant", "metanet", "--no-progress"]) == 2


def test_every_tuned_policy_ships_for_both_scenarios_and_plants():
    """The files tuned per plant and scenario load under their context's key (the task's name,
    lane-drop-metanet outside the suite), and were tuned on that plant and scenario."""
    for plant in tuning.PLANTS:
        for scenario in tuning.SCENARIOS:
            context = context_key(EnvConfig(scenario=scenario, plant=plant))
            assert context == {("ctm", "nominal"): "nominal", ("metanet", "nominal"): "nominal-metanet",
                               ("ctm", "lane-drop"): "lane-drop", ("metanet", "lane-drop"): "lane-drop-metanet"}[plant, scenario]
            for policy in tunable_policies():
                data = tuned.load_tuned(policy, context)
                assert (data["plant"], data["scenario"]) == (plant, scenario)
                assert set(data["params"]) == {k.name for k in TUNABLE[policy].knobs}
                assert data["validation_days"].startswith("100-") and data["command"].startswith("ramp-env tune")
    assert set(TUNED) <= set(CONTROLLERS) and "hero" in CONTROLLERS


def test_hero_tuned_knobs_keep_release_below_activation():
    spec = TUNABLE["hero"]
    for x in np.random.default_rng(0).random((50, len(spec.knobs))):
        p = spec.params(spec.from_unit(x))
        assert p.release < p.activation
    assert spec.params(spec.defaults()) == tuned.HeroParams()


class _Planned(Exception):
    pass


@pytest.mark.slow
def test_oracle_warm_starts_from_every_classical_controller_and_the_tuned_ones_where_they_ship(monkeypatch):
    import baselines.oracle as oracle

    starts: list[set] = []

    def fake_plan(snapshots, network, scenario, config, warm, params, day_keys=None, draws=1, optimizer="cmaes"):
        starts.append(set(warm))
        raise _Planned

    monkeypatch.setattr(oracle, "plan_days", fake_plan)
    with pytest.raises(_Planned):
        run_policy(resolve_policy("oracle", "nominal"), RunSpec.of_scenario("nominal"), [100])
    assert starts[-1] == set(CLASSICAL) - set(INFORMED_TUNED) and "mpc" not in starts[-1]
    assert {"hero", *TUNED} - set(INFORMED_TUNED) <= starts[-1]
    with pytest.raises(_Planned):  # a custom motorway: no tuned parameters ship for it
        run_policy(resolve_policy("oracle", "x"),
                   RunSpec.of_scenario(str(EXAMPLE / "scenario.toml"), network=str(EXAMPLE / "network.toml")), [100])
    assert starts[-1] == set(CLASSICAL) - set(TUNED)
