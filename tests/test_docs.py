"""The documentation against the code: the generated tables name every env option, action kind,
observation entry and info key; the documented ranges are the env's; every code block of the
README and of docs/ runs (python) or parses (shell); the README stays short and its links resolve."""

from __future__ import annotations

import dataclasses
import json
import re
import shlex
import tomllib
from pathlib import Path

import gymnasium as gym
import pytest

from agents import cli
from agents.doc_tables import GENERATED, INFO
from ramp_env.task.actions import ACTION_TYPES
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.task.observations import OBSERVATION_TYPES
from ramp_env.options import spec_of
from ramp_env.task.config import EnvConfig

from conftest import doc_pages, load_script

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: The tested blocks other tests run with their own assertions (tests/test_cli_inputs.py; a name's
#: registration in a fresh interpreter, tests/test_outside_methods.py).
TESTED_ELSEWHERE = {"rl-quickstart", "controller-example", "marl-example", "your-own-motorway", "register-your-method"}


@pytest.fixture(scope="module")
def generated() -> dict[str, str]:
    return {name: make() for name, make in GENERATED.items()}


def included(snippet: str) -> list[str]:
    """The pages of docs/ that include ``_generated/<snippet>.md``."""
    return [p.name for p in doc_pages()[1:] if f"{{include}} _generated/{snippet}.md" in p.read_text()]


def test_every_generated_table_is_on_a_page():
    assert all(included(name) for name in GENERATED), {name: included(name) for name in GENERATED}


def test_the_options_table_names_every_env_option(generated):
    names = [f.name for f in dataclasses.fields(EnvConfig)]
    for name in names:
        assert f"| `{name}` |" in generated["options"], name
    assert "`'nominal'`" in generated["options"] and "`8.0`" in generated["options"]  # defaults from the dataclass


def test_the_actions_table_names_every_action_kind(generated):
    for name in ACTION_TYPES:
        assert f"| `{name}` |" in generated["actions"], name
    assert "MultiDiscrete([15 15 15])" in generated["actions"] and "`max_correction_s=5.0`" in generated["actions"]


@pytest.mark.parametrize("observation", list(OBSERVATION_TYPES))
def test_the_observation_tables_name_every_entry(generated, observation):
    layout = RampMeteringEnv(observation=observation).task.observation_layout()
    table = generated[f"observation-{observation}"]
    rows = [line for line in table.splitlines()[2:]]
    assert len(rows) == len(layout)
    for i, name in enumerate(layout):
        assert rows[i].startswith(f"| {i} | `{name}` |"), (i, name)


#: Options that add info keys of their own (each run once beside the defaults).
INFO_OPTIONS = ({}, {"sensor_faults": True}, {"vsl": True}, {"scenario": "rain"}, {"scenario": "snow"}, {"scenario": "calendar"},
                {"scenario": "roadworks"})


def test_the_info_table_names_every_key_an_episode_reports(generated):
    keys: set[str] = set()
    for options in INFO_OPTIONS:
        env = RampMeteringEnv(**options)
        _, info = env.reset(seed=0)
        keys |= set(info)
        terminated = False
        while not terminated:
            _, _, terminated, _, info = env.step(env.action_space.sample())
            keys |= set(info)
    assert "kpis" in keys and "tts" in keys
    assert keys == set(INFO)  # a key added to (or dropped from) the env's info needs its row in agents.doc_tables.INFO
    for key in keys:
        assert f"| `{key}` |" in generated["info"], key


def _accepts(name: str, value) -> bool:
    """Whether the env takes ``value`` for option ``name`` (every check: options, plant, network, scenario)."""
    try:
        config = EnvConfig(**{name: value})
        config.sim_config()
        config.network_and_scenario()
    except ValueError:
        return False
    return True


#: The options whose valid values are one interval, and no more than that (:attr:`OptionSpec.bounds`).
INTERVALS = {f.name: spec_of(f).bounds for f in dataclasses.fields(EnvConfig) if spec_of(f).bounds and not spec_of(f).allowed}


@pytest.mark.parametrize("name", list(INTERVALS))
def test_documented_ranges_are_the_envs(name):
    low, high, low_in, high_in = INTERVALS[name]
    integer = isinstance(low, int) and isinstance(high, int)
    step = 1 if integer else 1e-9 * max(1.0, abs(high))
    assert _accepts(name, low) is low_in and _accepts(name, high) is high_in, (name, low, high)
    assert not _accepts(name, low - step) and not _accepts(name, high + step), (name, low, high)
    assert _accepts(name, (low + high) // 2 if integer else 0.5 * (low + high))


def test_the_env_docstring_names_every_action_kind_option_and_the_current_version():
    doc = RampMeteringEnv.__doc__
    action_section = doc.split("## Action space")[1].split("## Observation space")[0]
    for name in ACTION_TYPES:
        assert f'action="{name}"' in action_section, name
    config_doc = " ".join(EnvConfig.__doc__.split())
    for f in dataclasses.fields(EnvConfig):
        assert re.search(rf"\b{f.name}\b", config_doc), f"EnvConfig's docstring does not describe {f.name}"
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    env_versions = {int(re.search(r"-v(\d+)$", i).group(1)) for i in gym.registry if i.startswith("ramp_env/")}
    history = doc.split("## Version history")[1]
    latest = re.search(r"\* v(\d+) \(ramp-env ([\d.]+)\)", history)
    assert latest and int(latest.group(1)) == max(env_versions)
    assert version.startswith(latest.group(2)), (version, latest.group(2))


def code_blocks(kinds: tuple[str, ...]) -> list[tuple[str, str, str | None]]:
    """(page, code, tag or None) of every fenced block of ``kinds`` in the README and docs/."""
    blocks = []
    for page in doc_pages():
        text = page.read_text()
        for m in re.finditer(r"(?:<!-- tested: ([\w-]+) -->\s*)?```(\w+)\n(.*?)```", text, re.S):
            if m.group(2) in kinds:
                blocks.append((str(page.relative_to(ROOT)), m.group(3), m.group(1)))
    return blocks


PYTHON = [b for b in code_blocks(("python",)) if b[2] not in TESTED_ELSEWHERE]


def test_every_python_block_is_tagged_and_run():
    """A python block is run here (below) or, tagged as one of :data:`TESTED_ELSEWHERE`, by its own test."""
    tags = [tag for _, _, tag in code_blocks(("python", "bash")) if tag]
    assert TESTED_ELSEWHERE <= set(tags), TESTED_ELSEWHERE - set(tags)
    assert len(tags) == len(set(tags)), f"a tag used twice: {tags}"
    untagged = [page for page, _, tag in code_blocks(("python",)) if tag is None]
    assert not untagged, f"python blocks without a <!-- tested: NAME --> tag: {untagged}"


@pytest.mark.parametrize(("page", "code", "tag"), PYTHON, ids=[f"{p}:{t}" for p, _, t in PYTHON])
def test_python_block_runs_as_written(page, code, tag):
    exec(compile(code, f"{page}:{tag}", "exec"), {})


def shell_lines() -> list[tuple[str, str]]:
    """(page, command line) of every shell block's commands, comments dropped."""
    lines = []
    for page, code, _ in code_blocks(("bash", "sh", "console")):
        for line in code.replace("\\\n", " ").splitlines():  # a continued line is one command
            line = line.split(" # ")[0].strip()
            if line and not line.startswith("#"):
                lines.append((page, line))
    return lines


CI_INSTALL = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln.strip().startswith("pip install")]


@pytest.mark.parametrize(("page", "line"), shell_lines())
def test_shell_line_is_valid(page, line):
    """Each command of a shell block: ramp-env commands parse (the CLI's own parser), scripts exist,
    install chains are the ones .ci/run runs. The long runs themselves are not executed here."""
    for command in (c.strip() for c in line.split("&&")):
        argv = shlex.split(command)
        if argv[0] == "ramp-env":
            cli.build_parser().parse_args(argv[1:])
        elif argv[0] == "python" and argv[1] != "-m":
            assert (ROOT / argv[1]).is_file(), f"{page}: {argv[1]} does not exist"
        elif argv[0] == "pip":
            assert any(command.split(" #")[0].strip() == ci.split(" #")[0].strip() for ci in CI_INSTALL), \
                f"{page}: {command!r} is not what .ci/run installs"
        else:
            assert argv[0] in ("python3", ".", "pytest", "sphinx-build", "cd"), f"{page}: unknown command {argv[0]!r}"


def test_readme_is_short_and_its_links_resolve():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) < 8 * 1024
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", readme)
    assert links and all((ROOT / link).is_file() for link in links if "://" not in link), links
    for page in doc_pages()[1:]:
        for link in re.findall(r"\]\(([^)#:]+\.md)(?:#[^)]*)?\)", page.read_text()):
            assert (page.parent / link).is_file(), f"{page.name} links to {link}, which does not exist"


def test_readme_headline_is_the_results_table():
    """The README's headline figures are the nominal TTS gains % of docs/results.md's Results table
    (``scripts/readme_tables.py`` rewrites both)."""
    readme = (ROOT / "README.md").read_text()
    block = (DOCS / "results.md").read_text().split("<!-- table: results-ctm -->")[1].split("<!-- /table -->")[0]
    figures = re.findall(r"<!-- headline: ([\w-]+) -->(.*?)<!-- /headline -->", readme)
    assert len(figures) >= 3
    for policy, figure in figures:
        row = re.search(rf"^\| nominal \| {re.escape(policy)}(?: [†‡])? \|(.*)$", block, re.M)
        assert row, policy
        assert row.group(1).split("|")[2].strip() == figure, (policy, figure, row.group(0))


def test_readme_tables_script_knows_every_table_block():
    """Every ``<!-- table: NAME -->`` block of docs/ and the README is one of scripts/readme_tables.py's
    tables, on the page it names."""
    script = load_script("readme_tables")

    def path(table) -> Path:
        return ROOT / "README.md" if table.page == script.README else DOCS / table.page

    for page in [*doc_pages(), ROOT / "README.md"]:
        for name in re.findall(r"<!-- table: ([\w-]+) -->", page.read_text()):
            assert name in script.TABLES and path(script.TABLES[name]) == page, (page.name, name)
    assert all(path(t).is_file() for t in script.TABLES.values())


def test_readme_tables_rewrites_the_headline_from_the_results_run(tmp_path):
    rt = load_script("readme_tables")
    summary = [{"scenario": "nominal", "policy": "oracle", "tts_diff_vs_ref_pct": -8.25},
               {"scenario": "nominal", "policy": "alinea", "tts_diff_vs_ref_pct": 0.2},
               {"scenario": "lane-drop", "policy": "oracle", "tts_diff_vs_ref_pct": -1.3},
               {"scenario": "nominal", "policy": "no-metering"}]
    (tmp_path / "runs.json").write_text(json.dumps({"summary": summary}))
    figures = rt.headline_figures(tmp_path)
    assert figures == {"oracle": "+8.2", "alinea": "−0.2"}
    text = "saves <!-- headline: oracle -->x<!-- /headline --> %, <!-- headline: alinea -->y<!-- /headline --> %"
    assert rt.replace_headline(text, figures) == ("saves <!-- headline: oracle -->+8.2<!-- /headline --> %, "
                                                  "<!-- headline: alinea -->−0.2<!-- /headline --> %")
    with pytest.raises(ValueError, match="no nominal result for policy 'ppo'"):
        rt.replace_headline("<!-- headline: ppo -->1<!-- /headline -->", figures)
