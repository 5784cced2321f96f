"""Adding a plant is one module and one registry line: a toy third plant, defined here as its module
would be, registered with one line, runs behind every face and the CLI's ``--plant`` choices.

The toy plant is a point-queue motorway: the mainline carries whatever enters at once (the densities
stay at the day's start), the ramps discharge at their signal's rate through the shared queue,
override and storage code (:mod:`ramp_env.plants.cycle`).
"""

from __future__ import annotations

import json
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numba import njit

import ramp_env
from ramp_env.plants import PLANTS
from ramp_env.plants.base import SHARED_STATIC, SIGNAL_CONSTS, Plant
from ramp_env.plants.cycle import begin_cycle, end_cycle, past_horizon, queue_step, queue_tts
from ramp_env.units import SECONDS_PER_HOUR, VEHICLE_LENGTH_KM

# ------------------------------------------------------------------ the plant's module
ToyStatic = namedtuple("ToyStatic", SHARED_STATIC)
ToyConsts = namedtuple("ToyConsts", (*SIGNAL_CONSTS, "occ_per_rho"))


@dataclass(frozen=True)
class ToyParams:
    """The toy plant has no parameters of its own."""


@njit(cache=True, nogil=True, error_model="numpy")
def toy_block(args, lo, hi):  # pragma: no cover - compiled by numba
    a = args.items
    if past_horizon(a, lo, hi):
        return False
    rho, queue, k, demand = a.state.rho, a.state.queue, a.state.k, a.inputs.demand_days
    n_cells, n_ramps, n_sub = rho.shape[1], queue.shape[1], a.consts.n_sub
    rate, acc_r = np.empty(n_ramps), np.empty(n_ramps)
    acc_rho, acc_q, occ_fac, dens = np.empty(n_cells), np.zeros(n_cells), np.empty(n_cells), np.empty(n_cells)
    dt_s = a.consts.cycle_s / n_sub
    dt_h = dt_s / SECONDS_PER_HOUR
    for s in range(lo, hi):
        if not a.active[s]:
            continue
        kc = k[s]
        begin_cycle(s, a, rate, acc_r)
        for c in range(n_cells):
            acc_rho[c] = 0.0
            occ_fac[c] = a.consts.occ_per_rho / a.inputs.lanes_schedules[s, kc, c]
        tts_origin, exited, excess = 0.0, 0.0, 0.0
        for _ in range(n_sub):
            tts_origin += queue_tts(s, a, dt_h)
            through = demand[s, kc, 0]
            for r in range(n_ramps):
                q = min(demand[s, kc, 1 + r] + queue[s, r] / dt_h, rate[r])
                queue[s, r] = max(queue[s, r] + dt_h * (demand[s, kc, 1 + r] - q), 0.0)
                acc_r[r] += q
                through += q
            exited += dt_h * through
            for c in range(n_cells):
                acc_rho[c] += rho[s, c]
            excess += queue_step(s, a, dt_s)
        end_cycle(s, a, kc, exited, excess, tts_origin, acc_r, acc_rho, acc_q, occ_fac, dens)
        k[s] += 1
    return True


@njit(cache=True, nogil=True)
def toy_parallel(args, n_chunks):  # pragma: no cover - compiled by numba
    return toy_block(args, 0, args.items.active.shape[0])


class ToyPlant(Plant):
    name = "toy"
    Params = ToyParams
    kernels = (toy_block, toy_parallel)

    def __init__(self, network, config) -> None:
        super().__init__(network, config)
        self.window_cycles = 1

    def static(self) -> tuple:
        net = self.network
        return ToyStatic(net.cell_length_km_array.astype(float), net.cell_segment.astype(np.int64), net.detector_weights,
                         np.array([d.free_speed_kmh for d in net.diagrams]), self.saturation_vehph, self.override_veh,
                         self.storage_veh)

    def constants(self, signal: tuple) -> tuple:
        return ToyConsts(*signal, 100.0 * VEHICLE_LENGTH_KM)

    def breakdown_fractions(self, rng, n: int) -> np.ndarray:
        return np.ones(n)


# ------------------------------------------------------------------ the tests
@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setitem(PLANTS, "toy", ToyPlant)  # the one registry line


@pytest.mark.slow
def test_a_toy_third_plant_runs_behind_every_face_after_one_registry_line(toy):
    from ramp_env.envs.env import RampMeteringEnv
    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    env = RampMeteringEnv(plant="toy", action="seconds")
    _, info = env.reset(seed=1)
    start = info["vehicles"]
    terminated, steps = False, 0
    while not terminated:
        _, reward, terminated, _, info = env.step(np.full(3, 15.0, np.float32))
        steps += 1
    assert steps == env.task.horizon and reward < 0.0
    # conservation through the shared bookkeeping: entered - exited = the change of vehicles in the system
    assert info["entered"] - info["exited"] == pytest.approx(info["vehicles"] - start, abs=1e-6)
    kpis = info["kpis"]
    assert kpis["max_queue_veh"].keys() == set(env.task.network.ramp_names) and kpis["breakdowns"] == 0
    assert kpis["tts_ramps_vehh"] > 0.0 and max(kpis["max_queue_veh"].values()) > 0.0  # minimum greens hold queues back
    venv = RampMeteringVectorEnv(2, plant="toy")
    venv.reset(seed=[1, 2])
    venv.step(np.zeros((2, 3), np.float32))
    sb3 = RampMeteringVecEnv(2, plant="toy")
    sb3.reset()
    sb3.step(np.zeros((2, 3), np.float32))
    # numba's on-disk cache of the package never names this module (another process could not load it)
    package = Path(ramp_env.__file__).parent
    assert not [p for p in package.rglob("*.nbi") if b"test_toy_plant" in p.read_bytes()]


@pytest.mark.slow
def test_the_cli_offers_a_registered_plant(toy, capsys):
    from agents.cli import main

    assert main(["simulate", "--plant", "toy", "--seed", "3"]) == 0
    day = json.loads(capsys.readouterr().out)
    assert day["tts"] > 0.0 and day["breakdowns"] == 0 and day["max_queue_R1"] == 0.0  # no metering: no ramp queue
    with pytest.raises(SystemExit):
        main(["simulate", "--plant", "toy2"])
    assert "choose from 'ctm', 'metanet', 'toy'" in capsys.readouterr().err
