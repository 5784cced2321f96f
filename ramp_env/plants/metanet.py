"""METANET, the second-order macroscopic plant (``SimConfig(plant="metanet")``, env option ``plant``).

Messmer & Papageorgiou (1990), in the formulation of Kotsialos et al. (2002) and Hegyi et al.
(2005), as sym-metanet implements it (its equation numbers: Hegyi 2004, Ch. 3). Every cell of
the network is a METANET segment (length L km, lanes λ); densities ρ are per lane inside the
equations (the simulator's state keeps veh/km over all lanes, as the CTM plant does), T is the
internal step:

* flow q_i = λ_i ρ_i v_i (Eq. 3.1); density ρ_i(k+1) = ρ_i + T/(L_i λ_i) (q_up,i - q_i) (Eq. 3.2),
  q_up the upstream cell's flow (less an off-ramp's share) plus the on-ramp flow merging there;
* speed (Eqs. 3.3, 3.7, 3.8): v_i(k+1) = v_i + T/τ (V(ρ_i) - v_i) + T/L_i v_i (v_(i-1) - v_i)
  - ν T / (τ L_i) (ρ_(i+1) - ρ_i) / (ρ_i + κ) - δ T r_i v_i / (L_i λ_i (ρ_i + κ)) [an on-ramp
  merging into the cell] - φ T Δλ ρ_i v_i^2 / (L_i λ_i ρ_crit) [the last cell before a lane
  drop of Δλ lanes], kept >= 0; V(ρ) = v_free exp(-(1/a) (ρ/ρ_crit)^a) (Eq. 3.4);
* variable speed limits (Hegyi, De Schutter & Hellendoorn 2005, Eq. 2; Hegyi 2004, Section 3.3.1):
  in a cell under a gantry the desired speed is min(V(ρ_i), (1 + α) v_limit,i), α the non-compliance
  factor (the kernel's input ``speed_limit`` holds (1 + α) v_limit, +inf elsewhere), as sym-metanet's
  ``LinkWithVsl`` writes it; nothing else changes (the origin's flow limit keeps v_free);
* the first cell's upstream speed is its own; past the last cell the density is min(ρ_N, ρ_crit)
  (a destination free of congestion);
* mainline origin (Hegyi's mainstream origin): q_o = min(d_o + w_o/T, q_lim), q_lim the flow the
  first cell's speed admits (its capacity when it flows faster than at critical density);
* metered on-ramp (sym-metanet's ``flow_eq_type="in"``): r = min(d + w/T, C min(g/cycle,
  (ρ_max - ρ_i)/(ρ_max - ρ_crit))), C the saturation flow, g the green (a whole cycle when dark).

Queues, the override, storage, KPIs and detector outputs are the CTM plant's (:mod:`ramp_env.plants.cycle`);
there is no stochastic breakdown (METANET's speed dynamics make its own capacity drop).

**The fundamental diagram** (:class:`ramp_env.road.diagrams.MetanetSegment`), per segment: ``v_free`` and the capacity from the segment's
data-derived diagram (its free-flow speed and capacity), the exponent a = ``FIT_EXPONENT`` = 3, and
ρ_crit = capacity / (v_free exp(-1/a)), so V keeps the diagram's free-flow speed and capacity; or
given explicitly per segment in the network TOML (``metanet = {v_free_kmh, critical_density_vehpkmpl,
a}``, as the ``hegyi2005`` network does with Hegyi's own values). The fit is to the plant card's field
targets (:mod:`agents.card`, no-metering validation days 100-119 of ``nominal``), not to one point of
the diagram. ramp-env 0.2 took a from the diagram's speed at capacity (a = 5.0-6.3, ρ_crit 22
veh/km/lane): that matches the point but makes every congested equilibrium unstable (the congested
branch is steeper than the fastest backward signal METANET carries), so a breakdown at the S4 merge
collapsed into a jam that left the merge: on the card, discharge 0.62 x capacity, the queue held at
the merge 11 % of its time, no coherent backward wave, the origin queue 26 % of TTS. With a = 3
(ρ_crit 26-27 veh/km/lane): discharge 0.93 x capacity (HCM: drop 2-20 %), the queue held at the merge
96 % of its time (it sheds stop-and-go waves upstream), backward wave 20 km/h (~15-20 km/h), speed at
capacity exp(-1/3) = 0.72 x v_free (HCM 7th ed.: 71-91 %), origin queue 4 % of TTS. Exponents tried:
2.95, 3, 3.25, 3.5, 4 (a < 2.92 puts the speed at capacity below HCM's 71 %; a = 3.25 lowers the
held share to 0.79 and the wave to 13 km/h, a = 3.5-4 detach the queue again). τ, ν, κ stay at the
values of Kotsialos et al. (2002) and Hegyi et al. (2005), τ = 18 s, ν = 60 km²/h, κ = 40
veh/km/lane: a grid over τ 12-18 s, ν 55-65 km²/h, κ 35-45 veh/km/lane (with a 2.95-3.25) found
no setting that meets more targets with a published parameter set (τ = 12 s: wave 23 km/h; ν = 55:
held 0.87, wave 13 km/h; ν = 65: wave 21 km/h). What METANET still misses on the card: it breaks
down only once the merge's 5-min inflow reaches 1.07-1.11 x capacity (the merge cell absorbs density
above critical before its speed collapses; field breakdown flows centre on ~0.97 x capacity,
Brilon et al. 2005), and those flows barely vary from day to day (IQR 0.017 x capacity: METANET
has no stochastic breakdown).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ramp_env.road.diagrams import MetanetSegment
from ramp_env.road.network import Network
from ramp_env.options import check_options, documented, option
from ramp_env.plants.base import SIGNAL_CONSTS, Plant
from ramp_env.plants.ctm import CtmParams
from ramp_env.plants.cycle import begin_cycle, end_cycle, past_horizon, queue_step, queue_tts, work_buffers
from ramp_env.units import SECONDS_PER_HOUR, VEHICLE_LENGTH_KM


#: The METANET kernel's static arrays: per cell its length (km), free-flow speed (km/h), critical
#: density (veh/km/lane) and exponent a, the on-ramp merging into it (or -1), the off-ramp split at
#: its upstream end, its segment and detector weight; per segment its free-flow speed (km/h); per
#: ramp its saturation flow (veh/h), override threshold and storage (veh).
MetanetStatic = namedtuple("MetanetStatic", ("length", "free_speed", "critical_density", "exponent", "ramp_at", "split",
                                             "cell_segment", "detector_weights", "segment_free_speed", "saturation_vehph",
                                             "override_veh", "storage_veh"))
#: The METANET kernel's numbers: the signal's, τ (h), ν (km²/h), κ (veh/km/lane), δ, φ, the ramp
#: limit's jam density (veh/km/lane), occupancy % per veh/km and lane.
MetanetConsts = namedtuple("MetanetConsts", (*SIGNAL_CONSTS, "tau_h", "nu", "kappa", "delta", "phi", "rho_max",
                                             "occ_per_rho"))


#: The valid values of METANET's positive and non-negative parameters.
_POSITIVE, _NON_NEGATIVE = {"low": 0.0, "low_open": True}, {"low": 0.0}


@documented
@dataclass(frozen=True)
class MetanetParams:
    """The METANET plant's parameters, at Hegyi et al. 2005's benchmark values."""

    tau_s: float = option(18.0, doc="relaxation time (τ)", unit="s", **_POSITIVE)
    nu_km2ph: float = option(60.0, doc="anticipation (η)", unit="km²/h", **_POSITIVE)
    kappa_vehpkmpl: float = option(40.0, doc="anticipation's density offset (κ)", unit="veh/km/lane", **_POSITIVE)
    delta: float = option(0.0122, doc="weight of the merging term (δ)", **_NON_NEGATIVE)
    phi: float = option(2.98, doc="weight of the lane-drop term (φ)", **_NON_NEGATIVE)
    rho_max_vehpkmpl: float = option(1.0 / VEHICLE_LENGTH_KM, unit="veh/km/lane", **_POSITIVE,
                                     doc="jam density of the ramp-flow limit (default: 1 / the vehicle length)")

    def __post_init__(self) -> None:
        check_options(self, prefix="metanet.")


@njit(cache=True, nogil=True, error_model="numpy")
def metanet_block(args, lo, hi):  # pragma: no cover - compiled by numba
    """Advance scenarios ``lo`` .. ``hi - 1`` (where active) by one signal cycle of METANET (see the
    module docstring); False (and nothing changed) if one of them is past its horizon."""
    a = args.items
    st, c, active = a.static, a.consts, a.active
    rho, queue, origin_queue, k, speed = a.state.rho, a.state.queue, a.state.origin_queue, a.state.k, a.state.speed
    demand_days, lanes_sched, vlim = a.inputs.demand_days, a.inputs.lanes_schedules, a.inputs.speed_limit
    length, vfree, rho_c, a_exp = st.length, st.free_speed, st.critical_density, st.exponent
    ramp_at, split, ramp_sat = st.ramp_at, st.split, st.saturation_vehph
    cycle_s, n_sub, tau_h, nu, kappa, delta, phi = c.cycle_s, c.n_sub, c.tau_h, c.nu, c.kappa, c.delta, c.phi
    rho_max, occ_per_rho = c.rho_max, c.occ_per_rho
    n_cells, n_ramps = rho.shape[1], queue.shape[1]
    dt_s = cycle_s / n_sub
    dt_h = dt_s / SECONDS_PER_HOUR
    inv_dt_h = 1.0 / dt_h
    ramp_w, cell_w, dens = work_buffers(2, n_ramps, 7, n_cells, a.outs.occupancy_pct.shape[1])
    rate, acc_r = ramp_w[0], ramp_w[1]
    occ_fac, acc_rho, acc_q, q, q_in, v_new, lanes = cell_w[0], cell_w[1], cell_w[2], cell_w[3], cell_w[4], cell_w[5], cell_w[6]
    if past_horizon(a, lo, hi):
        return False
    for s in range(lo, hi):
        if not active[s]:
            continue
        kc = k[s]
        for c in range(n_cells):
            lanes[c] = lanes_sched[s, kc, c]
        begin_cycle(s, a, rate, acc_r)
        for c in range(n_cells):
            occ_fac[c] = occ_per_rho / lanes[c]
            acc_rho[c] = 0.0
            acc_q[c] = 0.0
        tts_origin = 0.0
        exited = 0.0
        excess_s = 0.0
        for _ in range(n_sub):
            tts_origin += queue_tts(s, a, dt_h)
            for c in range(n_cells):
                q[c] = rho[s, c] * speed[s, c]  # lanes x rho per lane x v
                q_in[c] = 0.0 if c == 0 else q[c - 1] * (1.0 - split[c])
            # mainline origin: what the first cell's speed admits
            v1 = speed[s, 0]
            v_crit = vfree[0] * math.exp(-1.0 / a_exp[0])
            if v1 < v_crit:
                q_lim = lanes[0] * v1 * rho_c[0] * (-a_exp[0] * math.log(max(v1, 1e-9) / vfree[0])) ** (1.0 / a_exp[0])
            else:
                q_lim = lanes[0] * v_crit * rho_c[0]
            q_o = min(demand_days[s, kc, 0] + origin_queue[s] * inv_dt_h, q_lim)
            q_in[0] = q_o
            origin_queue[s] += dt_h * (demand_days[s, kc, 0] - q_o)
            if origin_queue[s] < 0.0:
                origin_queue[s] = 0.0
            for c in range(n_cells):
                r = ramp_at[c]
                rho_l = rho[s, c] / lanes[c]
                v = speed[s, c]
                q_ramp = 0.0
                if r >= 0:
                    room = (rho_max - rho_l) / (rho_max - rho_c[c])
                    q_ramp = min(demand_days[s, kc, 1 + r] + queue[s, r] * inv_dt_h, ramp_sat[r] * min(rate[r] / ramp_sat[r], max(room, 0.0)))
                    queue[s, r] += dt_h * (demand_days[s, kc, 1 + r] - q_ramp)
                    if queue[s, r] < 0.0:
                        queue[s, r] = 0.0
                    acc_r[r] += q_ramp
                    q_in[c] += q_ramp
                v_up = speed[s, c - 1] if c > 0 else v
                rho_down = rho[s, c + 1] / lanes[c + 1] if c < n_cells - 1 else min(rho_l, rho_c[c])
                v_eq = vfree[c] * math.exp(-((rho_l / rho_c[c]) ** a_exp[c]) / a_exp[c])
                if v_eq > vlim[s, c]:  # a speed limit (+inf: none)
                    v_eq = vlim[s, c]
                vn = (v + dt_h / tau_h * (v_eq - v) + dt_h / length[c] * v * (v_up - v)
                      - nu * dt_h / (tau_h * length[c]) * (rho_down - rho_l) / (rho_l + kappa))
                if r >= 0:
                    vn -= delta * dt_h * q_ramp * v / (length[c] * lanes[c] * (rho_l + kappa))
                if c < n_cells - 1 and lanes[c] > lanes[c + 1]:
                    vn -= phi * dt_h * (lanes[c] - lanes[c + 1]) * rho_l * v * v / (length[c] * lanes[c] * rho_c[c])
                v_new[c] = vn if vn > 0.0 else 0.0
            for c in range(n_cells):
                acc_rho[c] += rho[s, c]
                acc_q[c] += q_in[c] + q[c]
                if c + 1 < n_cells:
                    exited += dt_h * split[c + 1] * q[c]
                else:
                    exited += dt_h * q[c]
                rho[s, c] += dt_h / length[c] * (q_in[c] - q[c])
                speed[s, c] = v_new[c]
            excess_s += queue_step(s, a, dt_s)
        end_cycle(s, a, kc, exited, excess_s, tts_origin, acc_r, acc_rho, acc_q, occ_fac, dens)
        k[s] += 1
    return True


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def metanet_parallel(args, n_chunks):  # pragma: no cover - compiled by numba
    """:func:`metanet_block` over ``n_chunks`` blocks of scenarios on numba's threads (same bits as one block)."""
    n = args.items.active.shape[0]
    if past_horizon(args.items, 0, n):
        return False
    for ch in prange(n_chunks):
        metanet_block(args, ch * n // n_chunks, (ch + 1) * n // n_chunks)
    return True


#: METANET has no stochastic breakdown; it keeps (unused) the default CTM day's breakdown flows and
#: window, so that one seed draws the same random stream (demand day, breakdown flows, sensor noise)
#: and the same state layout on both plants.
_CTM_DAY = CtmParams()


class MetanetPlant(Plant):
    """The METANET plant (module docstring); ``fd``: each segment's :class:`MetanetSegment` (given in
    the network file, else fitted to its diagram)."""

    name = "metanet"
    Params = MetanetParams
    kernels = (metanet_block, metanet_parallel)

    def __init__(self, network: Network, config) -> None:
        super().__init__(network, config)
        self.fd = tuple(seg.metanet or MetanetSegment.fit(seg.diagram) for seg in network.segments)
        self.window_cycles = _CTM_DAY.window_cycles(config.signal.cycle_s)

    def static(self) -> tuple:
        net, fd, cs = self.network, self.fd, self.network.cell_segment
        return MetanetStatic(net.cell_length_km_array.astype(float), np.array([fd[g].v_free_kmh for g in cs]),
                             np.array([fd[g].critical_density_vehpkmpl for g in cs]), np.array([fd[g].a for g in cs]),
                             net.ramp_interface[:-1].astype(np.int64), net.offramp_split[:-1].copy(), cs.astype(np.int64),
                             net.detector_weights, np.array([f.v_free_kmh for f in fd]), self.saturation_vehph,
                             self.override_veh, self.storage_veh)

    def constants(self, signal: tuple) -> tuple:
        m = self.params
        return MetanetConsts(*signal, m.tau_s / SECONDS_PER_HOUR, float(m.nu_km2ph), float(m.kappa_vehpkmpl),
                             float(m.delta), float(m.phi), float(m.rho_max_vehpkmpl), 100.0 * VEHICLE_LENGTH_KM)

    def breakdown_fractions(self, rng: np.random.Generator | None, n: int) -> np.ndarray:
        return _CTM_DAY.breakdown_fractions(rng, n)

    def start_day(self, sim, idx: np.ndarray, rho: np.ndarray, q_in: np.ndarray) -> None:
        """METANET's own equilibrium carrying the same flows: densities and speeds."""
        lanes = sim.lanes_schedules[idx, 0]
        for c, g in enumerate(self.network.cell_segment):
            rho_l = self.fd[g].free_density(q_in[:, c] / lanes[:, c])
            rho[:, c] = rho_l * lanes[:, c]
            sim.speed[idx, c] = self.fd[g].speed(rho_l)

    def set_initial_state(self, sim, i: int, initial, rho_vehpkmpl: np.ndarray) -> None:
        """Speeds given by the initial state, else the equilibrium speeds of its densities."""
        if initial.speed_kmh is not None:
            sim.speed[i] = initial.speed_kmh
        else:
            sim.speed[i] = [self.fd[g].speed(r) for g, r in zip(self.network.cell_segment, rho_vehpkmpl)]

    def equilibrium_curves(self) -> dict[str, np.ndarray]:
        rc = np.array([f.critical_density_vehpkmpl for f in self.fd])
        vf = np.array([f.v_free_kmh for f in self.fd])
        vc = vf * np.exp(-1.0 / np.array([f.a for f in self.fd]))
        return {"critical_density": rc, "capacity": rc * vc, "free_speed": vf, "speed_at_capacity": vc}
