"""HERO on toy plants: a master recruits its upstream neighbour, slaves hold their minimum-queue
targets (relative queues equalised), the cluster is released when the master's queue falls."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import ControllerContext, Hero, HeroParams, Measurements, make_controller
from ramp_env.envs.vector_env import RampMeteringVectorEnv

CYCLE_S, SAT = 40.0, 1800.0


def ctx(n_ramps: int, storage=200.0) -> ControllerContext:
    """Ramps merging into consecutive segments (R1 upstream), critical occupancy 12 %, wide green
    bounds so that the toy's algebra is not clipped."""
    return ControllerContext(segment=np.arange(n_ramps), critical_occupancy_pct=np.full(n_ramps, 12.0),
                             free_speed_kmh=np.full(n_ramps, 100.0), storage_veh=np.full(n_ramps, storage),
                             saturation_vehph=np.full(n_ramps, SAT), cycle_s=CYCLE_S, green_min_s=0.0,
                             green_max_s=CYCLE_S, action="seconds", n_segments=n_ramps)


def meas(occupancy, queue, demand, flow, green) -> Measurements:
    row = lambda v: np.atleast_2d(np.asarray(v, dtype=float))  # noqa: E731
    return Measurements(row(occupancy), row(np.full(len(occupancy), 90.0)), row(queue), row(demand), row(flow), row(green))


class QueuePlant:
    """Ramp queues only: w(k+1) = w(k) + (d - r) T, r = min(S g / T, d + w / T) (veh, veh/h);
    the mainline occupancy of each ramp's merge is given per cycle."""

    def __init__(self, n_ramps: int):
        self.queue = np.zeros(n_ramps)
        self.flow = np.zeros(n_ramps)
        self.green = np.full(n_ramps, CYCLE_S)
        self.demand = np.zeros(n_ramps)

    def measurements(self, occupancy) -> Measurements:
        return meas(occupancy, self.queue, self.demand, self.flow, self.green)

    def step(self, green: np.ndarray, demand) -> None:
        self.demand = np.asarray(demand, dtype=float)
        self.green = green
        self.flow = np.minimum(SAT * green / CYCLE_S, self.demand + self.queue * 3600.0 / CYCLE_S)
        self.queue = np.maximum(self.queue + (self.demand - self.flow) * CYCLE_S / 3600.0, 0.0)


def run(ctrl: Hero, plant: QueuePlant, cycles: int, occupancy, demand) -> list[dict]:
    log = []
    for _ in range(cycles):
        g = ctrl.greens(plant.measurements(occupancy))[0]
        log.append({"queue": plant.queue.copy(), "green": g.copy(), "master": ctrl.master[0].copy(),
                    "target": ctrl.min_queue_veh[0].copy()})
        plant.step(g, demand)
    return log


def test_master_recruits_its_upstream_neighbour_which_holds_the_equalised_queue_then_both_are_released():
    hero = Hero(ctx(2))
    hero.reset(1)
    plant = QueuePlant(2)
    w_max = 0.75 * 200.0
    # R2's merge runs above critical with a heavy ramp demand; R1's merge is fluid (its ALINEA gives the full green)
    log = run(hero, plant, 60, occupancy=[8.0, 14.0], demand=[900.0, 1500.0])
    assert not log[0]["master"].any()
    first = next(k for k, e in enumerate(log) if e["master"][1])
    assert log[first]["queue"][1] >= 0.3 * w_max  # activated by the queue threshold, not before
    assert log[first - 1]["queue"][1] < 0.3 * w_max
    assert not log[-1]["master"][0]  # R1 has nothing upstream: never a master
    assert log[first]["target"][0] == pytest.approx(log[first]["queue"][1] / w_max * w_max)
    assert log[first]["green"][0] < CYCLE_S  # the slave holds vehicles back although its own merge is fluid
    # slaves hold their minimum-queue targets: relative queues equalise
    rel = log[-1]["queue"] / w_max
    assert rel[1] > 0.5 and rel[0] == pytest.approx(rel[1], abs=0.03)
    assert log[-1]["queue"][0] == pytest.approx(log[-1]["target"][0], abs=3.0)
    # the master's bottleneck clears and its demand falls: its queue empties, the cluster is released
    log2 = run(hero, plant, 80, occupancy=[8.0, 8.0], demand=[900.0, 300.0])
    released = next(k for k, e in enumerate(log2) if not e["master"][1])
    assert log2[released]["queue"][1] < 0.15 * w_max
    assert log2[released - 1]["queue"][1] >= 0.15 * w_max  # held until the release threshold (hysteresis)
    assert log2[released]["target"][0] == 0.0 and log2[released]["green"][0] == pytest.approx(CYCLE_S)
    assert log2[-1]["queue"][0] < 1.0  # the slave's store drains once released


def test_no_master_while_the_merge_runs_below_critical():
    hero = Hero(ctx(2))
    hero.reset(1)
    plant = QueuePlant(2)
    plant.queue[:] = [0.0, 140.0]  # a long queue at R2, but its merge is fluid
    log = run(hero, plant, 3, occupancy=[8.0, 9.0], demand=[900.0, 1500.0])
    assert not any(e["master"].any() for e in log)
    assert all(e["target"].max() == 0.0 for e in log)


def test_cluster_grows_upstream_once_the_slave_has_nearly_equalised():
    hero = Hero(ctx(3), HeroParams(recruit_share=0.8))
    hero.reset(1)
    w_max = 150.0
    g, d, f = [CYCLE_S] * 3, [600.0] * 3, [600.0] * 3
    hero.greens(meas([8.0, 8.0, 14.0], [0.0, 0.0, 0.5 * w_max], d, f, g))
    assert hero.master[0].tolist() == [False, False, True]
    assert hero.min_queue_veh[0, 1] == pytest.approx(0.5 * w_max) and hero.min_queue_veh[0, 0] == 0.0
    hero.greens(meas([8.0, 8.0, 14.0], [0.0, 0.3 * w_max, 0.5 * w_max], d, f, g))  # 0.3 < 0.8 x 0.5: not yet
    assert hero.min_queue_veh[0, 0] == 0.0
    hero.greens(meas([8.0, 8.0, 14.0], [0.0, 0.45 * w_max, 0.5 * w_max], d, f, g))
    np.testing.assert_allclose(hero.min_queue_veh[0], [0.5 * w_max, 0.5 * w_max, 0.0])


def test_params_are_checked():
    with pytest.raises(ValueError, match="release"):
        HeroParams(activation=0.2, release=0.3)
    with pytest.raises(ValueError, match="activation"):
        HeroParams(activation=1.5)


def test_hero_coordinates_on_the_nominal_motorway():
    """On the paper's motorway R2 (the nominal bottleneck) becomes master and R1 stores for it."""
    venv = RampMeteringVectorEnv(4, observation="rich")
    ctrl = make_controller("hero", ControllerContext.from_env(venv))
    ctrl.reset(4)
    _, info = venv.reset(seed=[100, 101, 102, 103])
    masters, slave_cycles = np.zeros(3, dtype=bool), 0
    while True:
        _, _, term, trunc, info = venv.step(ctrl.act(info))
        masters |= ctrl.master.any(axis=0)
        slave_cycles += int((ctrl.min_queue_veh[:, 0] > 0).sum())
        if np.all(term | trunc):
            break
    assert masters[1] and not masters[0] and slave_cycles > 0


def test_two_masters_on_a_long_corridor_recruit_their_own_upstream_clusters():
    """Many ramps (the corridor task's setting): masters at R3 and R6 each recruit their nearest
    upstream ramp, then the next one once it has nearly equalised, with their own queue targets."""
    hero = Hero(ctx(6), HeroParams(recruit_share=0.8))
    hero.reset(1)
    w = 150.0
    occ, g, d = [8.0, 8.0, 14.0, 8.0, 8.0, 14.0], [CYCLE_S] * 6, [600.0] * 6
    hero.greens(meas(occ, [0.0, 0.0, 0.5 * w, 0.0, 0.0, 0.6 * w], d, d, g))
    assert hero.master[0].tolist() == [False, False, True, False, False, True]
    np.testing.assert_allclose(hero.min_queue_veh[0], [0.0, 0.5 * w, 0.0, 0.0, 0.6 * w, 0.0])
    hero.greens(meas(occ, [0.0, 0.45 * w, 0.5 * w, 0.0, 0.55 * w, 0.6 * w], d, d, g))  # both slaves nearly equalised
    np.testing.assert_allclose(hero.min_queue_veh[0], [0.5 * w, 0.5 * w, 0.0, 0.6 * w, 0.6 * w, 0.0])
    assert hero.depth[0].tolist() == [0, 0, 2, 0, 0, 2]
