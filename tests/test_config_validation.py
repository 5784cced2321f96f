"""Configuration validation, in one place: every bad option or parameter raises ValueError naming the
field and its allowed range (unknown names list the valid ones), for the signals
(:class:`~ramp_env.road.signals.SignalConfig`), each plant's parameters (:class:`~ramp_env.plants.CtmParams`,
:class:`~ramp_env.plants.MetanetParams`), the simulator (:class:`~ramp_env.plants.simulator.SimConfig`, CFL
on a network) and the env options (:class:`~ramp_env.task.config.EnvConfig`, through the env)."""

from __future__ import annotations

import pytest

from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.road.network import paper_network
from ramp_env.plants import CtmParams, MetanetParams
from ramp_env.road.scenarios import load_scenario
from ramp_env.road.signals import SignalConfig

CASES = [
    # the signals
    (lambda: SignalConfig(green_max_s=50.0), r"signal.green_max_s must be in \[15.0, 40.0\]"),
    (lambda: SignalConfig(cycle_s=5.0), r"signal.cycle_s must be in \[10.0, 600.0\]"),
    # the CTM plant's parameters
    (lambda: CtmParams(capacity_drop=1.0), r"capacity_drop must be in \[0, 1\) \(fraction of capacity\)"),
    (lambda: CtmParams(merge="zipper"), r"merge: unknown value 'zipper'; valid: \['priority', 'proportional'\]"),
    (lambda: CtmParams(breakdown_floor=0.99), "breakdown_floor must be in"),
    (lambda: CtmParams(breakdown="random"), r"breakdown: unknown value 'random'; valid: \['stochastic', 'deterministic'\]"),
    (lambda: CtmParams(breakdown_shape=0.5), "breakdown_shape must be in"),
    (lambda: SimConfig(params=CtmParams(breakdown_window_s=300.0)), "breakdown_window_s must be whole cycles"),
    # METANET's
    (lambda: MetanetParams(tau_s=0.0), "metanet.tau_s must be a finite number > 0"),
    (lambda: MetanetParams(phi=-1.0), "metanet.phi must be a finite number >= 0"),
    # the simulator
    (lambda: SimConfig(plant="metanet2"), r"plant: unknown value 'metanet2'; valid: \['ctm', 'metanet'\]"),
    (lambda: SimConfig(plant="metanet", params=CtmParams()), "the 'metanet' plant takes MetanetParams, got CtmParams"),
    (lambda: SimConfig(dt_s=7.0), "whole substeps"),
    (lambda: SimConfig(override_fraction=2.0), r"override_fraction must be in \(0, 1\] or None \(fraction of storage\)"),
    (lambda: Simulator(paper_network(), load_scenario("nominal"), SimConfig(dt_s=20.0)),
     r"dt_s = 20.0 s violates the CFL condition.*dt_s <= 14\.\d+ s"),
    # the env options
    (lambda: RampMeteringEnv(colour="red"), r"unexpected keyword argument 'colour'; valid options: \['scenario'"),
    (lambda: RampMeteringEnv(scenario="rush-hour"),
     r"unknown scenario 'rush-hour'.*\['nominal', 'lane-drop', 'lane-drop-all', 'incident', 'rain', 'snow', 'calendar', 'roadworks', 'hegyi2005', 'corridor'\]"),
    (lambda: RampMeteringEnv(plant="godunov"), r"plant: unknown value 'godunov'; valid: \['ctm', 'metanet'\]"),
    (lambda: RampMeteringEnv(breakdown="random"), r"breakdown: unknown value 'random'"),
    (lambda: RampMeteringEnv(demand_scale=-1.0), r"demand_scale must be in \(0, 3\]"),
    (lambda: RampMeteringEnv(action="continuous"),
     r"action: unknown value 'continuous'; valid: \['normalized', 'seconds', 'discrete', 'setpoint', 'residual'\]"),
    (lambda: RampMeteringEnv(capacity_drop=1.5), r"capacity_drop must be in \[0, 1\)"),
    (lambda: RampMeteringEnv(render_mode="video"), r"render_mode: unknown value .video."),
    (lambda: RampMeteringEnv(override_fraction=0.0), "override_fraction"),
    (lambda: RampMeteringEnv(plant="metanet", metanet={"eta": 60.0}), r"metanet: unknown field\(s\) \['eta'\]"),
]


@pytest.mark.parametrize(("make", "message"), CASES)
def test_a_bad_configuration_names_the_field_and_what_is_allowed(make, message):
    with pytest.raises(ValueError, match=message):
        make()
