"""Regression snapshot of the documentation's numbers (docs/results.md, docs/traffic_model.md): a cheap subset
recomputed against stored values.

It checks that nothing moved, not that the values are right: after an intended change of the
numbers (a plant recalibration, a new breakdown model), refresh the stored values with
``python scripts/regression_snapshot.py --write`` and regenerate the results tables of docs/ with
``python scripts/readme_tables.py --write``.
"""

from __future__ import annotations

import pytest

import json
from pathlib import Path

from conftest import load_script


DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.mark.slow
def test_regression_snapshot_of_the_documented_numbers():
    snap = load_script("regression_snapshot")
    stored = json.loads(snap.STORED.read_text())
    now = snap.compute()
    assert snap.differences(now, stored["runs"], stored["machine"] == snap.machine()) == [], (
        "documented numbers moved: refresh with `python scripts/regression_snapshot.py --write`")
    # the snapshot holds what docs/traffic_model.md quotes: Hegyi's benchmark without control, 1491.3 veh h +/- 0.5 %
    assert "1491.3 veh·h" in (DOCS / "traffic_model.md").read_text()
    assert abs(stored["runs"]["metanet/hegyi2005/no-metering/0"]["tts"] / 1491.3 - 1.0) < 0.005
    # and the headline's policies: HERO, the tuned controllers, mpc, ppo and the oracle
    assert {k.split("/")[2] for k in stored["runs"] if k.startswith("ctm/nominal/")} >= {
        "hero", "hero-tuned", "alinea-tuned", "pi-alinea-tuned", "ip-tuned", "mpc", "ppo", "oracle"}


def test_regression_snapshot_reports_every_change():
    snap = load_script("regression_snapshot")
    stored = {"a": {f: 1.0 for f in snap.FIELDS}, "b": {f: 1.0 for f in snap.FIELDS}}
    now = {"a": {**stored["a"], "tts": 1.0 + 1e-6}, "c": stored["b"]}
    assert snap.differences(now, stored) == ["b: missing now", "c: not in the snapshot", "a tts: 1.000001 now, 1.0 stored"]
    assert snap.differences({"a": {**stored["a"], "tts": 1.0 + 1e-12}}, {"a": stored["a"]}) == []
    # on another machine a learned policy may move within its looser tolerance, a classical one may not
    ppo = {"x/y/ppo/0": {**stored["a"], "tts": 1.001, "breakdowns": 2.0}}
    assert snap.differences(ppo, {"x/y/ppo/0": stored["a"]}, same_machine=False) == []
    assert snap.differences(ppo, {"x/y/ppo/0": stored["a"]}, same_machine=True) != []
    assert snap.differences({"x/y/alinea/0": ppo["x/y/ppo/0"]}, {"x/y/alinea/0": stored["a"]}, same_machine=False) != []
    # a search's other path may end at a plan with another largest queue, not another TTS
    mpc = {"x/y/mpc/0": {**stored["a"], "max_queue": 1.1}}
    assert snap.differences(mpc, {"x/y/mpc/0": stored["a"]}, same_machine=False) == []
    assert snap.differences({"x/y/ppo/0": mpc["x/y/mpc/0"]}, {"x/y/ppo/0": stored["a"]}, same_machine=False) != []
    assert snap.differences({"x/y/mpc/0": {**stored["a"], "tts": 1.02}}, {"x/y/mpc/0": stored["a"]}, same_machine=False) != []
