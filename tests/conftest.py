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

from baselines.oracle import OracleParams
from ramp_env.road.diagrams import Diagram, triangular
from dataclasses import fields

from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.plants import CtmParams
from ramp_env.road.network import Network, OnRamp, Segment
from ramp_env.road.scenarios import DemandProfile, DemandVariation, Scenario


def load_script(name: str, folder: str = "scripts"):
    """The module of ``<folder>/<name>.py`` (``scripts/`` and ``benchmarks/`` are not packages)."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parents[1] / folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # a script's dataclasses look their module up while it runs
    spec.loader.exec_module(module)
    return module


def script_study(name: str) -> tuple[object, dict]:
    """``scripts/<name>.py`` as a module and the tasks of its shipped ``docs/<name>.json``."""
    import json

    return load_script(name), json.loads((Path(__file__).resolve().parents[1] / "docs" / f"{name}.json").read_text())["tasks"]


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


def ci_text(x: float, lo_hi) -> str:
    """A value and its CI as the docs print them: ``1.26 % [0.36, 2.15]``."""
    return f"{x:.2f} % [{lo_hi[0]:.2f}, {lo_hi[1]:.2f}]"


def study_quoted(task: str, page: str) -> tuple[dict, str]:
    """The shipped protocol study's row of ``task`` and ``docs/<page>`` (whitespace collapsed),
    once checked that the page quotes the row's best classical controller, the plan's room and the
    causal room."""
    import json

    root = Path(__file__).resolve().parents[1]
    row = json.loads((root / "docs" / "protocol_study.json").read_text())["tasks"][task]
    text = " ".join((root / "docs" / page).read_text().split())
    assert f"`{row['best_classical']}`, {ci_text(row['best_classical_gain_pct'], row['best_classical_gain_pct_ci95'])}" in text
    assert ci_text(row["plan_room_pct"], row["plan_room_pct_ci95"]) in text
    assert ci_text(row["causal_room_pct"], row["causal_room_pct_ci95"]) in text
    return row, text


def mpc_plans_until(task, last_cycle: int, key: str) -> list[tuple[int, np.ndarray]]:
    """Run a small ``mpc`` on slot 0 of ``task`` (reset) up to ``last_cycle``; at each replan, the
    cycle and a copy of the array ``key`` of the snapshot its rollouts start from (what it knows)."""
    from baselines.mpc import ModelPredictiveControl, MpcParams

    seen = []
    mpc = ModelPredictiveControl(task, MpcParams(replan_cycles=4, generations=1, popsize=4, horizon_blocks=2))
    mpc.reset()
    original = mpc.rollout.run

    def spy(snaps, greens, *limits):
        seen.append((int(task.cycle_index[0]), snaps[0][key].copy()))
        return original(snaps, greens, *limits)

    mpc.rollout.run = spy
    rng = [np.random.default_rng(1)]
    while task.cycle_index[0] <= last_cycle:
        task.step(mpc.greens(), rng)
    return seen


def run_tampered(env, seed: int, steps: int, tamper=None) -> tuple[np.ndarray, list[dict]]:
    """Observations and infos of ``steps`` cycles of ``env`` at constant greens from ``reset(seed,
    draw 1)``; ``tamper(task)`` right after the reset (a changed future, for the no-leak tests)."""
    obs, info = env.reset(seed=seed, options={"draw": 1})
    if tamper is not None:
        tamper(env.unwrapped.task)
    rows, infos = [obs], [info]
    for _ in range(steps):
        obs, _, _, _, info = env.step(np.zeros(env.action_space.shape))
        rows.append(obs)
        infos.append(info)
    return np.array(rows), infos


def task_env(task: str, **options):
    """``gym.make`` of suite ``task``'s id (with env ``options``)."""
    import gymnasium as gym

    from ramp_env.suite import get_task

    return gym.make(get_task(task).env_id, **options)


def task_day(task: str, seed: int, draw: int):
    """Suite ``task``'s env reset on day ``seed`` with luck ``draw``: (env, info)."""
    env = task_env(task)
    _, info = env.reset(seed=seed, options={"draw": draw})
    return env, info


def assert_schedule_at_defaults_is_its_base(task: str, informed: str, schedule, base: str = "hero-tuned") -> None:
    """On a day of suite ``task``, the controller ``informed`` with ``schedule`` (its defaults: every
    scale 1) acts as ``base`` does, bit for bit, every cycle."""
    import gymnasium as gym

    from baselines import ControllerContext, make_controller
    from ramp_env.suite import get_task

    env = gym.make(get_task(task).env_id)
    ctx = ControllerContext.from_env(env)
    blind, aware = make_controller(base, ctx), make_controller(informed, ctx)
    aware.schedule = schedule
    _, info = env.reset(seed=101)
    for _ in range(env.unwrapped.task.horizon):
        a = blind.act(info)
        np.testing.assert_array_equal(a, aware.act(info))
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert aware.name == informed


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


#: The toy grid's search (one generation of four plans) and its cases: two validation days x three draws.
TINY = OracleParams(popsize=4, generations=1, runs=1, seeds=1, start_margin=0.05, boundary="reflect")
DAYS, DRAWS = [150, 151], [0, 1, 2]


@pytest.fixture(scope="session")
def toy_grid(tmp_path_factory) -> tuple[Path, dict]:
    """Score 2's grid references of nominal on :data:`DAYS` x :data:`DRAWS` (a :data:`TINY` search) and a toy
    protocol scoring nominal as a share against hero-tuned, in a temporary folder: (the folder, the protocol)."""
    import json

    from agents.protocol.stochastic_plan import compute_day, join, write
    from ramp_env.suite import get_task

    folder = tmp_path_factory.mktemp("grid")
    task = get_task("nominal")
    write(*join([compute_day(task, d, DRAWS, search=TINY, plan_draws=(1000, 1001)) for d in DAYS]), folder)
    proto = {"version": 2, "test_days": "150-151", "test_draws": 3, "hindsight_days": "0-19", "hindsight_draw": 0,
             "tasks": {"nominal": {"scored_as": "share", "comparison": "hero-tuned"}}}
    (folder / "protocol.json").write_text(json.dumps(proto))
    return folder, proto


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


__all__ = ["road", "constant_scenario", "make_sim", "run_cycles", "OnRamp"]


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        if "clients" in Path(str(item.fspath)).parts or "generated" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)

