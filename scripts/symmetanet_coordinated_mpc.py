"""sym-metanet's coordinated ramp metering + VSL MPC example (examples/coordinated_control_in_casadi.py,
Hegyi 2004 Fig. 6.7; csnlp + IPOPT), run for the comparison of issue 25, with or without the VSL.

Settings ``example``: the example's own (demands with knots at 0.15/0.35 h, its initial state,
``MeteredOnRamp`` flow_eq_type "out"). Settings ``ramp-env``: what ramp-env's ``hegyi2005`` runs
(the shipped scenario's demands held per 40 s cycle, Hegyi's initial state as the scenario ships
it, flow_eq_type "in" as ramp-env's METANET plant). Both: T = 10 s, tau 18 s, eta 60 km^2/h,
kappa 40 veh/km/lane, delta 0.0122, rho_max 180 veh/km/lane; MPC Np = 7, Nc = 5 control intervals of
M = 6 steps (60 s), rate r in [0, 1], limits in [20, 102] km/h on L1's last two segments
(alpha 0.1), queue of O2 <= 100 veh (hard), the example's cost (TTS + 0.4 x squared input changes).
Without ``--vsl`` the limits are fixed at 102 km/h x 2 (never binding) and dropped from the NLP.
``--rate-bounds LO,HI`` narrows the rate (ramp-env's signal: ``0.375,0.725``, greens of 15-29 s of
40 s) and ``--queue-max`` the queue constraint (ramp-env's override: 80 veh), so the MPC solves
ramp-env's control problem rather than the example's.
Prints one JSON line: TTS (veh h), largest O2 queue (veh), and the shares of the day (time) with the
applied rate below ramp-env's lowest (green 15 s of 40 s) and above its highest (29 s of 40 s).
Needs casadi, csnlp, sym-metanet (imported when it runs, so that the options parse without them).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ramp_env.road.signals import SIGNAL


def rate_bounds(text: str) -> tuple[float, float]:
    """``LO,HI`` -> the metering rate's bounds (fractions of the saturation flow), 0 <= LO < HI <= 1."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}") from None
    if not 0.0 <= lo < hi <= 1.0:
        raise argparse.ArgumentTypeError(f"need 0 <= LO < HI <= 1, got {text!r}")
    return lo, hi


def positive(text: str) -> float:
    """A number > 0 (the queue bound, veh)."""
    v = float(text)
    if not (np.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", choices=("example", "ramp-env"), default="ramp-env")
    ap.add_argument("--vsl", action="store_true")
    ap.add_argument("--rate-bounds", type=rate_bounds, default=(0.0, 1.0), metavar="LO,HI",
                    help="bounds of the metering rate r (default 0,1: the example's; ramp-env's signal: 0.375,0.725)")
    ap.add_argument("--queue-max", type=positive, default=100.0, metavar="VEH",
                    help="hard bound of the O2 queue, veh (default 100: the example's; ramp-env's override: 80)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    import casadi as cs
    from csnlp import Nlp
    from csnlp.wrappers import Mpc

    import sym_metanet as metanet
    from sym_metanet import Destination, Link, LinkWithVsl, MainstreamOrigin, MeteredOnRamp, Network, Node, engines

    args = parse_args(argv)
    T, Tfin, L, lanes, C = 10 / 3600, 2.5, 1, 2, (4000, 2000)
    tau, kappa, eta, rho_max, delta, a, rho_crit, v_free = 18 / 3600, 40, 60, 180, 0.0122, 1.867, 33.5, 102
    time_h = np.arange(0, Tfin, T)
    if args.settings == "example":
        demands = np.stack((np.interp(time_h, (2.0, 2.25), (3500, 1000)),
                            np.interp(time_h, (0.0, 0.15, 0.35, 0.5), (500, 1500, 1500, 500)))).T
        rho0, v0, flow_eq = [22, 22, 22.5, 24, 30, 32], [80, 80, 78, 72.5, 66, 62], "out"
    else:
        from ramp_env.plants.simulator import SimConfig, Simulator
        from ramp_env.task.config import EnvConfig

        net_, scen = EnvConfig(scenario="hegyi2005").network_and_scenario()
        sim = Simulator(net_, scen, SimConfig(plant="metanet", dt_s=10.0), n=1)
        sim.reset([None])
        demands = np.repeat(sim.demand_days[0], 4, axis=0)  # held per 40 s cycle, 4 steps of 10 s
        init = scen.initial_state
        rho0, v0, flow_eq = list(init.density_vehpkmpl), list(init.speed_kmh), "in"
    link_args = (lanes, L, rho_max, rho_crit, v_free, a)
    N1, N2, N3 = Node(name="N1"), Node(name="N2"), Node(name="N3")
    O1, O2 = MainstreamOrigin[cs.SX](name="O1"), MeteredOnRamp[cs.SX](C[1], name="O2", flow_eq_type=flow_eq)
    L1 = LinkWithVsl[cs.SX](4, *link_args, segments_with_vsl={2, 3}, alpha=0.1, name="L1")
    L2 = Link[cs.SX](2, *link_args, name="L2")
    net = Network(name="A1").add_path(origin=O1, path=(N1, L1, N2, L2, N3), destination=Destination[cs.SX](name="D1"))
    net.add_origin(O2, N2)
    engines.use("casadi", sym_type="SX")
    net.is_valid(raises=True)
    net.step(T=T, tau=tau, eta=eta, kappa=kappa, delta=delta, init_conditions={O1: {"v_ctrl": v_free * 2}})
    F = metanet.engine.to_function(net=net, more_out=True, compact=2, T=T)
    Np, Nc, M = 7, 5, 6
    mpc = Mpc[cs.SX](nlp=Nlp[cs.SX](sym_type="SX"), prediction_horizon=Np * M, control_horizon=Nc * M, input_spacing=M)
    n_seg, n_orig = 6, 2
    mpc.state("rho", n_seg, lb=0)
    mpc.state("v", n_seg, lb=0)
    mpc.state("w", n_orig, lb=0, ub=[[np.inf], [args.queue_max]])
    no_limit = cs.DM([2.0 * v_free] * 2)
    if args.vsl:
        v_ctrl, _ = mpc.action("v_ctrl", 2, lb=20, ub=v_free)
    r, _ = mpc.action("r", lb=args.rate_bounds[0], ub=args.rate_bounds[1])
    mpc.disturbance("d", n_orig)
    x, u, d = cs.SX.sym("x", 14), cs.SX.sym("u", 3 if args.vsl else 1), cs.SX.sym("d", 2)
    xn, _ = F(x, u if args.vsl else cs.vertcat(no_limit, u), d)
    mpc.set_nonlinear_dynamics(cs.Function("F1", [x, u, d], [xn], ["x", "u", "d"], ["x+"]))
    r_last_p = mpc.parameter("r_last", (1, 1))
    cost = T * cs.sum2(cs.sum1(mpc.states["rho"] * L * lanes) + cs.sum1(mpc.states["w"]))
    cost += 0.4 * cs.sumsqr(cs.diff(cs.horzcat(r_last_p, r), 1, 1))
    if args.vsl:
        v_last_p = mpc.parameter("v_ctrl_last", (2, 1))
        cost += 0.4 * cs.sumsqr(cs.diff(cs.horzcat(v_last_p, v_ctrl), 1, 1) / v_free)
    mpc.minimize(cost)
    mpc.init_solver(solver="ipopt", opts={"expand": True, "print_time": False,
                                          "ipopt": {"max_iter": 500, "sb": "yes", "print_level": 0}})
    rho, v, w = cs.DM(rho0), cs.DM(v0), cs.DM([0, 0])
    v_last, r_last = cs.DM(v0)[2:4] if args.vsl else no_limit, cs.DM([[args.rate_bounds[1]]])
    sol_prev, tts, wmax, rates, t0 = None, 0.0, 0.0, [], time.perf_counter()
    for k in range(demands.shape[0]):
        d_hat = demands[k:k + Np * M, :]
        if d_hat.shape[0] < Np * M:
            d_hat = np.pad(d_hat, ((0, Np * M - d_hat.shape[0]), (0, 0)), "edge")
        if k % M == 0:
            pars = {"rho_0": rho, "v_0": v, "w_0": w, "d": d_hat.T, "r_last": r_last}
            if args.vsl:
                pars["v_ctrl_last"] = v_last
            sol = mpc.solve(pars=pars, vals0=sol_prev)
            sol_prev = sol.vals
            r_last = sol.vals["r"][0]
            if args.vsl:
                v_last = sol.vals["v_ctrl"][:, 0]
        tts += T * (float(cs.sum1(rho * L * lanes)) + float(cs.sum1(w)))  # the state at the start of each step
        x_next, _ = F(cs.vertcat(rho, v, w), cs.vertcat(v_last, r_last), demands[k, :])
        rho, v, w = cs.vertsplit(x_next, (0, n_seg, 2 * n_seg, 2 * n_seg + n_orig))
        wmax = max(wmax, float(w[1]))
        rates.append(float(r_last))
    rates = np.array(rates)
    lo, hi = SIGNAL.green_min_s / SIGNAL.cycle_s, SIGNAL.green_max_s / SIGNAL.cycle_s
    print(json.dumps({"settings": args.settings, "vsl": args.vsl, "rate_bounds": list(args.rate_bounds),
                      "queue_max_veh": args.queue_max, "tts_vehh": round(tts, 2), "max_queue_O2_veh": round(wmax, 1),
                      "rate_share_below_ramp_env": round(float(np.mean(rates < lo - 1e-6)), 3),
                      "rate_share_above_ramp_env": round(float(np.mean(rates > hi + 1e-6)), 3),
                      "rate_mean": round(float(rates.mean()), 3), "wall_s": round(time.perf_counter() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
