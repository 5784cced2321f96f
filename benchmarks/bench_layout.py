"""Layout experiment: would a scenario-innermost state layout (SIMD over scenarios) speed the kernel?

    python benchmarks/bench_layout.py [--cells 26] [--substeps 5] [--plant]

A synthetic sweep with the access pattern and arithmetic of the Godunov kernel's interface loop
(density -> occupancy -> interpolated demand/supply from a 1001-interval triangular table, min of the two, density
update), without ramps or bookkeeping, in two layouts over the same numbers:

* ``scenario_outer``: state (scenarios, cells), one scenario at a time (the simulator's layout);
* ``scenario_inner``: state (cells, scenarios), the innermost loop over scenarios, which LLVM
  vectorises (the table lookups become gathers).

Prints JSON: ns per scenario-interface (thread CPU time, best of 15) for each layout and batch size, their ratio, whether the two
give the same bits, and the scenario-cycles/s one thread could reach if a cycle were this sweep alone
(an upper bound for the real kernel, which also merges ramps and keeps the books). On the development machine (2 vCPUs, AVX-512) the inner layout was never
faster, so the simulator keeps the scenario-outer layout (see docs/benchmarks.md).

``--plant`` adds, per batch size, on the paper network (its 26 cells and 5 internal steps): the
scenario-outer sweep at the plant's own operating points (the densities of nominal days at cycle 120,
a segment's real 2000-interval table) and the CTM kernel alone (``ctm_block``, the same days), each
as scenario-cycles/s on one thread and as a ratio to that batch's bound: whether the bound's
synthetic numbers flatter it, and whether the kernel's cost per scenario grows with the batch (as it
would if its ~3 kB of state per scenario-cycle, against the sweep's 0.4 kB, waited on memory).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from numba import njit

from agents.bench import godunov_sweep as scenario_outer
from agents.bench import best_thread_s, kernel_cycles_per_s, plant_table_sweep_cycles_per_s, synthetic_sweep_case
from ramp_env.plants.simulator import SimConfig
from ramp_env.road.network import paper_network


@njit(cache=True, error_model="numpy")
def scenario_inner(rho, table, x_fac, len_fac, acc, n_sub, dem_prev, in_prev):  # pragma: no cover - compiled by numba
    nc, n = rho.shape
    x_max = table.shape[0] - 1e-9
    t0, t1, t2, t3 = table[:, 0].copy(), table[:, 1].copy(), table[:, 2].copy(), table[:, 3].copy()
    for _ in range(n_sub):
        for i in range(nc + 1):
            if i < nc:
                r, a, xf = rho[i], acc[i], x_fac[i]
                rp = rho[i - 1] if i > 0 else rho[i]
                lf = len_fac[i - 1] if i > 0 else 0.0
                for s in range(n):
                    rc = r[s]
                    a[s] += rc
                    x = min(rc * xf, x_max)
                    j = int(x)
                    f = x - j
                    dem_i = 3.0 * (t0[j] + f * t1[j])
                    sup = 3.0 * (t2[j] + f * t3[j])
                    fm = min(5000.0 if i == 0 else dem_prev[s], sup)
                    if i > 0:
                        rp[s] += lf * (in_prev[s] - fm)
                    in_prev[s] = fm
                    dem_prev[s] = dem_i
            else:
                rp, lf = rho[i - 1], len_fac[i - 1]
                for s in range(n):
                    rp[s] += lf * (in_prev[s] - dem_prev[s])


def measure(n: int, nc: int, n_sub: int, repeats: int = 15) -> dict:
    table, rho0, x_fac, len_fac = synthetic_sweep_case(n, nc)
    outer = (rho0.copy(), table, x_fac, len_fac, np.zeros((n, nc)), n_sub)
    inner = (np.ascontiguousarray(rho0.T), table, x_fac, len_fac, np.zeros((nc, n)), n_sub, np.zeros(n), np.zeros(n))
    scenario_outer(*outer)
    scenario_inner(*inner)
    same = bool(np.array_equal(outer[0], inner[0].T) and np.array_equal(outer[4], inner[4].T))
    ns = {}
    for name, fn, args in (("scenario_outer", scenario_outer, outer), ("scenario_inner", scenario_inner, inner)):
        # the sweep stays valid however long it runs: no state to restore between repeats
        best = best_thread_s(lambda: fn(*args), lambda: None, repeats)
        ns[name] = best / (n * n_sub * (nc + 1)) * 1e9
    best_ns = min(ns.values())
    return {"scenario_outer_ns": round(ns["scenario_outer"], 2), "scenario_inner_ns": round(ns["scenario_inner"], 2),
            "inner_speedup": round(ns["scenario_outer"] / ns["scenario_inner"], 2), "same_bits": same,
            # an upper bound for any kernel doing at least this sweep: one thread, n_sub steps a cycle
            "bound_scenario_cycles_per_s_per_thread": round(1e9 / (best_ns * n_sub * (nc + 1)))}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=26, help="cells (the paper's motorway has 26 at 0.5 km)")
    ap.add_argument("--substeps", type=int, default=5, help="internal steps per call")
    ap.add_argument("--plant", action="store_true", help="also the sweep at the plant's operating points and the CTM "
                    "kernel alone (paper network; needs --cells 26 --substeps 5, the defaults)")
    args = ap.parse_args()
    if args.plant and (args.cells, args.substeps) != (paper_network().n_cells, SimConfig().substeps):
        ap.error(f"--plant times the paper network: --cells {paper_network().n_cells} --substeps {SimConfig().substeps}")
    out = {}
    for n in (64, 256, 1024):
        out[f"batch_{n}"] = row = measure(n, args.cells, args.substeps)
        if args.plant:
            bound = row["bound_scenario_cycles_per_s_per_thread"]
            for name, rate in (("plant_table_sweep", plant_table_sweep_cycles_per_s(n)), ("ctm_kernel", kernel_cycles_per_s(n))):
                row[f"{name}_scenario_cycles_per_s_per_thread"] = round(rate)
                row[f"{name}_ratio_to_bound"] = round(rate / bound, 3)
    print(json.dumps(out, indent=2))
