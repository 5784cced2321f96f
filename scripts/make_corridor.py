"""Generate the ``corridor`` task's network and scenario by a stated rule, and print its sizing arithmetic.

    python scripts/make_corridor.py [--write]

Compares ``ramp_env/data/corridor_network.toml`` and ``ramp_env/data/corridor_scenario.toml`` with
what the rule gives (exit 1 if they differ); ``--write`` writes them (deterministically).
No published corridor geometry (segment lengths, lanes, ramp positions) was reachable while
writing this, so the corridor is *generated*, not modelled on a real site; the rule:

Geometry
  * ``N_INTERCHANGES`` = 10 diamond interchanges at ``SPACING_KM`` = 3.2 km: the average urban
    interchange spacing of AASHTO's Green Book (A Policy on Geometric Design of Highways and
    Streets, ch. 10 "Interchange spacing": urban interchanges "not closer than an average of 2 mi
    (3.2 km)", adjacent ones not closer than 1 mi). 32 km in all.
  * Each interchange k is a merge segment ``M<k>`` of ``MERGE_KM`` = 1.0 km (the on-ramp ``R<k>``
    merges at its upstream end; HCM's ramp influence area, 1,500 ft = 0.46 km downstream of the
    merge, rounded up to two 0.5 km cells) followed by a basic segment ``B<k>`` of 2.2 km; the
    off-ramp ``X<k+1>`` of the next interchange diverges at the end of ``B<k>``, upstream of its
    on-ramp (a diamond: exit before entrance). The first interchange has no off-ramp (the
    network starts at its on-ramp, as the paper's starts at R1).
  * 3 lanes throughout (the paper's motorway). Diagrams reuse the shipped synthetic ones by
    role: every merge segment ``synthetic:S4`` (the paper's metered merge area of R2, the lowest
    capacity, 1943 veh/h/lane), every basic segment ``synthetic:S5`` (the paper's long basic
    segment, 2187 veh/h/lane). METANET fits itself to them.
  * Ramps: 1 lane, 1800 veh/h of green, 200 veh of storage (the paper network's assumption for
    R1 and R3, 1.1 km of queue at 5.5 m per vehicle).

Demand (the rule of ``data/scenario_nominal.toml``, merge by merge)
  * Shapes: the origin follows the nominal origin profile's shape, the ramp of a critical merge
    the nominal R2's (the critical ramp there), every other ramp the nominal R3's; each scaled to
    its peak. Same times, horizon (06:00-10:00) and day-to-day variation as nominal.
  * Critical merges ``CRITICAL`` = M3, M6, M9: one every third interchange, so each has two
    upstream ramps of its own (its *cluster*: the ramps after the previous critical merge) to
    store its excess, the setting HERO coordinates. Their ramps peak at 1200 veh/h (below the
    1305 veh/h a 29 s green passes, as nominal's R2); the others at 950 veh/h (above the 675 veh/h
    of minimum green: authority). The last merge, M10, is non-critical: it receives what the
    bottlenecks release.
  * Targets, 15-min peak demand / capacity at each merge (:func:`ramp_env.road.sizing.merge_sizing`):
    1.06 at a critical merge (inside nominal's 1.05-1.10), 0.93 at the merge just upstream
    of one (a heavy approach), 0.85 elsewhere (nominal's non-critical merges: 0.77, 0.87).
  * Solved, in order downstream: the origin's peak for M1's target, then each off-ramp's split
    (bisection) for the next merge's target. Splits are network data: the exit flows are part of
    the demand sized here. Then checked: each critical merge's excess above 0.95 x capacity must
    fit the usable storage (0.8 x storage, before the queue override) of its cluster, and the
    ratio with its cluster at minimum green is printed (nominal: 0.90).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

from agents import files
from ramp_env.road.network import network_from_dict
from ramp_env.road.scenarios import load_scenario, scenario_from_dict
from ramp_env.road.signals import SIGNAL
from ramp_env.road.sizing import arrivals_at, merge_sizing

DATA = Path(__file__).resolve().parents[1] / "ramp_env" / "data"
N_INTERCHANGES = 10
SPACING_KM = 3.2
MERGE_KM = 1.0
LANES = 3
STORAGE_VEH = 200.0
CRITICAL = (3, 6, 9)
PEAK_CRITICAL_RAMP_VEHPH = 1200.0
PEAK_RAMP_VEHPH = 950.0
TARGET_CRITICAL, TARGET_APPROACH, TARGET_OTHER = 1.06, 0.93, 0.85


def target(k: int) -> float:
    """15-min peak demand / capacity the rule asks of merge k (1-based)."""
    if k in CRITICAL:
        return TARGET_CRITICAL
    return TARGET_APPROACH if k + 1 in CRITICAL else TARGET_OTHER


def cluster(k: int) -> list[int]:
    """Interchanges whose ramps store for critical merge k: those after the previous critical merge, k included."""
    prev = max([c for c in CRITICAL if c < k], default=0)
    return list(range(prev + 1, k + 1))


def network_dict(splits: dict[int, float]) -> dict:
    """The network document for off-ramp splits {k: split of X<k>}."""
    segs, ramps, offs = [], [], []
    for k in range(1, N_INTERCHANGES + 1):
        segs.append({"name": f"M{k}", "length_km": MERGE_KM, "lanes": LANES, "diagram": "synthetic:S4"})
        segs.append({"name": f"B{k}", "length_km": round(SPACING_KM - MERGE_KM, 6), "lanes": LANES, "diagram": "synthetic:S5"})
        ramps.append({"name": f"R{k}", "segment": f"M{k}", "lanes": 1, "storage_veh": STORAGE_VEH,
                      "saturation_flow_vehph_per_lane": SIGNAL.saturation_flow_vehph_per_lane})
        if k > 1:
            offs.append({"name": f"X{k}", "segment": f"B{k - 1}", "split": splits.get(k, 0.0)})
    return {"cell_length_km": 0.5, "detector": "entry", "detector_span_km": 0.5,
            "segments": segs, "onramps": ramps, "offramps": offs}


def scenario_dict(origin_peak: float) -> dict:
    """The scenario document for the origin's peak (veh/h)."""
    nominal = load_scenario("nominal")
    times = list(nominal.demand.times_h)
    shape = {name: np.asarray(nominal.demand.flows_vehph[name]) / max(nominal.demand.flows_vehph[name])
             for name in ("origin", "R2", "R3")}
    demand = {"times_h": times, "origin": [round(float(x)) for x in origin_peak * shape["origin"]]}
    for k in range(1, N_INTERCHANGES + 1):
        crit = k in CRITICAL
        peak = PEAK_CRITICAL_RAMP_VEHPH if crit else PEAK_RAMP_VEHPH
        demand[f"R{k}"] = [round(float(x)) for x in peak * shape["R2" if crit else "R3"]]
    v = nominal.variation
    return {"name": "corridor", "network": "corridor_network.toml", "start_h": nominal.start_h, "end_h": nominal.end_h,
            "demand": demand, "variation": {"scale_sd": v.scale_sd, "shift_sd_min": v.shift_sd_min,
                                            "noise_sd": v.noise_sd, "noise_corr": v.noise_corr}}


def peak_ratio(net_doc: dict, scen_doc: dict, k: int) -> float:
    return merge_sizing(network_from_dict(net_doc), scenario_from_dict(scen_doc), f"M{k}").peak15_ratio


def bisect(f, lo: float, hi: float, goal: float, decreasing: bool, tol: float = 1e-6) -> float:
    """x in [lo, hi] with f(x) = goal for a monotone f; ValueError naming the bracket if there is none."""
    flo, fhi = f(lo), f(hi)
    if not (min(flo, fhi) <= goal <= max(flo, fhi)):
        raise ValueError(f"no solution in [{lo}, {hi}]: f spans [{min(flo, fhi):.3f}, {max(flo, fhi):.3f}], goal {goal}")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if (f(mid) > goal) != decreasing:
            hi = mid
        else:
            lo = mid
        if hi - lo < tol:
            break
    return 0.5 * (lo + hi)


def solve() -> tuple[dict, dict]:
    """The network and scenario documents the rule gives."""
    splits: dict[int, float] = {}
    net = network_dict(splits)
    origin = bisect(lambda o: peak_ratio(net, scenario_dict(o), 1), 500.0, 8000.0, target(1), decreasing=False, tol=1e-3)
    origin = float(round(origin / 10.0) * 10.0)  # whole tens of veh/h: the file's resolution
    scen = scenario_dict(origin)
    for k in range(2, N_INTERCHANGES + 1):
        def ratio(s: float, k: int = k) -> float:
            return peak_ratio(network_dict({**splits, k: s}), scen, k)
        splits[k] = round(bisect(ratio, 0.0, 0.6, target(k), decreasing=True), 3)
    return network_dict(splits), scen


def toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def render(doc: dict, header: str) -> str:
    """A TOML text of ``doc`` (scalars, then tables, then arrays of tables) under a comment ``header``."""
    lines = [f"# {line}".rstrip() for line in header.strip().splitlines()]
    tables = {k: v for k, v in doc.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in doc.items() if isinstance(v, list) and v and isinstance(v[0], dict)}
    for k, v in doc.items():
        if k not in tables and k not in arrays:
            lines.append(f"{k} = {toml_value(v)}")
    for k, v in tables.items():
        lines += ["", f"[{k}]"] + [f"{kk} = {toml_value(vv)}" for kk, vv in v.items()]
    for k, rows in arrays.items():
        for row in rows:
            lines += ["", f"[[{k}]]"] + [f"{kk} = {toml_value(vv)}" for kk, vv in row.items()]
    return "\n".join(lines) + "\n"


NETWORK_HEADER = """
The `corridor` task's motorway: GENERATED by scripts/make_corridor.py (do not edit by hand; rerun
it), not a real site. 10 diamond interchanges every 3.2 km (AASHTO Green Book, ch. 10: urban
interchanges "not closer than an average of 2 mi (3.2 km)"), 32 km, 3 lanes. Interchange k: merge
segment M<k> (1.0 km: HCM's 1,500 ft ramp influence area rounded up to two 0.5 km cells; on-ramp
R<k> at its upstream end; diagram synthetic:S4, the paper's metered merge area) then basic segment
B<k> (2.2 km, synthetic:S5, the paper's basic segment); off-ramp X<k+1> at the end of B<k>.
Ramps: 1 lane, 1800 veh/h of green, 200 veh of storage (the paper network's assumption for R1, R3).
Off-ramp splits are sized with the demand (scenario file, the rule in the script's docstring).
"""

SCENARIO_HEADER = """
The `corridor` task's morning peak (06:00-10:00): GENERATED by scripts/make_corridor.py from the
rule of scenario_nominal.toml applied merge by merge (the script's docstring; its output prints the
arithmetic): critical merges M3, M6, M9 at a 15-min peak of 1.06 x capacity, each with a cluster of
two upstream ramps whose usable storage holds its excess above 0.95 x capacity; the merges just
upstream of them at 0.93, the others at 0.85. Shapes: origin as nominal's origin, critical ramps as
nominal's R2, other ramps as nominal's R3. Never sized from a controller's result.
"""


def report(net_doc: dict, scen_doc: dict) -> None:
    """Print the sizing arithmetic of every merge (Markdown)."""
    net, scen = network_from_dict(net_doc), scenario_from_dict(scen_doc)
    t = np.arange(scen.start_h, scen.end_h, 1.0 / 60.0)
    print("| merge | ramp peak (veh/h) | split upstream | capacity (veh/h) | 15-min peak / C | min above 0.95 C | "
          "veh above 0.95 C | cluster | usable cluster storage (veh) | peak / C, cluster at min green |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    splits = {r.name: r.split for r in net.offramps}
    for k in range(1, N_INTERCHANGES + 1):
        m = merge_sizing(net, scen, f"M{k}")
        peak = max(scen.demand.flows_vehph[f"R{k}"])
        split = splits.get(f"X{k}")
        row = (f"| M{k}{' (critical)' if k in CRITICAL else ''} | {peak:.0f} | {'-' if split is None else f'{split:.3f}'} | "
               f"{m.capacity_vehph:.0f} | {m.peak15_ratio:.3f} | {m.minutes_above_095:.0f} | {m.excess_above_095_veh:.0f} |")
        if k in CRITICAL:
            ramps = tuple(f"R{j}" for j in cluster(k))
            storage = 0.8 * sum(r.storage_veh for r in net.onramps if r.name in ramps)
            low = arrivals_at(net, scen, f"M{k}", t, ramps)
            row += f" {'+'.join(ramps)} | {storage:.0f} | {np.max(low / m.capacity_vehph):.3f} |"
            if m.excess_above_095_veh > storage:
                raise SystemExit(f"rule violated: M{k}'s excess {m.excess_above_095_veh:.0f} veh exceeds its cluster's storage {storage:.0f}")
        else:
            row += " - | - | - |"
        print(row)
    print(f"\norigin peak {max(scen.demand.flows_vehph['origin']):.0f} veh/h; minimum-green flow "
          f"{SIGNAL.saturation_flow_vehph_per_lane * SIGNAL.green_min_s / SIGNAL.cycle_s:.0f} veh/h, maximum-green flow "
          f"{SIGNAL.saturation_flow_vehph_per_lane * SIGNAL.green_max_s / SIGNAL.cycle_s:.0f} veh/h per 1-lane ramp")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help="write the shipped files (default: compare with them)")
    args = ap.parse_args()
    net_doc, scen_doc = solve()
    texts = {DATA / "corridor_network.toml": render(net_doc, NETWORK_HEADER),
             DATA / "corridor_scenario.toml": render(scen_doc, SCENARIO_HEADER)}
    for path, text in texts.items():
        tomllib.loads(text)  # the rendering must parse
        if args.write:
            files.write_text(path, text)
        elif not path.is_file() or path.read_text() != text:
            print(f"{path.name} differs from what the rule gives: rerun scripts/make_corridor.py --write", file=sys.stderr)
            sys.exit(1)
    report(net_doc, scen_doc)


if __name__ == "__main__":
    main()
