"""The noise study (scripts/noise_study.py, docs/noise_study.md): its shipped numbers recomputed, its page generated from them."""

from pathlib import Path

import pytest

from agents.seeds import parse_seeds
from conftest import script_study

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def study():
    return script_study("noise_study")


def test_the_shipped_summaries_are_what_the_cases_give(study):
    script, tasks = study
    for name, data in tasks.items():
        assert data["scenario_overrides"] == {"variation": {"noise_source": "luck"}}
        assert 0 not in parse_seeds(data["draws"])  # luck draws only: draw 0 is the day's own noise
        for key, value in script.summary(data).items():
            assert data[key] == (value if isinstance(value, str) else pytest.approx(value, rel=1e-12)), (name, key)


def test_the_page_shows_the_shipped_table(study):
    script, tasks = study
    page = (ROOT / "docs" / "noise_study.md").read_text()
    block = page.split(script.TABLE_START)[1].split(script.TABLE_END)[0]
    assert block == script.table(list(tasks.values()))


def test_the_study_refuses_test_days_and_the_days_own_noise(study):
    script, _ = study
    with pytest.raises(SystemExit, match="validation days"):
        script.main(["--tasks", "rain", "--days", "0-3"])
    with pytest.raises(SystemExit, match="draw 0"):
        script.main(["--tasks", "rain", "--draws", "0-3"])
    with pytest.raises(SystemExit, match="unknown"):
        script.main(["--tasks", "rainy"])
