"""The distilled plan (agents.distill): causal inputs, labels from the teacher's day and cycle, a fit that fits, a faithful save."""

import numpy as np
import pytest

from agents.actors import ControllerActor
from agents.distill import DistillParams, Features, Student, StudentActor, rollout, teacher_plans
from ramp_env.suite import get_task
from ramp_env.envs.vector_env import RampMeteringVectorEnv


def test_features_are_the_observation_and_its_exponential_averages():
    f = Features((1, 4))
    a, b = np.zeros((2, 3)), np.ones((2, 3))
    np.testing.assert_array_equal(f(a), np.zeros((2, 9)))
    x = f(b)
    np.testing.assert_allclose(x[:, :3], 1.0)
    np.testing.assert_allclose(x[:, 3:6], 1.0)  # a 1-cycle average is the observation
    np.testing.assert_allclose(x[:, 6:], 0.25)  # a 4-cycle one moves a quarter of the way
    f.reset()
    np.testing.assert_array_equal(f(b)[:, 6:], 1.0)  # a new episode starts from its first observation


def test_teacher_plans_are_computed_on_training_days_only(tmp_path):
    with pytest.raises(ValueError, match="training days only"):
        teacher_plans(get_task("rain"), [100], tmp_path)


def test_the_labels_are_the_teachers_green_of_that_day_and_cycle():
    task = get_task("nominal")
    venv = RampMeteringVectorEnv(1, **task.env_options(observation="rich"))
    n_cycles, n_ramps = venv.task.horizon, venv.task.n_ramps
    plans = np.random.default_rng(0).uniform(15, 29, (2, n_cycles, n_ramps))
    x, y, base = rollout(task, plans, [1000, 1001], [2000, 2001], DistillParams(ema_cycles=(8,)))
    assert base is None and x.shape == (n_cycles * 4, 2 * venv.single_observation_space.shape[0])
    labels = y.reshape(n_cycles, 4, n_ramps)  # cycle-major, cases day-major
    np.testing.assert_array_equal(labels[:, 0], plans[0].astype(np.float32))
    np.testing.assert_array_equal(labels[:, 1], plans[0].astype(np.float32))
    np.testing.assert_array_equal(labels[:, 3], plans[1].astype(np.float32))


@pytest.mark.slow
def test_the_fit_learns_a_smooth_map_and_survives_a_save(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, (4096, 5)).astype(np.float32)
    y = (15 + 14 * x[:, :2] ** 2).astype(np.float32)
    student = Student(5, 2, 15.0, 29.0, DistillParams(hidden=(32,), epochs=60, batch=256, lr=3e-3))
    assert student.fit(x, y, None, rng) < 0.5  # s, against a spread of 4 s
    student.save(tmp_path, {"n_ramps": 2})
    again, meta = Student.load(tmp_path)
    np.testing.assert_array_equal(again.greens(x[:10]), student.greens(x[:10]))
    assert meta["params"]["hidden"] == [32]


def test_a_student_that_has_learnt_nothing_is_its_base_controller():
    task = get_task("nominal")
    params = DistillParams(base="alinea", ema_cycles=(8,))
    venv = RampMeteringVectorEnv(2, **task.env_options(observation="rich", action="seconds"))
    ref = RampMeteringVectorEnv(2, **task.env_options(observation="rich"))
    obs, info = venv.reset(seed=[1000, 1001])
    ref_obs, ref_info = ref.reset(seed=[1000, 1001])
    student = Student(2 * obs.shape[1] + venv.task.n_ramps, venv.task.n_ramps, venv.task.green_min, venv.task.green_max, params)
    for p in student.net[-1].parameters():  # no correction: the output is the base's greens
        p.data.zero_()
    actor, controller = StudentActor(student, venv), ControllerActor("alinea", ref)
    for _ in range(40):
        g = actor.act(obs, info)
        obs, *_, info = venv.step(g)
        ref_obs, *_, ref_info = ref.step(controller.act(ref_obs, ref_info))
        np.testing.assert_allclose(info["green_s"], ref_info["green_s"], atol=1e-5)
