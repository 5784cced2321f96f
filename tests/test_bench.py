"""The benchmarks' bare sweep (the bound `bench_env` and `bench_layout` set the kernel against) is a valid
Godunov scheme on its synthetic road: densities stay inside the table's range however long it runs, so every
lookup reads the table (a random table that is no flux emptied cells below zero, read outside itself and
crashed the benchmark now and then); its two layouts give the same bits; the in-process kernel A/B compiles
a revision's kernel and the tree's to the same state."""

from __future__ import annotations

import numpy as np
import pytest

from agents.bench import godunov_sweep, synthetic_sweep_case
from conftest import load_script

JAM = 1001.0 / 5.0  # veh/km: the table's last grid point over its 5 grid points per veh/km


def test_the_synthetic_table_is_a_triangular_flux_of_running_maxima():
    table, _, _, _ = synthetic_sweep_case(4, 26)
    dem = np.append(table[:, 0], table[-1, 0] + table[-1, 1])
    sup = np.append(table[:, 2], table[-1, 2] + table[-1, 3])
    assert dem[0] == 0.0 and sup[-1] == 0.0  # no flow out of an empty cell, none into a jammed one
    assert np.all(np.diff(dem) >= 0.0) and np.all(np.diff(sup) <= 0.0)
    assert dem.max() == sup.max() == 2000.0  # veh/h/lane


def test_the_bare_sweep_keeps_densities_inside_its_table_for_a_thousand_steps():
    table, rho0, x_fac, len_fac = synthetic_sweep_case(256, 26)
    rho, acc = rho0.copy(), np.zeros_like(rho0)
    for _ in range(200):  # 5 internal steps a call: 1000 steps, far more than a benchmark's 16 calls
        godunov_sweep(rho, table, x_fac, len_fac, acc, 5)
        assert np.all(np.isfinite(rho)) and rho.min() >= 0.0 and rho.max() <= JAM


def test_bench_layout_times_the_same_bits_in_both_layouts():
    row = load_script("bench_layout", "benchmarks").measure(64, 26, 5, repeats=2)
    assert row["same_bits"] is True
    assert row["bound_scenario_cycles_per_s_per_thread"] > 0


@pytest.mark.slow
def test_the_kernel_ab_compiles_a_revision_and_the_tree_to_the_same_state():
    ab = load_script("bench_kernel_ab", "benchmarks")
    out = ab.compare("HEAD", n=4, rounds=2)
    assert out["same_state"] and out["working_tree_over_rev_best"] > 0.0
    with pytest.raises(ValueError, match="git show no-such-rev"):
        ab.revision_file("no-such-rev", ab.CTM)
