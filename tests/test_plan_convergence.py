"""The stochastic plan's convergence study (scripts/plan_convergence.py): its shipped gains recomputed, its page table generated from them."""

from pathlib import Path

import numpy as np
import pytest

from conftest import script_study

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def study():
    return script_study("plan_convergence")


def test_the_gains_are_what_the_seeds_objectives_give(study):
    _, tasks = study
    for r in tasks.values():
        dark, per_seed = np.array(r["dark_objective_vehh"]), np.array(r["seed_objective_vehh"])
        assert per_seed.shape == (len(r["days"]), r["seeds"]) and min(r["days"]) >= 100
        for k, gain in zip(r["budgets"], r["gain_pct"]):
            assert gain == pytest.approx(100 * np.mean(dark - per_seed[:, :k].min(1)) / dark.mean(), rel=1e-12)
        assert r["gain_pct"] == sorted(r["gain_pct"])  # more seeds never do worse (the best per day is kept)


def test_the_page_shows_the_shipped_table(study):
    script, tasks = study
    page = (ROOT / "docs" / "references_and_score.md").read_text()
    assert page.split(script.TABLE_START)[1].split(script.TABLE_END)[0] == script.table(list(tasks.values()))


def test_test_days_are_refused(study):
    script, _ = study
    with pytest.raises(SystemExit, match="validation days"):
        script.main(["--tasks", "nominal", "--days", "0-3"])
