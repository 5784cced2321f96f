"""Training, evaluation harness, plots and the ramp-env CLI, end to end on small cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents import cli
from agents.evaluation import evaluate
from agents.model_folder import load_trained
from agents.registry import resolve_policy
from agents.results import markdown_table, write_results
from agents.rollout import RunSpec
from agents.seeds import TEST, TRAIN, VALIDATION, parse_seeds
from agents.statistics import mean_ci, summarize, t_quantile_975
from agents.training import train
from conftest import load_script


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    return train("nominal", 2048, "fast", out, seed=0, eval_every_steps=1024, eval_episodes=2, progress_bar=False)


def test_seed_ranges_are_disjoint_and_parse():
    assert set(TEST).isdisjoint(VALIDATION) and max(VALIDATION) < TRAIN.start
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    with pytest.raises(ValueError, match="bad seed list"):
        parse_seeds("a-b")


@pytest.mark.slow
def test_tiny_training_run_writes_a_loadable_model(tiny_model):
    meta = json.loads((tiny_model / "meta.json").read_text())
    assert meta["timesteps"] >= 2048 and meta["scenario"] == "nominal"
    assert (tiny_model / "eval" / "evaluations.npz").is_file()
    model, normalize, options = load_trained(tiny_model)
    obs = np.random.default_rng(0).uniform(0, 1, (5, 14)).astype(np.float32)
    a1 = model.predict(normalize(obs), deterministic=True)[0]
    model2, normalize2, _ = load_trained(tiny_model)
    a2 = model2.predict(normalize2(obs), deterministic=True)[0]
    np.testing.assert_array_equal(a1, a2)
    assert options == {"observation": "default", "action": "normalized"}


def test_harness_on_two_seeds_and_the_same_numbers_everywhere(tmp_path, tiny_model):
    records = evaluate(["no-metering", "alinea", str(tiny_model)], [RunSpec.of_scenario("nominal")], [0, 1])
    assert len(records) == 6 and {r["seed"] for r in records} == {0, 1}
    summary = summarize(records)
    alinea = [r for r in records if r["policy"] == "alinea"]
    nm = [r for r in records if r["policy"] == "no-metering"]
    row = next(s for s in summary if s["policy"] == "alinea")
    assert row["tts"] == pytest.approx(np.mean([r["tts"] for r in alinea]))
    assert row["tts_diff_vs_ref"] == pytest.approx(np.mean([a["tts"] - b["tts"] for a, b in zip(alinea, nm)]))
    paths = write_results(records, summary, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["records"] == records
    assert f"{row['tts']:.0f} ± {row['tts_ci95']:.0f}" in paths["markdown"].read_text()
    assert paths["csv"].read_text().count("\n") == 7
    # a single env run gives the same KPIs as the harness's vector env
    from ramp_env.envs.env import RampMeteringEnv

    env = RampMeteringEnv(metering=False, observation="rich")
    env.reset(seed=1)
    while True:
        *_, term, _, info = env.step(np.zeros(3, np.float32))
        if term:
            break
    assert info["kpis"]["tts_vehh"] == pytest.approx(nm[1]["tts"], rel=1e-12)


def test_statistics():
    assert t_quantile_975(10) == pytest.approx(2.228, abs=2e-3)
    assert t_quantile_975(30) == pytest.approx(2.042, abs=2e-3)
    m, ci = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and ci == pytest.approx(4.303 * 1.0 / np.sqrt(3), rel=1e-3)


def test_bad_policy_names_and_paths():
    with pytest.raises(ValueError, match=r"unknown policy 'dqn': valid are \['no-metering'"):
        resolve_policy("dqn", "nominal")
    with pytest.raises(ValueError, match="unknown policy"):
        resolve_policy("/no/such/model.zip", "nominal")


def test_cli_evaluate_json(capsys):
    assert cli.main(["evaluate", "--policy", "alinea,ip", "--scenario", "lane-drop", "--seeds", "0-1", "--json"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert len(records) == 4
    for r in records:
        assert {"policy", "scenario", "seed", "tts", "ttd", "mean_speed"} <= set(r)


@pytest.mark.slow
def test_cli_evaluate_oracle_and_mpc_records_with_the_oracle_below_every_policy(capsys):
    argv = ["evaluate", "--policy", "oracle,mpc,alinea,no-metering", "--scenario", "nominal", "--seeds", "0-1", "--json"]
    assert cli.main(argv) == 0
    records = json.loads(capsys.readouterr().out)
    assert len(records) == 8
    by = {(r["policy"], r["seed"]): r for r in records}
    for seed in (0, 1):
        assert not by[("oracle", seed)]["causal"] and by[("mpc", seed)]["causal"]
        for p in ("mpc", "alinea", "no-metering"):
            assert by[("oracle", seed)]["tts"] <= by[(p, seed)]["tts"] + 1e-9


@pytest.mark.slow
def test_cli_compare_plot_and_simulate(tmp_path, tiny_model, capsys):
    out = tmp_path / "res"
    assert cli.main(["compare", "--seeds", "0-1", "--policies", f"no-metering,alinea,ip,{tiny_model}",
                     "--scenarios", "nominal", "--out", str(out), "--no-progress"]) == 0
    for name in ("runs.json", "runs.csv", "summary.md", "comparison.png", "traces.npz"):
        assert (out / name).is_file(), name
    for kind in ("segments", "ramps", "spacetime"):
        assert (out / "figures" / f"nominal_day0_{kind}.png").is_file(), kind
    assert "| nominal | alinea |" in capsys.readouterr().out
    assert cli.main(["plot", str(out), "--out", str(tmp_path / "p1"), "--day", "1"]) == 0
    assert (tmp_path / "p1" / "figures" / "nominal_day1_spacetime.png").is_file()
    assert cli.main(["plot", str(tiny_model.parent), "--out", str(tmp_path / "p2")]) == 0
    assert (tmp_path / "p2" / "learning_curves_nominal.png").is_file()
    capsys.readouterr()
    assert cli.main(["simulate", "--scenario", "nominal", "--policy", "ip"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["policy"] == "ip" and rec["seed"] is None and rec["tts"] > 0


def test_cli_map_writes_the_table_and_figure_and_rebuilds_from_its_runs(tmp_path, capsys):
    from agents.regime_map import map_rows, map_table

    out = tmp_path / "map"
    assert cli.main(["map", "--scales", "0.9,1.1", "--policies", "alinea,fixed-time", "--seeds", "0-2", "--out", str(out),
                     "--no-progress"]) == 0
    table = (out / "summary.md").read_text()
    assert (out / "map.png").is_file() and table in capsys.readouterr().out
    rows = [line for line in table.splitlines() if line.startswith("| 0.9") or line.startswith("| 1.1")]
    assert len(rows) == 2 and all(line.count("%") == 2 for line in rows)  # one cell per policy and scale
    records = json.loads((out / "runs.json").read_text())["records"]
    assert {r["demand_scale"] for r in records} == {0.9, 1.1} and len(records) == 2 * 3 * 3
    assert map_table(map_rows(records, "nominal")) == table  # the map is a function of its runs


@pytest.mark.slow
def test_cli_train_and_bench(tmp_path, capsys):
    assert cli.main(["train", "--timesteps", "512", "--out", str(tmp_path / "m"), "--eval-every", "256", "--no-progress"]) == 0
    assert (tmp_path / "m" / "model.zip").is_file()
    assert cli.main(["train", "--plant", "metanet", "--preset", "fast", "--timesteps", "512", "--out", str(tmp_path / "m2"),
                     "--eval-every", "256", "--no-progress"]) == 0
    assert "model" not in load_trained(tmp_path / "m2")[2]  # the plant is the evaluation's choice, not the agent's
    # one learning-curve figure per suite task (here nominal and nominal-metanet), never two plants' curves on one scale
    assert cli.main(["plot", str(tmp_path), "--out", str(tmp_path / "plots"), "--references", ""]) == 0
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["learning_curves_nominal-metanet.png",
                                                                      "learning_curves_nominal.png"]
    capsys.readouterr()
    assert cli.main(["bench", "--seconds", "0.05"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["simulator"]["batch_1_scenario_cycles_per_s"] > 0 and "native_N1024_env_steps_per_s" in report["env"]["vector"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--policy", "dqn"], "unknown policy 'dqn'"),
        (["evaluate", "--policy", "alinea", "--scenario", "rush"], "unknown scenario 'rush'"),
        (["evaluate", "--policy", "alinea", "--seeds", "x"], "bad seed list"),
        (["plot", "/no/such/folder"], "no runs.json"),
    ],
)
def test_cli_bad_input_is_one_clear_line_and_nonzero(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("ramp-env: error:")


def test_summary_markdown_lists_every_policy():
    records = evaluate(["no-metering", "alinea"], [RunSpec.of_scenario("nominal")], [3])
    table = markdown_table(summarize(records))
    assert "| nominal | no-metering | 1 |" in table and "| nominal | alinea | 1 |" in table


def test_summary_markdown_reports_the_gain_positive_for_less_time_spent():
    base = {"scenario": "nominal", "causal": True, "ttd": 1.0, "mean_speed": 1.0, "max_queue": 0.0, "time_above_storage": 0.0}
    records = [{**base, "policy": p, "seed": s, "tts": tts} for s in (0, 1)
               for p, tts in (("no-metering", 100.0 + s), ("alinea", 90.0 + s), ("ip", 104.0 + 2 * s))]
    rows = {r["policy"]: r for r in summarize(records)}
    assert rows["alinea"]["tts_diff_vs_ref"] == pytest.approx(-10.0)  # the record field keeps the difference
    table = markdown_table(list(rows.values()))
    assert "TTS gain vs no-metering (veh h) | TTS gain % |" in table and "positive = less time spent" in table
    assert "| nominal | alinea | 2 | 90 ± 6 |" in table and "| +10 ± 0 | +10.0 |" in table  # 10 veh h less: +10
    assert "| -4 ± 6 |" in table  # iP spends more: a negative gain


def test_paper_claim_verdicts_say_reproduced_only_where_the_ci_excludes_zero():
    claims = load_script("reproduce_paper_claims")
    assert claims.sign_verdict(-39.0, 67.0, -1) == "same sign, not significant"  # the old "reproduced" of claim 1
    assert claims.sign_verdict(-39.0, 20.0, -1) == "reproduced"
    assert claims.sign_verdict(+5.0, 20.0, -1) == "not reproduced (opposite sign)"
    assert claims.sign_verdict(+50.0, 20.0, -1) == "not reproduced (opposite sign, significant)"
    assert claims.sign_verdict(0.0, 0.0, -1) == "not reproduced (no difference)"
    assert claims.closeness_verdict(1.0, 8.0).startswith("consistent") and claims.closeness_verdict(30.0, 8.0).startswith("not")


@pytest.mark.slow
def test_training_interrupted_by_sigint_keeps_scorable_folders_and_resumes_to_the_same_steps(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from agents.evaluation import run_task
    from agents.registry import resolve_policy

    out = tmp_path / "run"
    argv = [sys.executable, "-m", "agents.cli", "train", "--task", "nominal", "--preset", "fast", "--timesteps", "57600",
            "--eval-every", "5760", "--out", str(out), "--no-progress"]
    # a shell's background job starts with SIGINT ignored, and a child inherits that: give it the default
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while not (out / "last" / "meta.json").is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("ramp-env: train interrupted; kept ") and "--resume continues" in err
    kept = json.loads((out / "last" / "meta.json").read_text())
    assert kept["complete"] is False and 0 < kept["timesteps"] < 57600
    with pytest.raises(ValueError, match="training incomplete"):
        resolve_policy(str(out), "nominal")
    for kept_model in ("last", "best"):  # the interrupted run's models score
        assert run_task(str(out / kept_model), "nominal", [0])[0][0]["tts"] > 0
    again = subprocess.run(argv, capture_output=True, text=True)
    assert again.returncode == 2 and "holds a run already" in again.stderr
    resumed = subprocess.run([*argv, "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    meta = json.loads((out / "meta.json").read_text())
    assert meta["complete"] and meta["timesteps"] == 57600 and meta["resumed_at"] == kept["timesteps"]
    assert meta["training_days_drawn"] > kept["training_days_drawn"]
    assert run_task(str(out), "nominal", [0])[0][0]["tts"] > 0
