"""The CMA-ES linear residual (agents/es_residual.py): its zero head is its base, candidates share
their cases, a search's folder runs as the policy it validated, bad configs are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.es_residual import EsConfig, run_heads, search, shape
from agents.evaluation import run_task
from agents.registry import model_policy
from agents.residual import ResidualSpec

DAYS, DRAWS = [100, 101, 102], [1, 2, 1]


def test_zero_head_is_the_base_bit_for_bit():
    n_ramps, width = shape("nominal")
    heads = np.zeros((1, n_ramps, width + 1))
    tts, _ = run_heads("nominal", ResidualSpec("hero-tuned"), np.zeros(width), np.ones(width), heads, DAYS, DRAWS)
    base = [r["tts"] for r in run_task("hero-tuned", "nominal", DAYS, draws=DRAWS, env_overrides={"action": "seconds"})[0]]
    assert tts[0].tolist() == base


def test_candidates_run_on_common_cases_whatever_runs_beside_them():
    n_ramps, width = shape("nominal")
    rng = np.random.default_rng(3)
    heads = rng.normal(0.0, 0.05, (3, n_ramps, width + 1))
    spec, mean, scale = ResidualSpec("hero-tuned"), np.zeros(width), np.ones(width)
    together, _ = run_heads("nominal", spec, mean, scale, heads, DAYS, DRAWS)
    alone, _ = run_heads("nominal", spec, mean, scale, heads[1:2], DAYS, DRAWS)
    # a candidate's days are its own (bit for bit here; a tolerance for other CPUs' SIMD paths)
    assert together[1] == pytest.approx(alone[0], rel=1e-12)
    # a correction changes the TTS: the heads act
    assert not np.allclose(together[0], together[2])


@pytest.mark.slow
def test_search_writes_a_folder_that_runs_as_it_validated(tmp_path):
    cfg = EsConfig(generations=2, cases=3, popsize=4, stats_days=3, validate_every=1,
                   validation_days=(100, 101), validation_draws=(1,))
    out = search("nominal", cfg, tmp_path / "es", progress=lambda msg: None)
    meta = json.loads((out / "meta.json").read_text())
    assert [v["generation"] for v in meta["validations"]] == [0, 1, 2]
    chosen = meta["selected"]
    assert chosen["validation_tts_vehh"] == min(v["tts_vehh"] for v in meta["validations"])
    records, _ = run_task(model_policy(out, "es-residual"), "nominal", [100, 101], draws=[1, 1])
    assert np.mean([r["tts"] for r in records]) == pytest.approx(chosen["validation_tts_vehh"], abs=0.05)
    assert len(json.loads((out / "search.json").read_text())) == 2
    with pytest.raises(ValueError, match="holds a search already"):
        search("nominal", cfg, out, progress=lambda msg: None)


@pytest.mark.slow
def test_two_workers_give_the_serial_search(tmp_path):
    cfg = EsConfig(generations=2, cases=2, popsize=3, stats_days=2, validate_every=1,
                   validation_days=(100, 101, 102), validation_draws=(1,))
    metas = []
    for workers in (1, 2):
        out = search("light", cfg, tmp_path / f"w{workers}", progress=lambda msg: None, workers=workers)
        meta = json.loads((out / "meta.json").read_text())
        metas.append((meta["selected"]["generation"], [v["tts_vehh"] for v in meta["validations"]],
                      [g["tts_min"] for g in json.loads((out / "search.json").read_text())]))
    assert metas[0][0] == metas[1][0]
    assert metas[0][1] == pytest.approx(metas[1][1], abs=2e-3) and metas[0][2] == pytest.approx(metas[1][2], abs=2e-3)


@pytest.mark.parametrize("field, value, message", [
    ("generations", 0, "generations must be an int >= 1"),
    ("cases", 1.5, "cases must be an int >= 1"),
    ("popsize", 1, "popsize must be an int >= 2"),
    ("sigma0", 0.0, r"sigma0 must be in \(0, 1\]"),
    ("validation_days", (5, 6), "validation_days must be validation days"),
    ("base", "no-such-rule", "unknown controller"),
])
def test_bad_config_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        EsConfig(**{field: value})


def test_training_days_are_training_days_and_disjoint():
    cfg = EsConfig(cases=5, stats_days=4)
    days = [d for g in range(4) for d in cfg.training_days(g)]
    assert len(days) == len(set(days)) == 4 + 3 * 5
    assert min(days) >= 1_000 and set(days).isdisjoint(EsConfig(seed=1, cases=5, stats_days=4).training_days(1))
