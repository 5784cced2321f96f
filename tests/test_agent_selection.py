"""The agents' validation-day pick for score 2 (scripts/agent_selection.py, docs/agent_selection.json): its shipped
summaries recomputed from its cases, its candidates the shipped submissions, sampled cases rerun."""

import pytest

from agents.seeds import VALIDATION, parse_seeds
from conftest import script_study


@pytest.fixture(scope="module")
def study():
    return script_study("agent_selection")


def test_every_task_of_the_protocol_has_a_pick_among_its_submitted_agents(study):
    from agents.protocol.grid_leaderboard import agent_submissions
    from agents.protocol.grid_score import protocol

    script, tasks = study
    assert list(tasks) == list(protocol()["tasks"])
    subs = agent_submissions()
    for name, data in tasks.items():
        assert data["agents"] == script.candidates(name, subs) and data["selected"] in data["agents"], name
        assert data["comparison"] == protocol()["tasks"][name]["comparison"]
        assert all(d in VALIDATION for d in parse_seeds(data["days"]))
        n_cases = len(parse_seeds(data["days"])) * len(parse_seeds(data["draws"]))
        assert all(len(v) == n_cases for v in data["tts"].values())


def test_the_shipped_summaries_are_what_the_cases_give(study):
    script, tasks = study
    for name, data in tasks.items():
        s = script.summary(data)
        assert data["selected"] == s["selected"], name
        picked = data["diff_vs_comparison"][data["selected"]]["diff_pct"]
        assert picked == min(r["diff_pct"] for r in data["diff_vs_comparison"].values())
        for agent, row in s["diff_vs_comparison"].items():
            assert data["diff_vs_comparison"][agent]["diff_pct"] == pytest.approx(row["diff_pct"], abs=1e-3)
            lo, hi = data["diff_vs_comparison"][agent]["diff_pct_ci95"]
            assert lo <= row["diff_pct"] <= hi


def test_the_script_refuses_test_days_unknown_tasks_and_other_runs_files(study, tmp_path):
    from agents import files

    script, tasks = study
    with pytest.raises(SystemExit, match="validation days"):
        script.main(["--tasks", "rain", "--days", "0-3"])
    with pytest.raises(SystemExit, match="unknown"):
        script.main(["--tasks", "rainy"])
    files.write_json(tmp_path / "rain.json", tasks["rain"])  # made for days 140-179
    with pytest.raises(SystemExit, match="made for days 140-179"):
        script.main(["--tasks", "rain", "--days", "140-149", "--out", str(tmp_path), "--table"])


def test_the_pick_is_the_lowest_mean_and_none_without_agents(study):
    script, _ = study
    day = {"no-metering": [100.0, 100.0], "base": [90.0, 90.0]}
    data = {"days": "100-101", "draws": "1", "comparison": "base", "agents": ["b", "a"],
            "tts": {**day, "a": [89.0, 89.5], "b": [89.0, 89.5]}}
    assert script.summary(data)["selected"] == "a"  # a tie: the first name
    data["tts"]["b"] = [88.0, 89.0]
    assert script.summary(data)["selected"] == "b"
    assert script.summary(data)["diff_vs_comparison"]["b"]["diff_pct"] == pytest.approx(-1.5)
    assert script.summary({**data, "agents": []})["selected"] is None


@pytest.mark.slow
def test_sampled_cases_rerun_to_the_shipped_tts(study):
    script, tasks = study
    data = tasks["lane-drop-vsl"]
    days, draws = parse_seeds(data["days"]), parse_seeds(data["draws"])
    live = script.run("lane-drop-vsl", days[:2], draws[:2])
    index = [i * len(draws) + k for i in range(2) for k in range(2)]  # day-major cases
    for policy, tts in live["tts"].items():
        assert tts == pytest.approx([data["tts"][policy][i] for i in index], rel=1e-6), policy
