"""The agents' validation-day pick for score 2 (scripts/agent_selection.py, docs/agent_selection.json): its shipped
summaries recomputed from its cases, its candidates the shipped submissions, sampled cases rerun."""

import pytest

from agents.seeds import VALIDATION, parse_seeds
from conftest import script_study


@pytest.fixture(scope="module")
def study():
    return script_study("agent_selection")


def test_every_task_of_the_protocol_has_a_pick_among_its_submitted_agents(study):
    from agents.protocol.grid_score import protocol

    script, tasks = study
    assert list(tasks) == list(protocol()["tasks"])
    for name, data in tasks.items():
        assert data["agents"] == script.candidates(name) and data["selected"] in data["agents"], name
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


def test_the_script_refuses_test_days_and_unknown_tasks(study):
    script, _ = study
    with pytest.raises(SystemExit, match="validation days"):
        script.main(["--tasks", "rain", "--days", "0-3"])
    with pytest.raises(SystemExit, match="unknown"):
        script.main(["--tasks", "rainy"])


@pytest.mark.slow
def test_sampled_cases_rerun_to_the_shipped_tts(study):
    script, tasks = study
    data = tasks["lane-drop-vsl"]
    days, draws = parse_seeds(data["days"]), parse_seeds(data["draws"])
    live = script.run("lane-drop-vsl", days[:2], draws[:2])
    index = [i * len(draws) + k for i in range(2) for k in range(2)]  # day-major cases
    for policy, tts in live["tts"].items():
        assert tts == pytest.approx([data["tts"][policy][i] for i in index], rel=1e-6), policy
