"""One record of readings from the plant to the controllers: one name per quantity at every layer
(the plant's cycle output, the task's measurements, the info, the controllers' Measurements), and the
task's readings copies that a caller cannot reach the simulator through."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from baselines import Measurements
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.task.info import ENTRIES
from ramp_env.task.measurements import COPIED, FLOATS
from ramp_env.plants.base import CycleArrays


def _run(env: RampMeteringEnv, steps: int, seed: int = 5) -> list[dict]:
    _, info = env.reset(seed=seed)
    infos = [info]
    for _ in range(steps):
        infos.append(env.step(np.zeros(env.action_space.shape))[4])
    return infos


def test_each_reading_has_one_name_from_the_plant_to_the_controllers():
    task = RampMeteringEnv(scenario="calendar", sensor_faults=True).task
    measured = {f.name for f in fields(task.measured)}
    assert {name for name, _ in ENTRIES} <= measured
    assert set(COPIED[0] + COPIED[1]) == {name for name, _ in FLOATS} & set(CycleArrays._fields)
    info = _run(RampMeteringEnv(scenario="calendar", sensor_faults=True), 1)[-1]
    info |= _run(RampMeteringEnv(scenario="roadworks"), 1)[-1]
    weather = {"weather_capacity_loss", "weather_forecast"}  # from the rain_* or snow_* keys
    assert {f.name for f in fields(Measurements)} - weather <= set(info)


def test_the_task_copies_the_plants_readings_by_name():
    env = RampMeteringEnv()
    _run(env, 12)
    task = env.task
    for name in COPIED[0] + COPIED[1] + ("override",):
        np.testing.assert_array_equal(getattr(task.measured, name), getattr(task.sim.out, name), err_msg=name)
    np.testing.assert_array_equal(task.measured.queue_veh, task.sim.queue)


def test_readings_are_copies_the_caller_cannot_reach_the_simulator_through():
    env = RampMeteringEnv()
    info = _run(env, 6)[-1]
    task = env.task
    sim_arrays = task.sim.row_arrays()
    for name, a in vars(task.measured).items():
        if isinstance(a, np.ndarray):
            assert not any(np.shares_memory(a, b) for b in sim_arrays.values()), name
    kept = {k: np.copy(v) for k, v in info.items()}
    env.step(np.zeros(env.action_space.shape))
    for k, v in info.items():  # an info kept by the caller never changes with later steps
        np.testing.assert_array_equal(v, kept[k], err_msg=k)
    before = {k: a.copy() for k, a in sim_arrays.items()}
    for a in (task.measured.floats, task.measured.override, *(v for v in info.values() if isinstance(v, np.ndarray))):
        a[...] = 0
    for k, a in sim_arrays.items():
        np.testing.assert_array_equal(a, before[k], err_msg=k)


def test_sensor_noise_is_applied_to_the_readings_not_to_the_plants_truth():
    noisy, clean = RampMeteringEnv(sensor_noise=0.1), RampMeteringEnv()
    _run(noisy, 8)
    _run(clean, 8)
    for name in ("occupancy_pct", "speed_kmh", "flow_vehph"):
        np.testing.assert_array_equal(getattr(noisy.task.sim.out, name), getattr(clean.task.sim.out, name))
        assert not np.array_equal(getattr(noisy.task.measured, name), getattr(noisy.task.sim.out, name))
