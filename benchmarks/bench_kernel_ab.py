"""The CTM kernel of another revision against this working tree's, timed alternately in one process; prints JSON.

    python benchmarks/bench_kernel_ab.py [REV] [--n 1024] [--rounds 40]

`bench_compare.py` runs whole revisions in alternating subprocesses; on a shared VM their rates drift
by more than a 10 % change between rounds (docs/benchmarks.md). This compiles both kernels into this
process instead (``ctm_block`` and ``limited_capacity`` of ``ramp_env/plants/ctm.py`` with the whole of
``ramp_env/plants/cycle.py``, from ``git show REV:...`` and from the working tree, each as a module of
its own, uncached) and calls them in turn, call by call, on the same state: ``n`` nominal days at
cycle 120 (``agents.bench``), restored before each call. Reports per variant the median and the best
thread CPU time per scenario-cycle (µs), their ratios (working tree / REV: below 1 is faster), and
whether one call of each leaves the same state, bit for bit. Three runs of this tree against its own
HEAD (80 rounds) gave best ratios of 1.027, 1.018 and 0.992 on the 2-vCPU development VM (medians
0.95-1.14), and five runs of one variant 0.96-1.06: read the best ratio, and a change under about 5 %
as none (``bench_compare.py``'s rounds drift by 30 %).
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CYCLE, CTM = "ramp_env/plants/cycle.py", "ramp_env/plants/ctm.py"
KERNEL_FUNCTIONS = ("ctm_block", "limited_capacity")


def kernel_source(cycle_py: str, ctm_py: str) -> str:
    """One module's text: ``cycle_py`` whole, then :data:`KERNEL_FUNCTIONS` of ``ctm_py`` with their
    decorators and ``ctm_py``'s imports from ``ramp_env.units``, numba's cache off."""
    tree = ast.parse(ctm_py)
    lines = ctm_py.splitlines(keepends=True)
    found = {node.name: "".join(lines[node.decorator_list[0].lineno - 1 if node.decorator_list else node.lineno - 1:node.end_lineno])
             for node in tree.body if isinstance(node, ast.FunctionDef) and node.name in KERNEL_FUNCTIONS}
    missing = [f for f in KERNEL_FUNCTIONS if f not in found]
    if missing:
        raise ValueError(f"{CTM}: no top-level {missing}")
    units = [ast.get_source_segment(ctm_py, node) for node in tree.body
             if isinstance(node, ast.ImportFrom) and node.module == "ramp_env.units"]
    text = cycle_py + "\n" + "\n".join(units) + "\n\n" + "\n\n".join(found[f] for f in KERNEL_FUNCTIONS)
    return text.replace("cache=True", "cache=False")


def load_kernel(source: str, tag: str, folder: Path) -> Callable:
    """``ctm_block`` of ``source`` (:func:`kernel_source`), imported as module ``kernel_ab_<tag>``."""
    path = folder / f"kernel_ab_{tag}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module.ctm_block


def revision_file(rev: str, path: str) -> str:
    """``path`` at git revision ``rev`` of this checkout; ValueError naming the revision if git has none."""
    done = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"git show {rev}:{path}: {done.stderr.strip()}")
    return done.stdout


def compare(rev: str, n: int = 1024, rounds: int = 40) -> dict:
    """REV's kernel against the working tree's (module docstring), on one numba thread."""
    from agents.bench import nominal_at_cycle_120

    sources = {rev: kernel_source(revision_file(rev, CYCLE), revision_file(rev, CTM)),
               "working tree": kernel_source((ROOT / CYCLE).read_text(), (ROOT / CTM).read_text())}
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as folder:
            kernels = [load_kernel(src, str(i), Path(folder)) for i, src in enumerate(sources.values())]
            sim = nominal_at_cycle_120(n)
            arrays = sim.row_arrays()
            saved = {name: a.copy() for name, a in arrays.items()}

            def restore() -> None:
                for name, a in arrays.items():
                    a[...] = saved[name]
            after = []
            for kernel in kernels:  # also compiles each before the timing
                restore()
                kernel(sim.kernel_args, 0, n)
                after.append({name: a.copy() for name, a in arrays.items()})
            same = all(np.array_equal(after[0][k], after[1][k], equal_nan=after[0][k].dtype.kind == "f") for k in arrays)
            times: list[list[float]] = [[], []]
            for r in range(rounds):
                for i in (0, 1) if r % 2 == 0 else (1, 0):  # alternate which goes first
                    restore()
                    t0 = time.thread_time()
                    kernels[i](sim.kernel_args, 0, n)
                    times[i].append(time.thread_time() - t0)
    finally:
        numba.set_num_threads(threads)
    us = {name: {"median_us_per_scenario_cycle": round(1e6 * statistics.median(t) / n, 4),
                 "best_us_per_scenario_cycle": round(1e6 * min(t) / n, 4)} for name, t in zip(sources, times)}
    return {**us, "working_tree_over_rev_median": round(statistics.median(times[1]) / statistics.median(times[0]), 4),
            "working_tree_over_rev_best": round(min(times[1]) / min(times[0]), 4), "same_state": bool(same),
            "n": n, "rounds": rounds, "rev": rev}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", nargs="?", default="HEAD", help="git revision to compare against (default HEAD)")
    ap.add_argument("--n", type=int, default=1024, help="scenarios (nominal days) per call (default 1024)")
    ap.add_argument("--rounds", type=int, default=40, help="calls of each kernel (default 40)")
    args = ap.parse_args(argv)
    if args.n < 1 or args.rounds < 1:
        raise SystemExit("--n and --rounds: at least 1")
    try:
        print(json.dumps(compare(args.rev, args.n, args.rounds), indent=2))
    except ValueError as err:
        raise SystemExit(str(err))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
