"""Reference controllers: toy plants, anti-windup, estimator exactness, and runs on the env."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import (AdaptiveSetpoint, Alinea, ControllerContext, IntelligentProportional, IpParams, Measurements,
                       QueueManagement, env_options, make_controller)
from baselines.ip import algebraic_weights
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.envs.vector_env import RampMeteringVectorEnv

NAMES = ["no-metering", "fixed-time", "alinea-critical", "alinea", "pi-alinea", "ip", "hero"]


def toy_ctx(green_min=0.0, green_max=40.0):
    """One ramp, setpoint (critical occupancy) 12 %, wide green bounds for unsaturated tests."""
    return ControllerContext(segment=np.array([0]), critical_occupancy_pct=np.array([12.0]),
                             free_speed_kmh=np.array([100.0]), storage_veh=np.array([200.0]),
                             saturation_vehph=np.array([1800.0]), cycle_s=40.0, green_min_s=green_min,
                             green_max_s=green_max, action="seconds", n_segments=1)


def meas(y, green, speed=100.0, queue=0.0, demand=0.0, flow=None):
    """One ramp's measurements; by default the ramp used its whole green (flow = saturation x green / cycle)."""
    a = lambda v: np.array([[float(v)]])  # noqa: E731
    flow = 1800.0 * min(green, 40.0) / 40.0 if flow is None else flow
    return Measurements(a(y), a(speed), a(queue), a(demand), a(flow), a(green))


def run_toy_plant(ctrl, F, y0, steps, alpha=30.0):
    """Discrete ultra-local plant y(k+1) = y(k) + h (F + alpha u(k)), h = 2/3 min, u in min."""
    h = 40.0 / 60.0
    y, g, ys = y0, 20.0, [y0]
    ctrl.reset(1)
    for _ in range(steps):
        g = float(ctrl.greens(meas(y, g))[0, 0])
        y = y + h * (F + alpha * g / 60.0)
        ys.append(y)
    return np.array(ys), g


def test_ip_drives_the_error_to_zero_at_the_rate_kp_sets():
    ctrl = IntelligentProportional(toy_ctx(), IpParams(estimator="one-step"), adaptive=None)
    ys, _ = run_toy_plant(ctrl, F=-10.5, y0=18.0, steps=30)
    e = ys - 12.0
    # with the one-step estimate the closed loop is e(k+1) = (1 - K_P h) e(k), h = 2/3 min
    np.testing.assert_allclose(e[3:20] / e[2:19], 1.0 - 0.5 * 40.0 / 60.0, rtol=1e-6)
    assert abs(e[-1]) < 1e-4


def test_ip_with_the_algebraic_estimator_converges():
    ctrl = IntelligentProportional(toy_ctx(), IpParams(estimator="algebraic"), adaptive=None)
    ys, _ = run_toy_plant(ctrl, F=-10.5, y0=18.0, steps=60)
    e = np.abs(ys - 12.0)
    assert e[-1] < 1e-3 * e[0] and np.all(e[-10:] < 1e-2)


def test_one_step_estimate_recovers_a_constant_f():
    ctrl = IntelligentProportional(toy_ctx(), adaptive=None)
    run_toy_plant(ctrl, F=-7.0, y0=10.0, steps=5)
    assert ctrl.estimate_f()[0, 0] == pytest.approx(-7.0, abs=1e-9)


def test_algebraic_estimator_is_exact_on_linear_signals():
    h, window, alpha = 2.0 / 3.0, 5, 30.0
    a, b = algebraic_weights(window, h)
    t = np.arange(window + 1) * h
    for F, u0, y0 in [(3.0, 0.0, 7.0), (-2.5, 0.4, 1.0)]:
        y = y0 + (F + alpha * u0) * t
        f_hat = -(a @ y + alpha * b @ np.full(window + 1, u0))
        assert f_hat == pytest.approx(F, abs=1e-9)
    ctrl = IntelligentProportional(toy_ctx(), IpParams(estimator="algebraic", window=window), adaptive=None)
    run_toy_plant(ctrl, F=-9.0, y0=14.0, steps=60)  # the green settles: y is linear again
    assert ctrl.estimate_f()[0, 0] == pytest.approx(-9.0, abs=1e-6)


def test_alinea_anti_windup_leaves_the_bound_when_the_error_changes_sign():
    ctrl = Alinea(toy_ctx(15.0, 29.0), adaptive=None)
    ctrl.reset(1)
    g = 29.0
    for _ in range(100):  # long saturation: occupancy far below the setpoint
        g = float(ctrl.greens(meas(5.0, g))[0, 0])
        assert g == 29.0
    g = float(ctrl.greens(meas(12.5, g))[0, 0])  # error changes sign
    assert g == pytest.approx(29.0 - 0.5)
    # the override's 40 s green fed back does not wind it up either: the effective green is clipped
    assert float(ctrl.greens(meas(13.0, 40.0))[0, 0]) == pytest.approx(28.0)


@pytest.mark.parametrize("name", ["alinea-critical", "pi-alinea", "ip"])
def test_ramp_demand_below_the_green_rate_does_not_wind_the_green_up(name):  # setpoint fixed at 12 %
    """A ramp carrying 900 veh/h (an effective 20 s of green) under a light motorway: the commanded
    green may rise to 29 s, but the controllers integrate from the 20 s the ramp used, so the
    first cycle after the occupancy crosses the setpoint already restrains the ramp."""
    ctx = toy_ctx(15.0, 29.0)
    ctrl = make_controller(name, ctx, adaptive=None) if name == "ip" else make_controller(name, ctx)
    ctrl.reset(1)
    demand = 900.0
    effective = demand / 1800.0 * 40.0  # 20 s
    g = 22.0
    for _ in range(100):  # occupancy 8 %, 4 points below the setpoint, for 100 cycles
        g = float(ctrl.greens(meas(8.0, g, demand=demand, flow=demand))[0, 0])
    # not wound up to the 29 s bound: one step of the law above the 20 s used (ALINEA, iP: 24 s)
    assert effective < g < 29.0
    # the occupancy steps above the setpoint (12 %): the green drops below the 20 s the ramp uses
    g = float(ctrl.greens(meas(14.0, g, demand=demand, flow=demand))[0, 0])
    assert g < effective


def test_adaptive_setpoint_rule():
    ctx = toy_ctx()
    rule = AdaptiveSetpoint()
    sp = np.array([[12.0]])
    vf, crit = ctx.free_speed_kmh, ctx.critical_occupancy_pct
    assert rule.update(sp, np.array([[95.0]]), vf, crit)[0, 0] == pytest.approx(12.15)  # V > V_f - 10
    assert rule.update(sp, np.array([[85.0]]), vf, crit)[0, 0] == pytest.approx(11.7)
    assert rule.update(np.array([[17.9]]), np.array([[95.0]]), vf, crit)[0, 0] == pytest.approx(18.0)  # bounded


def test_queue_management_bound():
    qm = QueueManagement(max_queue_fraction=0.9)
    ctx = toy_ctx(15.0, 29.0)
    # demand 1500 veh/h, queue 175 of w_max 180: r >= 1500 - 5 * 90 = 1050 veh/h -> 23.3 s of green
    g = qm.min_green_s(meas(10.0, 20.0, queue=175.0, demand=1500.0), ctx)
    assert g[0, 0] == pytest.approx(1050.0 / 1800.0 * 40.0)
    ctrl = Alinea(ctx, adaptive=None, queue_management=qm)
    ctrl.reset(1)
    assert ctrl.greens(meas(20.0, 15.0, queue=175.0, demand=1500.0))[0, 0] == pytest.approx(1050.0 / 1800.0 * 40.0)


def test_unknown_controller_lists_valid_names():
    with pytest.raises(ValueError, match=r"unknown controller 'bang-bang'; valid: \['no-metering', 'fixed-time'"):
        make_controller("bang-bang", toy_ctx())
    with pytest.raises(ValueError, match="estimator"):
        IpParams(estimator="kalman")


@pytest.mark.parametrize("scenario", ["nominal", "lane-drop"])
@pytest.mark.parametrize("name", NAMES)
def test_controllers_on_the_env_stay_in_bounds(name, scenario):
    env = RampMeteringEnv(scenario=scenario, **env_options(name))
    ctrl = make_controller(name, ControllerContext.from_env(env))
    obs, info = env.reset(seed=3)
    ctrl.reset(1)
    while True:
        action, _ = ctrl.predict(obs)
        obs, _, terminated, _, info = env.step(action)
        g = info["green_s"]
        assert np.all(np.isfinite(g))
        override_or_dark = info["override"] | (not env.config.metering)
        assert np.all(np.where(override_or_dark, g == 40.0, (g >= 15.0) & (g <= 29.0)))
        assert np.all(info["queue_veh"] >= 0.0)
        if terminated:
            break


@pytest.mark.parametrize("name", ["alinea", "ip", "pi-alinea"])
def test_vector_and_single_envs_give_the_same_greens(name):
    seeds = [5, 6, 7]
    venv = RampMeteringVectorEnv(3, **env_options(name))
    vctrl = make_controller(name, ControllerContext.from_env(venv))
    obs_v, info_v = venv.reset(seed=seeds)
    vctrl.reset(3)
    singles = [RampMeteringEnv(**env_options(name)) for _ in seeds]
    sctrls = [make_controller(name, ControllerContext.from_env(e)) for e in singles]
    infos = [e.reset(seed=s)[1] for e, s in zip(singles, seeds)]
    for c in sctrls:
        c.reset(1)
    for _ in range(120):
        obs_v, _, _, _, info_v = venv.step(vctrl.act(info_v))
        infos = [e.step(c.act(i))[4] for e, c, i in zip(singles, sctrls, infos)]
        np.testing.assert_array_equal(info_v["green_s"], np.stack([i["green_s"] for i in infos]))


def test_predict_from_observation_matches_act_from_info_and_resets_on_episode_start():
    env = RampMeteringEnv(observation="rich")
    a, b = (make_controller("ip", ControllerContext.from_env(env)) for _ in range(2))
    obs, info = env.reset(seed=1)
    a.reset(1)
    b.reset(1)
    for _ in range(50):
        act_obs, _ = a.predict(obs)
        act_info = b.act(info)
        np.testing.assert_allclose(act_obs, act_info, atol=1e-5)
        obs, _, _, _, info = env.step(act_info)
    a.predict(obs[None], episode_start=np.array([True]))
    assert np.all(a.count == 1)
    with pytest.raises(ValueError, match="rich"):
        a.predict(np.zeros(14, np.float32))
