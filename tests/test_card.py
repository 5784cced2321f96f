"""The plant card (agents/card.py): both shipped plants against the field targets on the paper's motorway."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.card import TARGETS, measure, run_days
from agents.cli import main
from ramp_env.task.config import EnvConfig

DAYS = range(100, 120)  # validation days
#: Targets the shipped METANET plant misses (docs/traffic_model.md, ramp_env/plants/metanet.py): it breaks down only at a 5-min
#: merge inflow of ~1.1 x capacity, and it has no stochastic breakdown, so its breakdown flows barely vary.
METANET_MISSES = {"breakdown_median", "breakdown_iqr"}


@pytest.mark.parametrize("model, misses", [("ctm", set()), ("metanet", METANET_MISSES)])
def test_shipped_plants_meet_the_field_targets(model, misses):
    card = measure(model, seeds=DAYS)
    judged = [r for r in card["rows"] if r["met"] is not None]
    assert {r["figure"] for r in judged} >= set(TARGETS) - {"origin_share"}
    missed = {r["figure"] for r in judged if not r["met"]}
    assert missed == misses, [(r["figure"], r["text"]) for r in judged if not r["met"]]


def test_card_flows_by_conservation_match_the_simulators_exit_count():
    """The card's per-cell flows are vehicle accounting over what the simulator reports: the last cell's
    outflow summed over the day equals the simulator's own count of vehicles that left."""
    sim = EnvConfig(metering=False).build(3)
    tr = run_days(sim, [100, 101, 102])
    exited = tr["outflow"][:, :, -1].sum(axis=0) * sim.config.cycle_s / 3600.0
    np.testing.assert_allclose(exited, sim.counters[:, 1], rtol=1e-9)


def test_card_command_prints_markdown_and_json(capsys):
    assert main(["card", "--model", "metanet", "--seeds", "100-101"]) == 0
    assert "| discharge / capacity while active head |" in capsys.readouterr().out
    assert main(["card", "--seeds", "100-101", "--json"]) == 0
    card = json.loads(capsys.readouterr().out)
    assert card["model"] == "ctm" and card["seeds"] == [100, 101]
    assert main(["card", "--plant", "ctm", "--seeds", "3-1"]) == 2
