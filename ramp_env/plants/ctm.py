"""The Godunov (cell-transmission) plant: LWR discretised on the network's cells (``plant="ctm"``).

Per cell c (length L_c km, density rho_c veh/km): rho_c <- rho_c + dt/L_c (q_in,c - q_out,c),
the paper's rho' = (Q_in - Q_out)/L. The flux across an interface is min(demand of the upstream
cell, supply of the downstream cell), demand/supply being the running maxima of the tabulated
Q(To) from the left/right: the Godunov flux for any (data-derived) flux function.

* **Merges.** An on-ramp at interface i shares the downstream supply S with the mainline demand
  D by Daganzo's (1995) priority rule: r = mid(R, S - D, p S), main = S - r when D + R > S; p is
  the ramp's priority share (``CtmParams.ramp_priority``, default lanes_ramp / (lanes_ramp +
  lanes_mainline)) or demand-proportional, p = R / (D + R) (``merge="proportional"``).
* **Ramps.** Queue N(k+1) = N(k) + dt (d - r); the ramp offers R = min(d + N/dt, s_sat g/C), g the
  green time in a cycle C; the signal is modelled by its cycle-average rate. Dark signals
  (``SimConfig(metering=False)``) and the queue override (N >= threshold: full-cycle green) give g = C.
* **Origin.** Mainline demand waits in an origin queue when cell 0 cannot take it.
* **Breakdown and capacity drop** (``CtmParams.breakdown``). A *bottleneck* is a cell entered by
  an on-ramp merge (unless the ramp enters on an added lane, as R3 does onto 4-lane S7) or with
  fewer lanes in use than the cell upstream (a lane drop). ``"stochastic"`` (default): each bottleneck has a breakdown flow per day, drawn
  as a fraction of its capacity from a Weibull distribution (Brilon, Geistefeldt & Regler 2005:
  freeway capacity from 5-minute counts is Weibull with a nearly constant shape, 9-15;
  ``breakdown_shape`` = 12, ``breakdown_scale`` = 1 x capacity, so the median is 0.97 x capacity).
  The bottleneck breaks down when its inflow averaged over the last ``breakdown_window_s``
  (8 cycles, 5 min 20 s) reaches that flow; a draw above capacity means it breaks once it has
  carried its capacity for a whole window. The day's breakdown flow is the draw truncated from
  below at ``breakdown_floor`` (0.8 x capacity): a draw below the floor counts as the floor (no
  redraw, so every other draw is unchanged). The Weibull is a fit of breakdowns observed at heavy
  flows (Brilon et al. estimate it by the product-limit method from observed pre-breakdown
  flows); its far lower tail (1.4 % of draws below 0.7 x capacity at shape 12) would break a
  bottleneck in light, uncongested traffic, which field data do not show. Capacity distributions
  with a lower bound have been fitted in the field (Polus & Pollatschek 2002: a shifted gamma).
  The floor's value is a stated assumption (the lowest 6.6 % of draws at shape 12), not a
  measured bound. Once broken, its discharge (the cell's outflow) is
  capped at (1 - eps) x capacity, a stable property of the bottleneck whatever the day's
  breakdown flow (Cassidy & Bertini 1999: queue discharge rates nearly constant, ~10 % below
  the highest pre-queue flows; ``capacity_drop`` eps = 0.1; HCM: 2-20 %, default 7 %; Hall &
  Agyemang-Duah 1991 ~6 %), so the merge area fills and its queue grows upstream; it recovers only when its occupancy is
  back below critical and its window inflow below the breakdown flow (hysteresis, as in
  Srivastava & Geroliminis 2013 and Cao, Nilsson & Coogan 2021), even if its lane drop has
  ended meanwhile (the queue of a cleared incident discharges at the dropped rate until it has
  dissolved). Demand exceeding supply alone never triggers the drop. ``"deterministic"`` (ramp-env 0.1): the supply of a cell at the head
  of a queue (cell i-1 above critical, cell i not), and of a merge cell whose mainline + ramp
  demand exceed its supply, falls by eps at once (Kontorinaki et al. 2017 review such forms).
* **Variable speed limits.** In a cell under a gantry drivers keep to v = (1 + alpha) x the shown limit
  (the kernel's input ``speed_limit``; alpha the non-compliance factor of Hegyi et al. 2005), so the
  cell's diagram becomes Q_v(rho) = rho min(V(rho), v): its free-flow branch is capped by the line
  v rho up to where that line meets the congested branch, the CTM form of a speed-limited cell of
  Hadiuzzaman & Qiu (2013, Can. J. Civ. Eng. 40(1)) and of the discrete first-order VSL model of
  Han et al. (2017, Transp. Res. C 77). Its Godunov demand and supply, from the running maxima, are
  D_v = min(D(rho), v rho, C_v) and S_v = min(S(rho), C_v), C_v = max over rho of min(v rho,
  S(rho)) (the crossing of the line with the congested branch; the capacity itself when v is above
  the speed at capacity): a limit below the speed at capacity lowers the cell's capacity, a limit
  below the free-flow speed lowers its sending flow in free flow. The limit is set per cycle.
* **Off-ramps.** A split beta at an interface: the upstream cell sends min(D, S/(1-beta)), beta of
  it leaves the network.

Summation convention: the TTS, TTD and detector averages of a cycle use the state at the start
of each internal step (a left Riemann sum, k = 0 .. K-1 over the episode).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ramp_env.road.diagrams import GRID_STEP_PCT
from ramp_env.road.network import Network
from ramp_env.options import check_options, documented, option
from ramp_env.plants.base import SIGNAL_CONSTS, Plant, check_range
from ramp_env.plants.cycle import begin_cycle, end_cycle, past_horizon, queue_step, queue_tts, work_buffers
from ramp_env.units import SECONDS_PER_HOUR, VEHICLE_LENGTH_KM

MERGE_RULES = ("priority", "proportional")
BREAKDOWN_MODELS = ("stochastic", "deterministic")

#: The CTM kernel's static arrays: cell lengths (km); per diagram and grid interval the demand/supply
#: table [D_i, D_(i+1) - D_i, S_i, S_(i+1) - S_i] (veh/h/lane); per cell its critical occupancy (grid
#: steps) and capacity (veh/h/lane); per segment its free-flow speed (km/h); per interface its
#: on-ramp (or -1) and off-ramp split; each cell's segment and detector weight; per ramp its
#: saturation flow (veh/h), merge priority (-1: demand-proportional), override threshold and storage (veh);
#: the interfaces (ascending) where more than min(D, S) may pass, which the kernel's general code handles.
CtmStatic = namedtuple("CtmStatic", ("length", "table", "critical_cell", "capacity_lane", "segment_free_speed", "ramp_at",
                                     "split", "cell_segment", "detector_weights", "saturation_vehph", "ramp_priority",
                                     "override_veh", "storage_veh", "special_interfaces"))
#: The CTM kernel's numbers: the signal's, eps, the stochastic model or not, the breakdown floor
#: (fraction of capacity), 1 / grid step (1/%), occupancy % per veh/km and lane.
CtmConsts = namedtuple("CtmConsts", (*SIGNAL_CONSTS, "capacity_drop", "stochastic", "breakdown_floor", "inv_grid_step",
                                     "occ_per_rho"))


@njit(cache=True, nogil=True, error_model="numpy")
def ctm_block(args, lo, hi):  # pragma: no cover - compiled by numba
    """Advance scenarios ``lo`` .. ``hi - 1`` (where active) by one signal cycle (see the module
    docstring); writes ``outs``, adds to ``kpi``; False (and nothing changed) if one of them is past its
    horizon. One call a block of scenarios, so that the arguments are unpacked once per block."""
    a = args.items
    st, c, active = a.static, a.consts, a.active
    rho, queue, origin_queue, k = a.state.rho, a.state.queue, a.state.origin_queue, a.state.k
    broken, inflow_hist = a.state.broken, a.state.inflow_hist
    demand_days, lanes_sched, bd_frac = a.inputs.demand_days, a.inputs.lanes_schedules, a.inputs.breakdown_fraction
    vlim = a.inputs.speed_limit
    length, table, crit_cell, cap_lane, ramp_at = st.length, st.table, st.critical_cell, st.capacity_lane, st.ramp_at
    split, ramp_p, cell_seg, special = st.split, st.ramp_priority, st.cell_segment, st.special_interfaces
    cycle_s, n_sub, eps, stochastic, floor = c.cycle_s, c.n_sub, c.capacity_drop, c.stochastic, c.breakdown_floor
    inv_step, occ_per_rho = c.inv_grid_step, c.occ_per_rho
    window_in, cell_occ = a.outs.window_inflow_vehph, a.outs.cell_occupancy_pct
    kpi_breakdowns, kpi_broken = a.kpi.breakdowns, a.kpi.broken_s
    n_cells = rho.shape[1]
    n_ramps = queue.shape[1]
    n_intervals = table.shape[1]
    n_window = inflow_hist.shape[2]
    dt_s = cycle_s / n_sub
    dt_h = dt_s / SECONDS_PER_HOUR
    inv_dt_h = 1.0 / dt_h
    big = 1e30  # "no supply limit" at the network exit
    x_max = n_intervals - 1e-9
    if past_horizon(a, lo, hi):
        return False
    ramp_w, cell_w, dens = work_buffers(2, n_ramps, 13, n_cells, a.outs.occupancy_pct.shape[1])
    rate, acc_r = ramp_w[0], ramp_w[1]
    occ_fac, x_fac, len_fac, acc_rho, acc_q, acc_in, cap_out, lanes, cap_v, dem, sup, inflow, outflow = (
        cell_w[0], cell_w[1], cell_w[2], cell_w[3], cell_w[4], cell_w[5], cell_w[6], cell_w[7], cell_w[8], cell_w[9],
        cell_w[10], cell_w[11], cell_w[12])
    rho_per_x = 1.0 / (inv_step * occ_per_rho)  # veh/km/lane per occupancy grid step
    for c in range(n_cells):
        len_fac[c] = dt_h / length[c]
    for s in range(lo, hi):
        if not active[s]:
            continue
        kc = k[s]
        begin_cycle(s, a, rate, acc_r)
        limited = False  # a speed limit in a cell of this scenario
        for c in range(n_cells):
            lanes[c] = lanes_sched[s, kc, c]
            occ_fac[c] = occ_per_rho / lanes[c]
            x_fac[c] = occ_fac[c] * inv_step  # density -> occupancy in grid steps
            acc_rho[c] = 0.0
            acc_q[c] = 0.0
            acc_in[c] = 0.0
            # a broken bottleneck discharges at most (1 - eps) of its capacity
            cap_out[c] = (1.0 - eps) * lanes[c] * cap_lane[c] if stochastic and broken[s, c] else big
            cap_v[c] = big
            if vlim[s, c] < big:
                cap_v[c] = lanes[c] * limited_capacity(table, cell_seg[c], vlim[s, c] * rho_per_x)
                limited = True
        rho_s, queue_s, vlim_s, demand_s = rho[s], queue[s], vlim[s], demand_days[s, kc]
        tts_origin = 0.0
        exited = 0.0
        excess_s = 0.0
        for _ in range(n_sub):
            tts_origin += queue_tts(s, a, dt_h)
            # Godunov is explicit: every cell's demand and supply from the state at the step's start, the flows
            # across the interfaces i = 0 (origin -> cell 0) .. n_cells (last cell -> exit), then the update
            for i in range(n_cells):
                rc = rho_s[i]
                x = rc * x_fac[i]  # occupancy in grid steps
                if x > x_max:
                    x = x_max
                j = int(x)
                f = x - j
                row = cell_seg[i]  # diagrams are per segment
                ln = lanes[i]
                dem_i = ln * (table[row, j, 0] + f * table[row, j, 1])
                sup_i = ln * (table[row, j, 2] + f * table[row, j, 3])
                if limited and cap_v[i] < big:  # a speed limit: D_v = min(D, v rho, C_v), S_v = min(S, C_v)
                    dem_i = min(dem_i, vlim_s[i] * rc, cap_v[i])
                    sup_i = min(sup_i, cap_v[i])
                if dem_i > cap_out[i]:
                    dem_i = cap_out[i]
                dem[i] = dem_i
                sup[i] = sup_i
            for i in range(1, n_cells):  # an interface with no ramp and no split passes min(D, S)
                outflow[i - 1] = min(dem[i - 1], sup[i])
                inflow[i] = outflow[i - 1] + 0.0  # as the general case's fm + fr: the same bits
            cong_prev = False
            overloaded = False  # was the merge into cell i-1 overloaded? (deterministic model)
            for i in special:  # ascending: the origin, the ramps, the splits, the exit (every one, deterministic)
                if i < n_cells:
                    sup_i = sup[i]
                    if not stochastic:  # cell i-1 at the head of a queue or an overloaded merge into it
                        cong_i = rho_s[i] * x_fac[i] > crit_cell[i]
                        if eps > 0.0 and i > 0 and (cong_prev or overloaded) and not cong_i:
                            sup_i *= 1.0 - eps
                        cong_prev = cong_i
                else:
                    sup_i = big
                up = demand_s[0] + origin_queue[s] * inv_dt_h if i == 0 else dem[i - 1]
                b = split[i]
                cont = up * (1.0 - b) if b > 0.0 else up
                r = ramp_at[i]
                fr = 0.0
                overloaded = False
                if r >= 0:
                    d_r = demand_s[1 + r]
                    rd = min(d_r + queue_s[r] * inv_dt_h, rate[r])
                    if cont + rd <= sup_i:
                        fm = cont
                        fr = rd
                    else:
                        overloaded = True
                        p = ramp_p[r]
                        if p < 0.0:
                            p = rd / (cont + rd)
                        fr = max(min(rd, sup_i - cont), min(max(rd, sup_i - cont), p * sup_i))  # mid(rd, sup-cont, p sup)
                        fm = sup_i - fr
                    q_r = queue_s[r] + dt_h * (d_r - fr)
                    queue_s[r] = 0.0 if q_r < 0.0 else q_r
                    acc_r[r] += fr
                else:
                    fm = min(cont, sup_i)
                if i == 0:
                    q_o = origin_queue[s] + dt_h * (demand_s[0] - fm)
                    origin_queue[s] = 0.0 if q_o < 0.0 else q_o
                else:
                    out = fm
                    if b > 0.0:
                        out = fm / (1.0 - b)
                        exited += dt_h * (out - fm)
                    outflow[i - 1] = out
                if i == n_cells:
                    exited += dt_h * fm
                else:
                    inflow[i] = fm + fr
            for i in range(n_cells):
                rc = rho_s[i]
                acc_rho[i] += rc
                rho_s[i] = rc + len_fac[i] * (inflow[i] - outflow[i])
                acc_q[i] += inflow[i] + outflow[i]
                acc_in[i] += inflow[i]
            excess_s += queue_step(s, a, dt_s)
        end_cycle(s, a, kc, exited, excess_s, tts_origin, acc_r, acc_rho, acc_q, occ_fac, dens)
        # breakdown state of bottleneck cells: the inflow over the last n_window cycles
        pos = kc % n_window
        for c in range(n_cells):
            inflow_hist[s, c, pos] = acc_in[c] / n_sub
            w_in = 0.0
            for h in range(n_window):
                w_in += inflow_hist[s, c, h]
            w_in /= n_window
            window_in[s, c] = w_in
            lanes_up = lanes[c - 1] if c > 0 else lanes[c]
            bottleneck = (ramp_at[c] >= 0 and lanes[c] <= lanes_up) or lanes[c] < lanes_up  # a merge (not onto an added lane) or a lane drop
            if not (stochastic and (bottleneck or broken[s, c])):  # a broken cell stays so until it recovers
                broken[s, c] = False
                continue
            threshold = min(max(bd_frac[s, c], floor), 1.0 - 1e-9) * lanes[c] * cap_lane[c]
            if not broken[s, c]:
                if w_in >= threshold:
                    broken[s, c] = True
                    kpi_breakdowns[s] += 1
            elif w_in < threshold and cell_occ[s, c] * inv_step < crit_cell[c]:
                broken[s, c] = False
            if broken[s, c]:
                kpi_broken[s] += cycle_s
        k[s] += 1
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def limited_capacity(table, row, v_per_step):  # pragma: no cover - compiled by numba
    """C_v (veh/h/lane) of diagram ``row`` of the demand/supply ``table`` under a speed of
    ``v_per_step`` (veh/h/lane per occupancy grid step: v x density per step): where the line
    v rho meets the supply S (non-increasing), max over rho of min(v rho, S(rho))."""
    n = table.shape[1]
    for j in range(n):
        s0, ds = table[row, j, 2], table[row, j, 3]
        if v_per_step * (j + 1) >= s0 + ds:
            f = (s0 - v_per_step * j) / (v_per_step - ds)
            f = min(max(f, 0.0), 1.0)
            return v_per_step * (j + f)
    return table[row, n - 1, 2] + table[row, n - 1, 3]


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def ctm_parallel(args, n_chunks):  # pragma: no cover - compiled by numba
    """:func:`ctm_block` over ``n_chunks`` blocks of scenarios on numba's threads (same bits as one block)."""
    n = args.items.active.shape[0]
    if past_horizon(args.items, 0, n):
        return False
    for ch in prange(n_chunks):
        ctm_block(args, ch * n // n_chunks, (ch + 1) * n // n_chunks)
    return True


#: What the Weibull's shape and scale share: the floor must not lie above the median they give.
_MEDIAN_AT_FLOOR = ("the median breakdown flow at or above `breakdown_floor` (by default 0.8 × capacity: "
                    "shape ≥ 1.65 at scale 1, scale ≥ 0.825 at shape 12)")


@documented
@dataclass(frozen=True)
class CtmParams:
    """The CTM plant's parameters: the breakdown model of the module docstring and the merge rule."""

    capacity_drop: float = option(0.1, doc="by how much a broken bottleneck's discharge falls (eps)",
                                  unit="fraction of capacity", low=0.0, high=1.0, high_open=True)
    breakdown: str = option("stochastic", choices=BREAKDOWN_MODELS,
                            doc="Weibull breakdown flows with hysteresis, or ramp-env 0.1's drop as soon as a merge "
                            "is overloaded")
    breakdown_shape: float = option(12.0, doc="shape of the Weibull of breakdown flows (Brilon et al. 2005: 9–15)",
                                    low=1.0, high=100.0, allowed=_MEDIAN_AT_FLOOR)
    breakdown_scale: float = option(1.0, doc="scale of the Weibull of breakdown flows", unit="fraction of capacity",
                                    low=0.5, high=1.5, allowed=_MEDIAN_AT_FLOOR)
    breakdown_floor: float = option(0.8, doc="the lowest breakdown flow of a day (a draw below counts as it)",
                                    unit="fraction of capacity", allowed="in [0, the median breakdown flow]")
    breakdown_window_s: float = option(320.0, doc="the window over which a bottleneck's inflow is averaged", unit="s",
                                       allowed="whole signal cycles, up to 1 h")
    merge: str = option("priority", choices=MERGE_RULES,
                        doc="the merge rule: Daganzo's priority share, or demand-proportional")
    ramp_priority: float | None = option(None, low=0.0, high=1.0, optional=True,
                                         doc="the ramp's priority share at a congested merge (None: lanes-proportional)")

    def __post_init__(self) -> None:
        check_options(self)
        check_range("breakdown_floor", self.breakdown_floor, 0.0, self.median_breakdown_fraction)

    def check(self, cycle_s: float) -> None:
        """The breakdown window must be whole cycles of ``cycle_s`` s, up to an hour."""
        check_range("breakdown_window_s", self.breakdown_window_s, cycle_s, SECONDS_PER_HOUR)
        w = self.breakdown_window_s / cycle_s
        if abs(w - round(w)) > 1e-9:
            raise ValueError(f"breakdown_window_s must be whole cycles of {cycle_s} s, got {self.breakdown_window_s}")

    def window_cycles(self, cycle_s: float) -> int:
        """Cycles in the breakdown window."""
        return int(round(self.breakdown_window_s / cycle_s))

    @property
    def median_breakdown_fraction(self) -> float:
        """Median breakdown flow as a fraction of capacity: scale x ln(2)^(1/shape)."""
        return self.breakdown_scale * math.log(2.0) ** (1.0 / self.breakdown_shape)

    def breakdown_fractions(self, rng: np.random.Generator | None, n: int) -> np.ndarray:
        """``n`` breakdown flows as fractions of capacity: Weibull draws from ``rng``, or the median (None).
        The kernel applies ``breakdown_floor`` to them (these are the raw draws)."""
        if rng is None:
            return np.full(n, self.median_breakdown_fraction)
        return self.breakdown_scale * rng.weibull(self.breakdown_shape, n)


class CtmPlant(Plant):
    """The Godunov plant (module docstring)."""

    name = "ctm"
    Params = CtmParams
    kernels = (ctm_block, ctm_parallel)

    def __init__(self, network: Network, config) -> None:
        super().__init__(network, config)
        self.window_cycles = self.params.window_cycles(config.signal.cycle_s)

    @classmethod
    def check(cls, config) -> None:
        config.params.check(config.signal.cycle_s)

    def static(self) -> tuple:
        net, p = self.network, self.params
        diagrams = net.diagrams
        seg_lanes = np.array([s.lanes for s in net.segments], float)
        ramp_p = net.ramp_lanes / (net.ramp_lanes + seg_lanes[net.ramp_segment_index])
        if p.ramp_priority is not None:
            ramp_p[:] = p.ramp_priority
        if p.merge == "proportional":
            ramp_p[:] = -1.0
        dem = np.stack([d.demand_vehph_per_lane for d in diagrams])
        sup = np.stack([d.supply_vehph_per_lane for d in diagrams])
        # per diagram and grid interval: [D_i, D_(i+1) - D_i, S_i, S_(i+1) - S_i], one cache line a lookup
        table = np.ascontiguousarray(np.stack([dem[:, :-1], np.diff(dem), sup[:, :-1], np.diff(sup)], axis=-1))
        crit = np.array([d.critical_occupancy_pct for d in diagrams]) / GRID_STEP_PCT
        cap = np.array([d.capacity_vehph_per_lane for d in diagrams])
        # the interfaces where more than min(D, S) passes: the origin, ramps, splits, the exit (all, deterministic)
        plain = (net.ramp_interface < 0) & (net.offramp_split <= 0.0) & (p.breakdown == "stochastic")
        plain[[0, -1]] = False
        special = np.flatnonzero(~plain).astype(np.int64)
        return CtmStatic(net.cell_length_km_array.astype(float), table, crit[net.cell_segment], cap[net.cell_segment],
                         np.array([d.free_speed_kmh for d in diagrams]), net.ramp_interface, net.offramp_split,
                         net.cell_segment.astype(np.int64), net.detector_weights, self.saturation_vehph, ramp_p,
                         self.override_veh, self.storage_veh, special)

    def constants(self, signal: tuple) -> tuple:
        p = self.params
        return CtmConsts(*signal, float(p.capacity_drop), p.breakdown == "stochastic", float(p.breakdown_floor),
                         1.0 / GRID_STEP_PCT, 100.0 * VEHICLE_LENGTH_KM)

    def breakdown_fractions(self, rng: np.random.Generator | None, n: int) -> np.ndarray:
        return self.params.breakdown_fractions(rng, n)
