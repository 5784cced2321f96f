"""The house's layering, read from the imports (AST, no import run): no import circle in the
``ramp_env`` package nor in the ``agents`` one (typing-only imports included), the harness and the
protocol reaching our agents only through the policy registry, and the CLI package in modules of
at most 300 lines."""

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
    assert len(graph) > 30 and "ramp_env.task" in graph["ramp_env.env"]  # the scan sees the package
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph))}"
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]  # the check finds one


def test_no_import_circle_in_the_agents_package():
    graph = _module_imports("agents")
    assert "agents.evaluation" in graph["agents.protocol.score"]  # the scan sees the package
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph))}"


#: The modules of our own agents, and their names, which the harness and the protocol look up in the registry.
OWN_AGENT_MODULES = {"agents.shared", "agents.residual", "agents.shipped_agents"}
OWN_AGENT_NAMES = ("ppo-shared", "recurrent-ppo", "ppo-residual")


def test_the_harness_and_the_protocol_know_our_agents_only_by_the_registry():
    graph = _module_imports("agents")
    for module in ("agents.evaluation", "agents.protocol.score", "agents.protocol.leaderboard", "agents.protocol.references"):
        assert not graph[module] & OWN_AGENT_MODULES, f"{module} imports {sorted(graph[module] & OWN_AGENT_MODULES)}"
        code = (ROOT / f"{module.replace('.', '/')}.py").read_text()
        named = [n for n in OWN_AGENT_NAMES if f'"{n}"' in code or f"'{n}'" in code]
        assert not named, f"{module} names {named}: look them up in the registry (agents.evaluation.agent_kinds)"


def test_the_cli_package_has_no_module_over_300_lines():
    modules = sorted((ROOT / "agents" / "cli").glob("*.py"))
    assert len(modules) >= 5
    long = {p.name: n for p in modules if (n := len(p.read_text().splitlines())) > 300}
    assert not long, long
