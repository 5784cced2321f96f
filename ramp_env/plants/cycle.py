"""What every plant kernel does around its physics in one signal cycle, compiled by numba.

The ramp signals (green clipping, dark signals, the queue override), the per-step queue
bookkeeping (TTS of the queues, maxima, storage excess) and the end of the cycle (ramp outputs,
the conservation counters, TTS/TTD, detector aggregation, the KPI sums). The CTM kernel
(:mod:`ramp_env.plants.ctm`) and the METANET kernel (:mod:`ramp_env.plants.metanet`) call these, so the
two plants report the same quantities the same way. ``a`` is the kernel's argument
(:class:`ramp_env.plants.base.KernelArgs`), read by field name: every plant's ``static`` has the
shared fields ``length``, ``cell_segment``, ``detector_weights``, ``segment_free_speed``,
``saturation_vehph``, ``override_veh`` and ``storage_veh``, its ``consts`` the signal's
(:data:`ramp_env.plants.base.SIGNAL_CONSTS`). The helpers are inlined into the kernels
(``inline="always"``), so that passing the argument costs nothing per call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ramp_env.units import SECONDS_PER_HOUR


@njit(cache=True, nogil=True, inline="always")
def work_buffers(ramp_rows, n_ramps, cell_rows, n_cells, n_seg):  # pragma: no cover - compiled by numba
    """Uninitialised work buffers of one kernel call: (``ramp_rows``, ramps), (``cell_rows``, cells) and
    one per segment, carved from one allocation (each allocation costs as much as a small batch's physics)."""
    w = np.empty(ramp_rows * n_ramps + cell_rows * n_cells + n_seg)
    a = ramp_rows * n_ramps
    b = a + cell_rows * n_cells
    return w[:a].reshape(ramp_rows, n_ramps), w[a:b].reshape(cell_rows, n_cells), w[b:]


@njit(cache=True, nogil=True, inline="always")
def past_horizon(a, lo, hi):  # pragma: no cover - compiled by numba
    """True if an active scenario in ``lo`` .. ``hi - 1`` is at the end of its horizon."""
    k, active, n_cycles = a.state.k, a.active, a.inputs.demand_days.shape[1]
    for s in range(lo, hi):
        if active[s] and k[s] >= n_cycles:
            return True
    return False


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def begin_cycle(s, a, rate, acc_r):  # pragma: no cover
    """Signal of each ramp for the cycle: applied green (s), override flag, offered rate ``rate`` (veh/h)."""
    queue, green, c, st, o = a.state.queue, a.inputs.green, a.consts, a.static, a.outs
    cycle_s = c.cycle_s
    for r in range(queue.shape[1]):
        acc_r[r] = 0.0
        g = cycle_s
        ov = False
        if c.metering and green[s, r] < cycle_s:  # a green of a whole cycle: the signal is dark
            g = min(max(green[s, r], c.green_min_s), c.green_max_s)
            if queue[s, r] >= st.override_veh[r]:
                ov = True
                g = cycle_s
        o.green_s[s, r] = g
        o.override[s, r] = ov
        rate[r] = st.saturation_vehph[r] * g / cycle_s
        o.queue_max_veh[s, r] = queue[s, r]
        o.above_storage_s[s, r] = 0.0
        o.tts_vehh[s, 2 + r] = 0.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def queue_tts(s, a, dt_h) -> float:  # pragma: no cover
    """At the start of an internal step of ``dt_h`` hours: adds the ramp queues' veh h to the cycle's TTS;
    returns the origin queue's."""
    queue, tts = a.state.queue, a.outs.tts_vehh
    for r in range(queue.shape[1]):
        tts[s, 2 + r] += dt_h * queue[s, r]
    return dt_h * a.state.origin_queue[s]


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def queue_step(s, a, dt_s) -> float:  # pragma: no cover
    """After an internal step of ``dt_s`` s: queue maxima and time above storage; returns the step's veh h
    above storage."""
    queue, storage, queue_max, above_s = a.state.queue, a.static.storage_veh, a.outs.queue_max_veh, a.outs.above_storage_s
    dt_h = dt_s / SECONDS_PER_HOUR
    excess = 0.0
    for r in range(queue.shape[1]):
        if queue[s, r] > queue_max[s, r]:
            queue_max[s, r] = queue[s, r]
        if queue[s, r] > storage[r]:
            above_s[s, r] += dt_s
            excess += dt_h * (queue[s, r] - storage[r])
    return excess


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def end_cycle(s, a, kc, exited, excess_s, tts_origin, acc_r, acc_rho, acc_q, occ_fac, dens):  # pragma: no cover
    """Ramp and detector outputs, TTS/TTD of the cycle, counters and KPI sums of scenario ``s`` in cycle
    ``kc`` (the state at the start of each internal step: ``acc_r`` sums ramp flows, ``acc_rho``
    densities, ``acc_q`` inflow + outflow of each cell; ``occ_fac``: occupancy per density of each
    cell; ``dens``: a buffer per segment)."""
    o, kpi, st, c = a.outs, a.kpi, a.static, a.consts
    demand_days, queue, origin_queue, counters = a.inputs.demand_days, a.state.queue, a.state.origin_queue, a.state.counters
    length, cell_seg, det_w, vfree = st.length, st.cell_segment, st.detector_weights, st.segment_free_speed
    n_sub, cycle_s = c.n_sub, c.cycle_s
    occupancy, flow, speed, cell_occ, tts = o.occupancy_pct, o.flow_vehph, o.speed_kmh, o.cell_occupancy_pct, o.tts_vehh
    n_ramps, n_cells, n_seg = queue.shape[1], acc_rho.shape[0], occupancy.shape[1]
    dt_h = cycle_s / n_sub / SECONDS_PER_HOUR
    arrivals = demand_days[s, kc, 0]
    o.origin_queue_veh[s] = origin_queue[s]
    o.excess_vehh[s] = excess_s
    kpi.excess_vehh[s] += excess_s
    for r in range(n_ramps):
        arrivals += demand_days[s, kc, 1 + r]
        o.ramp_flow_vehph[s, r] = acc_r[r] / n_sub
        o.ramp_demand_vehph[s, r] = demand_days[s, kc, 1 + r]
        o.queue_veh[s, r] = queue[s, r]
        kpi.tts_ramps_vehh[s, r] += tts[s, 2 + r]
        kpi.queue_max_veh[s, r] = max(kpi.queue_max_veh[s, r], o.queue_max_veh[s, r])
        kpi.queue_sum_veh[s, r] += queue[s, r]
        kpi.above_storage_s[s, r] += o.above_storage_s[s, r]
    counters[s, 0] += cycle_s / SECONDS_PER_HOUR * arrivals
    counters[s, 1] += exited
    tts_main = 0.0
    ttd_s = 0.0
    for g in range(n_seg):
        dens[g] = 0.0
        occupancy[s, g] = 0.0
        flow[s, g] = 0.0
    for j in range(n_cells):
        tts_main += dt_h * length[j] * acc_rho[j]
        ttd_s += 0.5 * dt_h * length[j] * acc_q[j]
        mean_rho = acc_rho[j] / n_sub
        cell_occ[s, j] = mean_rho * occ_fac[j]
        g = cell_seg[j]
        occupancy[s, g] += det_w[j] * cell_occ[s, j]
        flow[s, g] += det_w[j] * 0.5 * acc_q[j] / n_sub
        dens[g] += det_w[j] * mean_rho
    tts[s, 0] = tts_main
    tts[s, 1] = tts_origin
    o.ttd_vehkm[s] = ttd_s
    total = tts_main + tts_origin
    for r in range(n_ramps):
        total += tts[s, 2 + r]
    o.tts_total_vehh[s] = total
    kpi.tts_mainline_vehh[s] += tts_main
    kpi.tts_origin_vehh[s] += tts_origin
    kpi.ttd_vehkm[s] += ttd_s
    kpi.cycles[s] += 1
    for g in range(n_seg):
        speed[s, g] = flow[s, g] / dens[g] if dens[g] > 1e-6 else vfree[g]
