"""Inputs that used to slip through or crash, and the documentation's commands and examples, run as written."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from agents import cli
from agents.evaluation import evaluate
from agents.results import markdown_table
from agents.rollout import RunSpec
from agents.seeds import format_seeds, parse_seeds
from agents.statistics import summarize
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.road.network import load_network

from conftest import doc_block

ROOT = Path(__file__).resolve().parents[1]


def test_seed_lists_reject_repeats_reversed_ranges_and_negatives():
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    for text in ("0-3,7", "5", "0-99", "1,3,5-6"):
        assert format_seeds(parse_seeds(text)) == text
    with pytest.raises(ValueError, match=r"--seeds: seed\(s\) \[2\] given more than once"):
        parse_seeds("0-2,2")
    with pytest.raises(ValueError, match=r"range '5-2' runs backwards; write it low-high, e.g. 2-5"):
        parse_seeds("5-2")
    with pytest.raises(ValueError, match="non-negative integers"):
        parse_seeds("-3")


@pytest.mark.parametrize(("argv", "message"), [
    (["bench", "--seconds", "0"], "argument --seconds: expected a finite number > 0"),
    (["simulate", "--green", "nan"], "argument --green: a green must be in [15, 29] s"),
    (["simulate", "--green", "inf"], "argument --green"),
    (["simulate", "--green", "50"], "argument --green"),
    (["simulate", "--green", "-5"], "argument --green"),
    (["simulate", "--seed", "-1"], "argument --seed: expected a non-negative integer"),
    (["simulate", "--capacity-drop", "2"], "argument --capacity-drop"),
])
def test_bad_numbers_name_the_option(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_missing_or_too_short_scenarios_give_one_clear_line(tmp_path, capsys):
    assert cli.main(["simulate", "--scenario", str(tmp_path / "none.toml")]) == 2
    assert "scenario file not found" in capsys.readouterr().err
    short = tmp_path / "short.toml"
    short.write_text('name = "blink"\nstart_h = 6.0\nend_h = 6.005\n[demand]\ntimes_h = [6.0]\norigin = [1000.0]\n'
                     "R1 = [100.0]\nR2 = [100.0]\nR3 = [100.0]\n")
    assert cli.main(["simulate", "--scenario", str(short)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "shorter than one 40 s cycle" in err[0]
    with pytest.raises(ValueError, match="shorter than one 40 s cycle"):
        RampMeteringEnv(scenario=str(short))


def test_the_env_keeps_the_network_files_cell_length(tmp_path):
    text = (ROOT / "ramp_env" / "data" / "paper_network.toml").read_text().replace("cell_length_km = 0.5", "cell_length_km = 0.25")
    (tmp_path / "fine.toml").write_text(text)
    net = load_network(tmp_path / "fine.toml")
    env = RampMeteringEnv(network=str(tmp_path / "fine.toml"), dt_s=5.0)  # finer cells need a shorter step (CFL)
    assert env.task.sim.network.n_cells == net.n_cells > 50
    assert RampMeteringEnv(network=str(tmp_path / "fine.toml"), cell_length_km=0.5).task.sim.network.n_cells == 26


def test_a_single_seed_prints_no_nan():
    table = markdown_table(summarize(evaluate(["no-metering", "alinea"], [RunSpec.of_scenario("nominal")], [4])))
    assert "nan" not in table and "| nominal | alinea | 1 |" in table


def test_plot_writes_to_its_out_folder_not_into_the_results(tmp_path):
    res = tmp_path / "res"
    assert cli.main(["evaluate", "--policy", "no-metering,alinea", "--seeds", "0-1", "--out", str(res), "--no-progress"]) == 0
    before = sorted(p.name for p in res.iterdir())
    assert cli.main(["plot", str(res), "--out", str(tmp_path / "figs")]) == 0
    assert sorted(p.name for p in res.iterdir()) == before
    assert (tmp_path / "figs" / "comparison.png").is_file()


@pytest.mark.slow
def test_quickstart_and_controller_example_run_as_written(capsys):
    exec(compile(doc_block("rl-quickstart"), "docs:rl-quickstart", "exec"), {})
    exec(compile(doc_block("controller-example"), "docs:controller-example", "exec"), {})
    out = capsys.readouterr().out
    assert re.search(r"TTS \d+ veh h, mean speed [\d.]+ km/h, largest R2 queue \d+ veh, breakdowns \d+", out)
    assert "total_timesteps" in out and "ep_rew_mean" in out  # SB3's progress table, VecMonitor's episode returns


@pytest.mark.slow
def test_multi_agent_example_runs_as_written():
    pytest.importorskip("supersuit")
    scope: dict = {}
    exec(compile(doc_block("marl-example"), "docs:marl-example", "exec"), scope)
    assert scope["model"].num_timesteps >= 5_000 and scope["venv"].num_envs == 12


@pytest.mark.slow
def test_your_own_motorway_walkthrough(tmp_path, monkeypatch, capsys):
    """Every line of the walkthrough, as docs/your_own_motorway.md writes it (outputs under a temporary folder)."""
    monkeypatch.chdir(ROOT)
    lines = [ln for ln in doc_block("your-own-motorway").splitlines() if ln.strip()]
    assert len(lines) == 4
    for line in lines:
        argv = shlex.split(line)
        if argv[0] == "python":
            done = subprocess.run([sys.executable, *argv[1:]], capture_output=True, text=True, cwd=ROOT)
            assert done.returncode == 0, done.stderr
            assert "| C (M2 merge) |" in done.stdout
            continue
        assert argv[0] == "ramp-env"
        argv = [a.replace("results/", f"{tmp_path}/") for a in argv[1:]]
        if argv[0] in ("evaluate", "compare"):
            argv.append("--no-progress")
        assert cli.main(argv) == 0, line
    out = capsys.readouterr().out
    assert "oracle †" in out and "| examples/my_motorway/scenario.toml | alinea |" in out
    figures = sorted(p.name for p in (tmp_path / "my_motorway" / "figures").iterdir())
    assert figures == ["my-peak_day0_ramp_flows.png", "my-peak_day0_ramps.png", "my-peak_day0_segments.png",
                       "my-peak_day0_setpoints.png", "my-peak_day0_spacetime.png"]


def test_a_command_that_needs_an_extra_names_it_in_one_line(monkeypatch, capsys):
    """`ramp-env score --policy ppo` without the marl extra once ended in a raw ModuleNotFoundError."""
    import agents.cli.protocol as protocol_commands

    def needs_pettingzoo(args):
        raise ModuleNotFoundError("No module named 'pettingzoo'", name="pettingzoo")

    monkeypatch.setattr(protocol_commands, "cmd_tasks", needs_pettingzoo)  # build_parser binds the command at each call
    assert cli.main(["tasks"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['ramp-env: error: tasks needs the optional package \'pettingzoo\': pip install "ramp-env[marl]"']



def test_building_the_command_line_imports_none_of_the_rl_marl_search_ray_or_plot_extras():
    """Every command's parser is built at each call: a command's options must not import another's extra
    (``train-es-shared``'s defaults once pulled PettingZoo into ``ramp-env evaluate``, ``train-es``' and
    ``references``' SB3 and torch into every command: 1.5 s of each start)."""
    code = ("import sys, agents.cli as c; c.build_parser(); print(sorted(m for m in ('torch', 'stable_baselines3', "
            "'sb3_contrib', 'pettingzoo', 'supersuit', 'cma', 'ray', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
