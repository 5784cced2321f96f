"""The frozen protocol of score version 2 is what its validation-day study decides, recomputed here."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from agents.protocol import grid_score
from agents.protocol.stochastic_plan import GRID_DIR, PLAN_DRAWS, SEARCH
from agents.seeds import VALIDATION, parse_seeds
from ramp_env.suite import TASKS

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("protocol_study", ROOT / "scripts" / "protocol_study.py")
study_module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study_module)
STUDY = json.loads((ROOT / "docs" / "protocol_study.json").read_text())
PROTOCOL = grid_score.protocol()


def test_the_study_ran_on_validation_days_only():
    for row in STUDY["tasks"].values():
        assert set(parse_seeds(row["days"])) <= set(VALIDATION)


def test_every_task_with_grid_references_has_its_rule():
    assert set(PROTOCOL["tasks"]) <= set(STUDY["tasks"]) <= set(TASKS) and "nominal" in PROTOCOL["tasks"]
    shipped = {p.stem for p in GRID_DIR.glob("*.json")} - {"protocol"}
    assert shipped <= set(PROTOCOL["tasks"])


@pytest.mark.parametrize("task", [t for t in TASKS if t in PROTOCOL["tasks"]])
def test_a_tasks_decisions_are_recomputed_from_the_study(task):
    row = STUDY["tasks"][task]
    again = study_module.decide(task, {p: np.array(v) for p, v in row["tts"].items()})
    assert again["best_classical"] == row["best_classical"] == PROTOCOL["tasks"][task]["comparison"]
    assert again["scored_as"] == row["scored_as"] == PROTOCOL["tasks"][task]["scored_as"]
    assert again["plan_room_pct"] == pytest.approx(row["plan_room_pct"], abs=1e-6)


def test_the_grid_is_the_sizing_rules_and_the_plan_the_codes():
    size = study_module.grid_size(STUDY["tasks"]["nominal"]["sizing"])
    assert PROTOCOL["test_days"] == f"0-{size['days'] - 1}" and PROTOCOL["test_draws"] == size["draws"]
    assert PROTOCOL["plan_draws"] == list(PLAN_DRAWS) and PROTOCOL["search"] == SEARCH.__dict__
    assert not set(PROTOCOL["plan_draws"]) & set(range(PROTOCOL["test_draws"]))


def test_the_sizing_is_recomputed_from_the_study():
    row = STUDY["tasks"]["nominal"]
    again = study_module.sizing({p: np.array(v) for p, v in row["tts"].items()})
    for a, b in zip(again["table"], row["sizing"]["table"]):
        assert a["meets"] == b["meets"]
        assert a["diff_half_width_pct"] == pytest.approx(b["diff_half_width_pct"], rel=1e-6)


def test_a_study_of_other_tasks_keeps_the_shipped_ones(tmp_path, monkeypatch):
    settings = {k: STUDY[k] for k in ("plan_draws", "search", "draws", "do_no_harm_room_pct", "targets")}
    assert study_module.shipped_tasks(settings) == STUDY["tasks"]
    monkeypatch.setattr(study_module, "SHIPPED", tmp_path / "study.json")
    assert study_module.shipped_tasks(settings) == {}
    (tmp_path / "study.json").write_text(json.dumps({**STUDY, "draws": 8}))
    with pytest.raises(ValueError, match="other settings"):
        study_module.shipped_tasks(settings)
