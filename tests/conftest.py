"""Shared helpers: small networks and scenarios for physics tests; the ``slow`` marker.

The inner loop is ``pytest -m "not slow"`` (under a minute on 2 cores); the full suite, what CI
runs, is plain ``pytest``. ``slow``: a test of more than about a second on 2 cores (measured with
``pytest --durations=0``), marked where it is defined, and every test of the outside RL clients
(``tests/clients/``) and of the docs' generated tables (the ``generated`` fixture builds them all,
the leaderboard's submission checks included).
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from ramp_env.diagrams import Diagram, triangular
from dataclasses import fields

from ramp_env.dynamics import SimConfig, Simulator
from ramp_env.plants import CtmParams
from ramp_env.network import Network, OnRamp, Segment
from ramp_env.scenarios import DemandProfile, DemandVariation, Scenario


def load_script(name: str):
    """The module of ``scripts/<name>.py`` (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # a script's dataclasses look their module up while it runs
    spec.loader.exec_module(module)
    return module


ROOT = Path(__file__).resolve().parents[1]


def doc_pages() -> list[Path]:
    """The README and every page of the documentation site (``docs/``, generated snippets and the build excluded)."""
    docs = ROOT / "docs"
    pages = [p for p in sorted(docs.rglob("*.md")) if not {"_build", "_generated"} & set(p.relative_to(docs).parts)]
    return [ROOT / "README.md", *pages]


def doc_block(tag: str) -> str:
    """The fenced block that follows ``<!-- tested: tag -->`` in the README or a page of ``docs/``."""
    for page in doc_pages():
        m = re.search(rf"<!-- tested: {re.escape(tag)} -->\s*```\w*\n(.*?)```", page.read_text(), re.S)
        if m:
            return m.group(1)
    raise AssertionError(f"no page of the README or docs/ has a tested block {tag!r}")


def road(segments, diagram: Diagram | None = None, cell_length_km: float = 0.1, onramps=()) -> Network:
    """A network of (length_km, lanes) segments on one diagram, detectors averaging whole segments."""
    d = diagram or triangular(100.0, 10.0, 100.0)
    segs = tuple(Segment(f"S{i + 1}", L, n, d) for i, (L, n) in enumerate(segments))
    return Network(segs, tuple(onramps), (), cell_length_km, detector="mean")


def constant_scenario(hours: float, origin_vehph: float, ramps: dict[str, float] | None = None) -> Scenario:
    flows = {"origin": (origin_vehph, origin_vehph), **{k: (v, v) for k, v in (ramps or {}).items()}}
    return Scenario("constant", 0.0, hours, DemandProfile((0.0, hours), flows), DemandVariation(0, 0, 0, 0))


def ctm_config(**options) -> SimConfig:
    """A CTM :class:`SimConfig` from keywords of SimConfig and of :class:`CtmParams` together."""
    own = {f.name for f in fields(CtmParams)}
    params = CtmParams(**{k: v for k, v in options.items() if k in own})
    return SimConfig(params=params, **{k: v for k, v in options.items() if k not in own})


def make_sim(network, scenario, **config) -> Simulator:
    sim = Simulator(network, scenario, ctm_config(**config), n=1)
    sim.reset([None])
    return sim


def run_cycles(sim: Simulator, n: int, green_s: float = 29.0) -> None:
    for _ in range(n):
        sim.step(np.full((sim.n, len(sim.network.onramps)), green_s))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


__all__ = ["road", "constant_scenario", "make_sim", "run_cycles", "OnRamp"]


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        if "clients" in Path(str(item.fspath)).parts or "generated" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)

