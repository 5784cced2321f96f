"""The house's layering, read from the imports (AST, no import run): no import circle in the
``ramp_env`` package nor in the ``agents`` one (typing-only imports included), the harness and the
protocol reaching our agents only through the policy registry, the protocol package importing of
``agents`` the harness only, and the CLI package in modules of at most 300 lines."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module_imports(package: str) -> dict[str, set[str]]:
    """Each module of ``package`` and the modules of that package it imports (anywhere in the file)."""
    mods: dict[str, set[str]] = {}
    for path in (ROOT / package).rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names)  # `from pkg import module`
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
        mods[name] = found
    return {m: {i for i in imps if i in mods and i != m} for m, imps in mods.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph``, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        state[m] = 2
        stack.pop()
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_no_import_circle_in_the_env_package():
    graph = _module_imports("ramp_env")
    assert len(graph) > 30 and "ramp_env.task.metering" in graph["ramp_env.envs.env"]  # the scan sees the package
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph))}"
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]  # the check finds one


def test_no_import_circle_in_the_agents_package():
    graph = _module_imports("agents")
    assert "agents.evaluation" in graph["agents.protocol.score"]  # the scan sees the package
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph))}"


#: The modules of our own agents, and their names, which the harness and the protocol look up in the registry.
OWN_AGENT_MODULES = {"agents.shared_policy", "agents.residual", "agents.es_residual", "agents.es_shared",
                     "agents.shipped_agents"}
OWN_AGENT_NAMES = ("ppo", "ppo-shared", "recurrent-ppo", "ppo-residual", "es-residual", "es-shared")


#: The protocol package, and the modules of agents/ besides it that it may import: the package's root and the
#: harness (its rollout, actors, policy registry, runs by name, statistics, outputs, seeds, files).
PROTOCOL = "agents.protocol"
HARNESS = {"agents", "agents.rollout", "agents.actors", "agents.registry", "agents.evaluation", "agents.statistics",
           "agents.results", "agents.seeds", "agents.files"}


def _protocol_modules(graph: dict[str, set[str]]) -> list[str]:
    """The modules of the protocol package in ``graph``."""
    return sorted(m for m in graph if m == PROTOCOL or m.startswith(f"{PROTOCOL}."))


def _source(module: str) -> Path:
    """The file of ``module`` (a package's ``__init__.py``)."""
    path = ROOT.joinpath(*module.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def test_the_harness_and_the_protocol_know_our_agents_only_by_the_registry():
    graph = _module_imports("agents")
    assert HARNESS <= set(graph)  # every harness module is one
    for module in (*sorted(HARNESS), *_protocol_modules(graph)):
        assert not graph[module] & OWN_AGENT_MODULES, f"{module} imports {sorted(graph[module] & OWN_AGENT_MODULES)}"
        code = _source(module).read_text()
        named = [n for n in OWN_AGENT_NAMES if f'"{n}"' in code or f"'{n}'" in code]
        assert not named, f"{module} names {named}: look them up in the registry (agents.registry.agent_kinds)"


def _reached(graph: dict[str, set[str]], module: str) -> set[str]:
    """The modules ``module`` imports, directly or through others."""
    seen: set[str] = set()
    todo = [module]
    while todo:
        for n in graph[todo.pop()] - seen:
            seen.add(n)
            todo.append(n)
    return seen


def test_the_harness_and_the_protocol_never_reach_our_training_code():
    graph = _module_imports("agents")
    assert "agents.training" in _reached(graph, "agents.shipped_agents")  # the check sees our agents' training
    for module in (*sorted(HARNESS), *_protocol_modules(graph)):
        assert "agents.training" not in _reached(graph, module), f"{module} reaches agents.training"


def test_the_protocol_package_imports_the_harness_and_none_of_our_agents():
    graph = _module_imports("agents")
    protocol = _protocol_modules(graph)
    assert {f"{PROTOCOL}.references", f"{PROTOCOL}.stochastic_plan", f"{PROTOCOL}.leaderboard"} <= set(protocol)
    for module in protocol:
        outside = graph[module] - set(protocol) - HARNESS
        assert not outside, f"{module} imports {sorted(outside)}: the protocol depends on the harness only"
    assert graph["agents.shipped_agents"] - HARNESS  # the check sees our agents' imports


def test_the_cli_package_has_no_module_over_300_lines():
    modules = sorted((ROOT / "agents" / "cli").glob("*.py"))
    assert len(modules) >= 5
    long = {p.name: n for p in modules if (n := len(p.read_text().splitlines())) > 300}
    assert not long, long


#: ramp_env's layers, lowest first: a module may import its own layer's modules and those of the layers below.
LAYERS = ("ramp_env.units ramp_env.options ramp_env.bundle", "ramp_env.road", "ramp_env.plants", "ramp_env.task",
          "ramp_env.envs ramp_env.suite ramp_env")


def _layer(module: str) -> int:
    """The index in :data:`LAYERS` of ``module``'s layer."""
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or (p != "ramp_env" and module.startswith(p + ".")) for p in prefixes.split()):
            return i
    raise AssertionError(f"{module} is in no layer")


def test_the_env_package_imports_one_way_down_its_layers():
    graph = _module_imports("ramp_env")
    assert {"ramp_env.road.network", "ramp_env.plants.simulator", "ramp_env.task.metering", "ramp_env.envs.env"} <= set(graph)
    assert _layer("ramp_env.road.network") < _layer("ramp_env.plants.ctm") < _layer("ramp_env.task.actions")
    upward = sorted(f"{m} -> {i}" for m, imps in graph.items() for i in imps if _layer(i) > _layer(m))
    assert not upward, f"imports up the layers: {upward}"
