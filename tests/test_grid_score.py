"""Score version 2 on a toy grid: a tiny search on two validation days, scored against a toy protocol."""

import numpy as np
import pytest

from agents.protocol import grid_score, stochastic_plan
from agents.protocol.stochastic_plan import STOCHASTIC_PLAN, join, load, replay_on_draws, write
from conftest import TINY


def test_the_plan_is_one_and_dark_signals_zero(toy_grid):
    folder, proto = toy_grid
    data, _ = load("nominal", folder)
    rows = {r["policy"]: r for r in grid_score.shipped_rows(["nominal"], folder)}
    assert rows[STOCHASTIC_PLAN]["score"] == pytest.approx(1.0)
    assert rows["no-metering"]["score"] == pytest.approx(0.0, abs=1e-12)
    hero = rows["hero-tuned"]
    assert hero["diff_vs_comparison_vehh"] == 0.0 and not hero["significant"]
    assert hero["n_days"] == 2 and hero["n_draws"] == 3 and hero["cases"] == 6
    assert hero["comparison"] == "hero-tuned" and hero["score_version"] == 2


def test_a_policy_scored_live_matches_its_shipped_records(toy_grid):
    folder, _ = toy_grid
    live = grid_score.run_scores(["alinea"], ["nominal"], directory=folder)[0][0]
    shipped = next(r for r in grid_score.shipped_rows(["nominal"], folder) if r["policy"] == "alinea")
    assert live["score"] == pytest.approx(shipped["score"], rel=1e-9)
    assert live["diff_vs_comparison_vehh"] == pytest.approx(shipped["diff_vs_comparison_vehh"], rel=1e-9)


def test_the_plan_replays_from_its_file(toy_grid):
    from agents.evaluation import run_task

    folder, _ = toy_grid
    data, plan = load("nominal", folder)
    seeds, draws = stochastic_plan.cases(data["days"], data["draws"])
    recs = run_task(replay_on_draws(plan, len(data["draws"])), "nominal", seeds, draws=draws)[0]
    stored = grid_score.grid(data["records"], STOCHASTIC_PLAN, data["days"], data["draws"])
    np.testing.assert_allclose(grid_score.grid(recs, STOCHASTIC_PLAN, data["days"], data["draws"]), stored, rtol=1e-9)


def test_a_missing_case_is_named():
    with pytest.raises(ValueError, match=r"\(5, 1\)"):
        grid_score.grid([{"policy": "p", "seed": 5, "draw": 0, "tts": 1.0}], "p", [5], [0, 1])


def test_days_computed_apart_join_only_when_they_agree(toy_grid):
    folder, _ = toy_grid
    day = load("nominal", folder)
    with pytest.raises(ValueError, match="twice"):
        join([day, day])
    other = ({**day[0], "draws": [0, 1]}, day[1])
    with pytest.raises(ValueError, match="draws"):
        join([day, other])


def test_shipping_refuses_to_replace_other_grid_references(toy_grid, tmp_path):
    folder, _ = toy_grid
    stochastic_plan.ship("nominal", folder, tmp_path)
    data, plan = load("nominal", folder)
    data["records"][-1] = {**data["records"][-1], "tts": data["records"][-1]["tts"] + 1.0}
    write(data, plan, tmp_path / "other")
    with pytest.raises(ValueError, match="kept"):
        stochastic_plan.ship("nominal", tmp_path / "other", tmp_path)


@pytest.mark.slow
def test_a_run_resumes_from_its_finished_days(tmp_path):
    said = []
    args = (["light"], [160], [0, 1])
    kw = dict(out=tmp_path, search=TINY, plan_draws=(1000,))
    stochastic_plan.compute(*args, **kw, progress=said.append)
    first = load("light", tmp_path)[0]
    stochastic_plan.compute(*args, **kw, progress=said.append)
    assert said == ["light: day 160 done", "light: day 160 from its checkpoint"]
    assert load("light", tmp_path)[0]["records"] == first["records"]


@pytest.mark.slow
def test_days_run_as_ray_tasks_give_the_serial_runs_numbers(tmp_path):
    pytest.importorskip("ray")
    kw = dict(search=TINY, plan_draws=(1000,))
    stochastic_plan.compute(["light"], [161, 162], [0, 1], out=tmp_path / "serial", **kw)
    stochastic_plan.compute(["light"], [161, 162], [0, 1], out=tmp_path / "ray", ray="local", **kw)
    serial, ray_ = load("light", tmp_path / "serial"), load("light", tmp_path / "ray")
    assert ray_[0]["records"] == serial[0]["records"]
    np.testing.assert_array_equal(ray_[1]["green_s"], serial[1]["green_s"])


def test_the_aggregate_pools_the_tasks_intervals():
    rows = [{"policy": "p", "do_no_harm": False, "score": s, "violation": False, "diff_vs_comparison_pct": d,
             "diff_vs_comparison_pct_ci95": (d - 1.96, d + 1.96)} for s, d in ((0.5, 1.0), (0.7, 3.0))]
    agg = grid_score.aggregate(rows)[0]
    assert agg["mean_score"] == pytest.approx(0.6) and agg["diff_vs_comparison_pct"] == pytest.approx(2.0)
    harmless = grid_score.aggregate([{**r, "do_no_harm": True, "score": None} for r in rows])[0]
    assert harmless["mean_score"] is None and harmless["tasks_scored_as_shares"] == 0  # null in --json, not NaN
    half = agg["diff_vs_comparison_pct_ci95"][1] - 2.0
    assert half == pytest.approx(1.96 * (2 ** 0.5) / 2) and agg["significant"]


def test_the_readme_tables_name_every_task_and_policy(toy_grid):
    folder, _ = toy_grid
    rows = grid_score.shipped_rows(["nominal"], folder)
    table = grid_score.task_table(rows)
    assert table.count("\n| nominal |") == 1 and "hero-tuned: " in table and "40 × 64" not in table and "2 × 3" in table
    summary = grid_score.aggregate([r for r in rows if r["policy"] in ("hero-tuned", "alinea")])
    lines = grid_score.aggregate_markdown(summary).splitlines()
    assert [line.split(" | ")[0] for line in lines[2:]] == ["| hero-tuned", "| alinea"]  # the better one first
    hero = next(a for a in summary if a["policy"] == "hero-tuned")
    assert hero["diff_vs_comparison_pct"] == 0.0 and hero["tasks_scored_as_shares"] == 1


@pytest.mark.slow
def test_the_docs_score_2_references_are_the_shipped_ones():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "score_v2.md").read_text()
    block = page.split("<!-- table: score-v2 -->\n")[1].split("<!-- /table -->")[0]
    first = block.split("\n\n")[0] + "\n"
    tasks = [line.split(" | ")[0].lstrip("| ") for line in first.splitlines()[2:]]
    assert set(tasks) == {p.stem for p in stochastic_plan.GRID_DIR.glob("*.json")} - {"protocol"}, (
        "docs/score_v2.md lacks shipped tasks: python scripts/readme_tables.py --only score-v2,score-v2-aggregate --write")
    assert first == grid_score.task_table(grid_score.shipped_rows(tasks)), (
        "docs/score_v2.md's references differ from the shipped ones: python scripts/readme_tables.py --only score-v2 --write")


def test_the_docs_score_2_prose_quotes_its_table():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "score_v2.md").read_text()
    block = page.split("<!-- table: score-v2 -->\n")[1].split("<!-- /table -->")[0]
    prose = page.split("<!-- /table -->")[1]
    # the figures the reading of the tables quotes are the table's (rewritten with it, or the prose is stale)
    assert "**1.11** [1.02, 1.21]" in prose and "| nominal-vsl | ppo | 1.11 [1.02, 1.21] | -1.05 [-1.55, -0.57] * |" in block
    assert "1.05 % of dark signals' TTS\n[0.57, 1.55]" in prose
    assert "0.11 % [0.01, 0.20]" in prose and "| lane-drop-vsl | ppo | +0.30 % [-0.05, +0.75] (do no harm) | -0.11 [-0.20, -0.01] * |" in block
    assert "**1.44** [1.36, 1.54]" in prose and "| corridor | 40 × 64 | share | 2.94 [2.55, 3.27] | 2.69 [2.02, 4.13] | hero-tuned: 1.44 [1.36, 1.54] |" in block
    assert "`pi-alinea-tuned` 0.76 [0.62, 0.90]" in prose and "| rain | 40 × 64 | share | 2.82 [2.15, 3.55] | 2.38 [1.63, 4.08] | pi-alinea-tuned: 0.76 [0.62, 0.90] |" in block
    assert "**1.03** [0.97, 1.09]" in prose and "hero-calendar-tuned: 1.03 [0.97, 1.09] |" in block
    assert "**2.38 %** [1.77, 3.05]" in prose and "| snow | 40 × 64 | do no harm | 2.67 [2.02, 3.38] | +6.47 % [+3.44, +10.30] gain vs dark | hero-weather-tuned: +2.38 % [+1.77, +3.05] (do no harm) |" in block
    assert "by 0.26–0.39 % of dark TTS on the last three" in prose and all(row in block for row in (
        "| rain | ppo-residual | 0.65 [0.53, 0.79] | +0.29 [+0.04, +0.58] * |",
        "| snow | ppo-residual | +1.99 % [+1.39, +2.67] (do no harm) | +0.39 [+0.14, +0.70] * |",
        "| calendar | ppo-residual | 0.96 [0.88, 1.02] | +0.26 [+0.03, +0.55] * |"))
    assert "**1.70** [1.61, 1.81]" in prose and "| corridor | es-residual | 1.70 [1.61, 1.81] | -0.75 [-0.99, -0.52] * |" in block
    assert "(−0.31 [−0.52, −0.14])" in prose and "| nominal-metanet | es-residual | 0.90 [0.68, 1.01] | -0.31 [-0.52, -0.14] * |" in block
    assert "(+0.20 [−0.05, +0.51])" in prose and "| calendar | es-residual | 0.97 [0.90, 1.04] | +0.20 [-0.05, +0.51] |" in block
    assert "zero-shot on corridor −0.05 [−0.17, +0.07]" in prose and "| corridor | es-shared | 1.46 [1.38, 1.56] | -0.05 [-0.17, +0.07] |" in block
    assert "incident +0.25 [−0.10, +0.63]" in prose and "| incident | es-shared | +2.65 % [+2.18, +3.12] (do no harm) | +0.25 [-0.10, +0.63] |" in block
    assert "its mean difference +0.01 [−0.08, +0.10]" in prose and "| es-shared | 7 | 0.99 (4) | 0 | +0.01 [-0.08, +0.10] |" in page
    assert "**0.78 %** [0.13, 1.43]" in prose and "| roadworks | 40 × 64 | do no harm | 0.96 [0.50, 1.52] | +2.35 % [+0.84, +4.61] gain vs dark | hero-tuned: +0.78 % [+0.13, +1.43] (do no harm) |" in block


@pytest.mark.slow
def test_the_agents_score_2_table_scores_the_validation_pick_on_the_leaderboard():
    import json

    from agents.doc_tables import AGENT_SELECTION_FILE, agents_table_v2
    from agents.protocol.grid_leaderboard import leaderboard_rows

    pick = json.loads(AGENT_SELECTION_FILE.read_text())["tasks"]["nominal"]["selected"]
    line = next(row for row in agents_table_v2().splitlines() if row.startswith("| `nominal` |"))
    row = next(r for r in leaderboard_rows(["nominal"], replay=0)[0] if r["policy"] == pick)
    lo, hi = row["diff_vs_comparison_pct_ci95"]
    assert line.startswith(f"| `nominal` | `{pick}` |")
    assert f"| `hero-tuned` | {row['diff_vs_comparison_pct']:+.2f} [{lo:+.2f}, {hi:+.2f}] | {'yes' if hi < 0.5 else 'no'} | {'yes' if hi < 0 else 'no'} |" in line
