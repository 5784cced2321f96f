"""Sweeps: grid files, and a small grid on local Ray equal to the serial harness."""

from __future__ import annotations

import json

import pytest

from agents import cli
from agents.sweeps import Grid, grid_from_toml, run_ray, run_serial

pytest.importorskip("ray")


def test_grid_toml_and_its_errors(tmp_path):
    (tmp_path / "g.toml").write_text('policies = ["no-metering", "alinea"]\nscenarios = ["nominal"]\n'
                                     'demand_scales = [0.9, 1.0]\nseeds = "0-2"\n')
    grid = grid_from_toml(tmp_path / "g.toml")
    assert grid.seeds == (0, 1, 2) and len(grid.jobs()) == 4
    (tmp_path / "bad.toml").write_text('policies = ["alinea"]\nscenarios = ["nominal"]\nseeds = "0-1"\nspeed = 3\n')
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['speed'\]"):
        grid_from_toml(tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="grid file not found"):
        grid_from_toml(tmp_path / "none.toml")


@pytest.mark.slow
def test_a_small_grid_on_local_ray_gives_the_serial_records():
    grid = Grid(("no-metering", "alinea", "ip"), ("nominal", "lane-drop"), (0, 1), (1.0, 1.1))
    assert run_ray(grid, num_cpus=2) == run_serial(grid)


@pytest.mark.slow
def test_sweep_prints_the_records_evaluate_prints(capsys):
    argv = ["--policy", "no-metering,alinea", "--scenario", "lane-drop", "--seeds", "0-1", "--json"]
    assert cli.main(["evaluate", *argv]) == 0
    serial = json.loads(capsys.readouterr().out)
    assert cli.main(["sweep", "--num-cpus", "2", *argv]) == 0
    assert json.loads(capsys.readouterr().out) == serial
