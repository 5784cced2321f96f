"""The validation-day study that sizes and freezes score version 2's protocol (docs/protocol.md).

On validation days only (seeds 100-199, never a test day), per suite task and (day, draw) case:
the stochastic plan (:mod:`agents.protocol.stochastic_plan`), every classical controller, and ``ppo``
where a model ships. Writes the per-case TTS (veh h) and what the protocol takes from them to
``--out`` (default ``results/protocol_study.json``; the shipped ``docs/protocol_study.json`` only
with ``--write``):

- per task: the best causal classical controller (lowest mean TTS), the stochastic plan's room
  over dark signals (% of dark TTS, days-resampled bootstrap 95 % CI) and against the best
  classical controller (the causal room, paired), and whether the task is scored as a share
  (room's CI wholly above :data:`ramp_env.suite.DO_NO_HARM_ROOM_PCT`) or as do-no-harm;
- on ``nominal``: the variance components (between days, within a day) of the paired TTS
  difference hero-tuned - ppo and of hero-tuned's score, and the 95 % CI half-widths they give
  for n test days x m draws, against the targets (0.3 % of dark TTS; 0.05).

Resumes by day (checkpoints under ``<raw>/<task>.days/``). ``--freeze`` then writes the protocol
these data decide (:func:`freeze`: the rules are in this file, set before the study ran) to
``agents/protocol/data/grid/protocol.json`` and its page ``docs/protocol.md``; it refuses to replace a
frozen protocol.

    python scripts/protocol_study.py                      # every task, the days below
    python scripts/protocol_study.py --write --freeze     # ship the study, freeze the protocol
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from agents import files
from agents.protocol.references import task_policy
from agents.protocol.score import bootstrap_ci
from agents.protocol.stochastic_plan import PLAN_DRAWS, SEARCH, STOCHASTIC_PLAN, compute, load, warm_policies
from agents.seeds import format_seeds, parse_seeds
from agents.statistics import t_quantile_975
from ramp_env.suite import DO_NO_HARM_LIMIT_PCT, DO_NO_HARM_ROOM_PCT, TASKS, get_task

DARK = "no-metering"
#: Validation days per task: nominal sizes the grid (more days), the other tasks decide their scoring.
DAYS = {"nominal": "100-139"}
OTHER_DAYS = "100-111"
DRAWS = 16
ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "docs" / "protocol_study.json"
#: The targets of the sizing (issue 32): paired difference half-width, % of dark TTS, and score half-width.
TARGET_DIFF_PCT, TARGET_SCORE = 0.3, 0.05
#: The grid sizes the sizing considers.
SIZES_DAYS = (20, 25, 30, 40, 50, 60, 80, 100)
SIZES_DRAWS = (8, 16, 32, 64)
#: The hindsight cases: the test days whose best known plans ship (agents/protocol/data/references/), each day's
#: own stream.
HINDSIGHT_DAYS, HINDSIGHT_DRAW = "0-19", 0
#: The smallest grid considered: the hindsight days are test days of the grid.
MIN_DAYS = 20
PROTOCOL = ROOT / "agents" / "references" / "grid" / "protocol.json"
PAGE = ROOT / "docs" / "protocol.md"


def grid_size(sizing_: dict) -> dict:
    """The protocol's grid: of the sizes that meet both targets on nominal, the fewest days (each day
    costs a stochastic plan; a draw only runs), at least :data:`MIN_DAYS`, then the fewest draws.
    Where no size of :data:`SIZES_DAYS` x :data:`SIZES_DRAWS` (at most the 100 test days) meets
    both, the paired difference's target decides (ranking the top rows is what the grid is for) and
    the score's half-width is what that grid gives; ValueError where not even that target is met."""
    rows = [r for r in sizing_["table"] if r["days"] >= MIN_DAYS]
    ok = [r for r in rows if r["meets"]] or [r for r in rows if r["diff_half_width_pct"] <= TARGET_DIFF_PCT]
    if not ok:
        raise ValueError("no grid of the sizes considered meets the paired difference's target on nominal")
    return min(ok, key=lambda r: (r["days"], r["draws"]))


def days_for_score_target(sizing_: dict, draws: int) -> int:
    """Days the score's target would need at ``draws`` draws a day (from the variance components)."""
    n = 2
    while half_width(sizing_["score_between"], sizing_["score_within"], n, draws) > TARGET_SCORE:
        n += 1
    return n


def freeze(study: dict, date: str, frozen: dict | None = None) -> dict:
    """The protocol the study decides: the grid (:func:`grid_size`), the hindsight cases, and per
    task how it is scored and against which controller, each task with the date its rule was frozen.
    ``frozen``: the protocol frozen before; it is kept as it is, and only the tasks it lacks join it
    (a task's rule is frozen before its test references are computed); ValueError where the study
    no longer gives its grid."""
    size = grid_size(study["tasks"]["nominal"]["sizing"])
    if frozen is not None:
        if (frozen["test_days"], frozen["test_draws"]) != (f"0-{size['days'] - 1}", size["draws"]):
            raise ValueError("the study gives another grid than the frozen protocol's: a new protocol version, not an update")
        new = {t: {"scored_as": row["scored_as"], "comparison": row["best_classical"], "frozen": date}
               for t, row in study["tasks"].items() if t not in frozen["tasks"]}
        return {**frozen, "tasks": {**frozen["tasks"], **new}}
    return {"version": 2, "frozen": date, "study": "docs/protocol_study.json",
            "test_days": f"0-{size['days'] - 1}", "test_draws": size["draws"],
            "hindsight_days": HINDSIGHT_DAYS, "hindsight_draw": HINDSIGHT_DRAW,
            "plan_draws": study["plan_draws"], "search": study["search"],
            "do_no_harm_room_pct": DO_NO_HARM_ROOM_PCT, "do_no_harm_limit_pct": DO_NO_HARM_LIMIT_PCT,
            "sizing": {k: size[k] for k in ("diff_half_width_pct", "score_half_width")},
            "tasks": {t: {"scored_as": row["scored_as"], "comparison": row["best_classical"], "frozen": date}
                      for t, row in study["tasks"].items()}}


def page(proto: dict, study: dict) -> str:
    """docs/protocol.md: the frozen protocol and the validation-day data behind each choice."""
    nominal = study["tasks"]["nominal"]["sizing"]
    lines = [
        "# The frozen protocol of score version 2", "",
        f"Frozen on {proto['frozen']}, from validation days only (seeds 100-199), before any test-day number of "
        "score version 2 existed; generated by `python scripts/protocol_study.py --write --freeze` from "
        "`docs/protocol_study.json`, stored in `agents/protocol/data/grid/protocol.json`. The commit that adds this "
        "page comes before the one that adds the test references (`git log -- agents/references/grid "
        "agents/protocol/data/grid`: the folder moved into the protocol package).", "",
        "## The cases", "",
        "A test case is a (demand day, draw) pair: the day fixes the demand (`reset(seed=day)`), the draw the day's "
        "luck (`reset(options={'draw': k})`: breakdown flows, the incident, sensor noise and faults; draw 0 is the day's own "
        "stream, as ramp-env drew it before draws existed). Every policy runs the same cases.", "",
        f"- test days **{proto['test_days']}**, draws **0-{proto['test_draws'] - 1}** on each: "
        f"{int(proto['test_days'].split('-')[1]) + 1} x {proto['test_draws']} cases per task;",
        f"- the stochastic plan of a day is searched over its draws {proto['plan_draws'][0]}-{proto['plan_draws'][-1]} "
        f"(never test draws), {study['search']['popsize']} x {study['search']['generations']} x {study['search']['runs']} "
        "candidate plans per day (`agents.protocol.stochastic_plan.SEARCH`);",
        f"- the hindsight bound: the shipped best known plans on test days {proto['hindsight_days']}, draw "
        f"{proto['hindsight_draw']} (the draws they were planned on).", "",
        "## Why this grid", "",
        f"Sized on nominal, validation days {study['tasks']['nominal']['days']} x {study['tasks']['nominal']['draws']} draws: "
        f"the paired TTS difference hero-tuned − ppo ({nominal['hero_minus_ppo_pct']:+.2f} % of dark TTS there) has variance "
        f"components {nominal['diff_between']:.4f} (between days) and {nominal['diff_within']:.4f} (within a day, %²); "
        f"hero-tuned's score ({nominal['hero_score']:.2f} there), linearised, {nominal['score_between']:.5f} and "
        f"{nominal['score_within']:.5f}. The 95 % half-widths they give (targets: {study['targets']['diff_pct']} % and "
        f"{study['targets']['score']}):", "",
        "| days | draws | difference half-width, % of dark TTS | score half-width | meets both |", "|---|---|---|---|---|"]
    lines += [f"| {r['days']} | {r['draws']} | {r['diff_half_width_pct']:.3f} | {r['score_half_width']:.3f} | "
              f"{'yes' if r['meets'] else 'no'} |" for r in nominal["table"]]
    size = grid_size(nominal)
    lines += ["", f"The rule: the fewest days meeting both targets, at least {MIN_DAYS} (the hindsight days), then the "
              "fewest draws; where no grid within the 100 test days meets both, the paired difference's target decides "
              "(ranking the top rows is what the grid is for) and the score's half-width is what that grid gives. The "
              "same grid for every task.", ""]
    if not size["meets"]:
        lines += [f"**No grid within the 100 test days meets the score's target** on nominal: its between-day component "
                  f"dominates (days differ in how much of the plan's gain a controller takes; more draws do not help). "
                  f"The grid chosen, {size['days']} days x {size['draws']} draws, gives a score half-width of "
                  f"{size['score_half_width']:.3f}; the target would need about "
                  f"{days_for_score_target(nominal, size['draws'])} days (extrapolated from the components).", ""]
    lines += [
              "## Per task: how it is scored, against what", "",
              f"A task is scored as a share of the stochastic plan's gain where that gain's 95 % CI on validation days lies "
              f"wholly above {proto['do_no_harm_room_pct']:g} % of dark signals' TTS; otherwise as do-no-harm (TTS change vs "
              f"dark signals, a violation below {proto['do_no_harm_limit_pct']:g} %). Each policy's paired difference is "
              "measured against the task's best causal classical controller on validation days.", "",
              "| task | validation cases | best classical (gain vs dark, %) | stochastic plan's gain vs dark, % | "
              "causal room: plan vs best classical, % | scored as | frozen |", "|---|---|---|---|---|---|---|"]
    for t, row in [(t, study["tasks"][t]) for t in proto["tasks"]]:
        ci = lambda c: f"[{c[0]:.2f}, {c[1]:.2f}]"  # noqa: E731
        lines.append(f"| {t} | days {row['days']} × {row['draws']} draws | {row['best_classical']} ({row['best_classical_gain_pct']:.2f} "
                     f"{ci(row['best_classical_gain_pct_ci95'])}) | {row['plan_room_pct']:.2f} {ci(row['plan_room_pct_ci95'])} | "
                     f"{row['causal_room_pct']:+.2f} {ci(row['causal_room_pct_ci95'])} | {proto['tasks'][t]['scored_as']} | "
                     f"{proto['tasks'][t]['frozen']} |")
    lines += ["", "Causal room: mean(TTS_best classical − TTS_plan) as % of dark TTS (positive: the plan that knows the "
              "day's demand beats the best field rule), bootstrap 95 % CI over days. A task joins the protocol when its "
              "validation study is done, before any of its test references exists (its date above); the tasks not "
              "listed have no score-2 references yet. The grid and the rules above never change within version 2.", "",
              "![Causal room per task: the TTS gain over dark signals of the best classical controller, ppo and the "
              "demand-knowing stochastic plan, and their paired gain over the best classical controller, on validation days]"
              "(figures/causal_room.png)", "",
              "The hindsight bound (a plan that knows the day's draws) is not computed on validation days (the best known "
              "plans' search per (day, draw) costs about 20 times the stochastic plan's); the score's tables give it on the "
              "protocol's hindsight test cases."]
    behind = [t for t in proto["tasks"] if study["tasks"][t]["causal_room_pct_ci95"][1] < 0.0]
    if behind:
        lines += ["", f"On {', '.join(behind)} the open-loop plan trails the best classical controller significantly, so "
                  "a reactive rule scores above 1 there: the plan is warm-started from the controllers' realised schedules, "
                  "but fixed in the morning it cannot react to the day's luck as it comes. "
                  + " ".join(BEHIND_WHY[t] for t in behind if t in BEHIND_WHY)
                  + " A task scored as a share keeps its rule (the score is still the share of the plan's gain); a plan "
                  "that replans as the luck is seen (a fair 1 for such tasks) is left for a later version of the protocol."]
    return "\n".join(lines) + "\n"


FIGURE = ROOT / "docs" / "figures" / "causal_room.png"
#: Why the open-loop plan may trail the best classical controller on a task, where it does.
BEHIND_WHY = {
    "incident": "On incident the luck arrives during the day (the incident) and a controller sees it when it does; "
                "the task is scored as do-no-harm, so its 1 is not used.",
    "corridor": "On corridor (10 ramps, 240 block variables a day instead of 72, at the same search budget as the 3-ramp "
                "tasks) whether the gap is the open loop or a search far from its optimum is not measured yet "
                "(the search's gain-vs-budget curve); it is scored as a share, so hero-tuned scores above 1 there.",
}


def gain_pct(tts: dict, policy: str, over: str = DARK) -> tuple[float, tuple[float, float]]:
    """``policy``'s paired TTS gain over ``over`` (dark signals by default), mean(TTS_over − TTS_policy)
    as % of dark TTS, on a task's validation cases (day means, bootstrap 95 % CI over days); ``tts``:
    policy -> (days, draws) veh h, arrays or the study's lists."""
    dark, base, mine = (np.asarray(tts[p]).mean(1) for p in (DARK, over, policy))
    value = float(100.0 * (base - mine).mean() / dark.mean())
    return value, bootstrap_ci(lambda i: 100.0 * (base[i] - mine[i]).mean(1) / dark[i].mean(1), len(dark))


def ladder(study: dict, path: Path) -> None:
    """The causal-room figure, per task on its validation cases (% of dark TTS, 95 % CI over days):
    left, the TTS gain over dark signals of the best classical controller, ppo where it ships and the
    demand-knowing stochastic plan; right, ppo's and the plan's paired gain over the best classical
    controller (the plan's: the causal room)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if t in study["tasks"]]
    marks = (("best classical", lambda r: r["best_classical"], "s", "tab:blue"), ("ppo", lambda r: "ppo", "^", "tab:orange"),
             ("stochastic plan (knows the day's demand)", lambda r: STOCHASTIC_PLAN, "o", "tab:green"))
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 0.55 * len(tasks) + 1.8), sharey=True,
                             gridspec_kw={"width_ratios": [3, 2]})
    labelled: set[str] = set()
    for panel, ax in enumerate(axes):
        for k, (label, pick, marker, color) in enumerate(marks):
            for y, t in enumerate(tasks):
                row = study["tasks"][t]
                if pick(row) not in row["tts"] or (panel == 1 and k == 0):
                    continue
                value, ci = gain_pct(row["tts"], pick(row), DARK if panel == 0 else row["best_classical"])
                ax.errorbar(value, y + (k - 1) * 0.22, xerr=[[value - ci[0]], [ci[1] - value]], fmt=marker, color=color,
                            capsize=2, label=None if label in labelled else label)
                labelled.add(label)
        ax.axvline(0.0, color="0.3", lw=0.8)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(tasks)), [f"{t}\n({study['tasks'][t]['best_classical']})" for t in tasks], fontsize=8)
    axes[0].invert_yaxis()
    axes[0].set_xlabel("TTS gain over dark signals, % of dark TTS")
    axes[1].set_xlabel("paired gain over the best classical rule, % of dark TTS")
    axes[0].set_title("Gain over dark signals", fontsize=9)
    axes[1].set_title("Gain over the best classical rule (the plan's: causal room)", fontsize=9)
    fig.suptitle("Causal room per task, validation days (mean over days × draws, 95 % CI over days)", fontsize=10)
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=8, loc="lower center", ncol=3)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def matrix(data: dict, policy: str) -> np.ndarray:
    """TTS (veh h) of ``policy``, (days, draws), from grid data."""
    at = {(r["seed"], r["draw"]): r["tts"] for r in data["records"] if r["policy"] == policy}
    return np.array([[at[(d, k)] for k in data["draws"]] for d in data["days"]])


def components(z: np.ndarray) -> tuple[float, float]:
    """Variance components of a (days, draws) sample: between days (of the true day means) and within a day."""
    m = z.shape[1]
    within = float(z.var(axis=1, ddof=1).mean())
    between = max(float(z.mean(axis=1).var(ddof=1)) - within / m, 0.0)
    return between, within


def half_width(between: float, within: float, n: int, m: int) -> float:
    """95 % CI half-width of the grand mean over n days x m draws (t with n - 1 degrees of freedom)."""
    return t_quantile_975(n - 1) * math.sqrt(between / n + within / (n * m))


def sizing(tts: dict[str, np.ndarray]) -> dict:
    """Nominal's variance components and half-widths, per (days, draws), of the paired difference
    hero-tuned - ppo (% of dark TTS) and of hero-tuned's score (delta method)."""
    dark, hero, ppo, plan = tts[DARK], tts["hero-tuned"], tts["ppo"], tts[STOCHASTIC_PLAN]
    dark_mean = float(dark.mean())
    diff = 100.0 * (hero - ppo) / dark_mean
    gain = float((dark - plan).mean())
    score = float((dark - hero).mean()) / gain
    z = ((dark - hero) - score * (dark - plan)) / gain  # the score's linearisation
    out = {"dark_tts": dark_mean, "hero_minus_ppo_pct": float(diff.mean()), "hero_score": score, "table": []}
    for label, sample in (("diff", diff), ("score", z)):
        out[f"{label}_between"], out[f"{label}_within"] = components(sample)
    for n in SIZES_DAYS:
        for m in SIZES_DRAWS:
            hw_d = half_width(out["diff_between"], out["diff_within"], n, m)
            hw_s = half_width(out["score_between"], out["score_within"], n, m)
            out["table"].append({"days": n, "draws": m, "diff_half_width_pct": hw_d, "score_half_width": hw_s,
                                 "meets": bool(hw_d <= TARGET_DIFF_PCT and hw_s <= TARGET_SCORE)})
    return out


def summary(task: str, data: dict) -> dict:
    """One task's decisions from its validation grid data (:func:`decide`), with its TTS matrices and wall times."""
    tts = {p: matrix(data, p) for p in [*data["policies"], STOCHASTIC_PLAN]}
    return {"task": task, "days": format_seeds(data["days"]), "draws": len(data["draws"]), **decide(task, tts),
            "wall_s": data["wall_s"], "tts": {p: v.round(6).tolist() for p, v in tts.items()}}


def decide(task: str, tts: dict[str, np.ndarray]) -> dict:
    """What the protocol takes from one task's validation TTS (veh h, policy -> (days, draws))."""
    classical = [p for p in warm_policies(get_task(task)) if p != DARK]
    best = min(classical, key=lambda p: float(tts[p].mean()))

    room, room_ci = gain_pct(tts, STOCHASTIC_PLAN)
    causal, causal_ci = gain_pct(tts, STOCHASTIC_PLAN, best)
    best_gain, best_gain_ci = gain_pct(tts, best)
    return {"mean_tts": {p: float(v.mean()) for p, v in tts.items()},
            "best_classical": best, "best_classical_gain_pct": best_gain, "best_classical_gain_pct_ci95": best_gain_ci,
            "plan_room_pct": room, "plan_room_pct_ci95": room_ci,
            "causal_room_pct": causal, "causal_room_pct_ci95": causal_ci,
            "scored_as": "share" if room_ci[0] >= DO_NO_HARM_ROOM_PCT else "do-no-harm",
            **({"sizing": sizing(tts)} if "ppo" in tts and task == "nominal" else {})}


def shipped_tasks(settings: dict) -> dict:
    """The per-task summaries of the shipped study (:data:`SHIPPED`), which a study of other tasks
    extends and never drops (a task studied again replaces its own); ValueError where the shipped
    study ran under other settings (draws, search, targets)."""
    if not SHIPPED.is_file():
        return {}
    shipped = json.loads(SHIPPED.read_text())
    if {k: shipped.get(k) for k in settings} != json.loads(json.dumps(settings)):
        raise ValueError(f"{SHIPPED} was made under other settings than this study's: a new study, not an extension")
    return shipped["tasks"]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="all", help="comma-separated suite tasks (default all)")
    ap.add_argument("--raw", type=Path, default=Path("results/protocol_study"), help="per-task grids and day checkpoints")
    ap.add_argument("--out", type=Path, default=Path("results/protocol_study.json"))
    ap.add_argument("--write", action="store_true", help=f"also write the shipped {SHIPPED} (its other tasks kept)")
    ap.add_argument("--freeze", action="store_true", help=f"write the protocol to {PROTOCOL} and {PAGE}: a frozen task keeps its rule, only new tasks join")
    args = ap.parse_args(argv)
    names = list(TASKS) if args.tasks == "all" else [t.strip() for t in args.tasks.split(",")]
    for name in names:
        extra = []
        try:
            task_policy("ppo", get_task(name))
            extra = ["ppo"]
        except ValueError:
            pass
        days = parse_seeds(DAYS.get(name, OTHER_DAYS))
        if any(d < 100 or d >= 200 for d in days):
            raise SystemExit("the protocol study runs on validation days (100-199) only")
        compute([name], days, list(range(DRAWS)), out=args.raw, extra=extra, progress=print)
    done = [n for n in TASKS if (args.raw / f"{n}.json").is_file()]
    settings = {"plan_draws": list(PLAN_DRAWS), "search": SEARCH.__dict__, "draws": DRAWS,
                "do_no_harm_room_pct": DO_NO_HARM_ROOM_PCT, "targets": {"diff_pct": TARGET_DIFF_PCT, "score": TARGET_SCORE}}
    result = {**settings, "tasks": {**shipped_tasks(settings), **{n: summary(n, load(n, args.raw)[0]) for n in done}}}
    files.write_json(args.out, result)
    if args.write:
        files.write_json(SHIPPED, result)
        ladder(result, FIGURE)
    if args.freeze:
        import datetime

        old = json.loads(PROTOCOL.read_text()) if PROTOCOL.exists() else None
        proto = freeze(result, datetime.date.today().isoformat(), old)
        files.write_json(PROTOCOL, proto)
        files.write_text(PAGE, page(proto, result))
        added = sorted(set(proto["tasks"]) - set(old["tasks"] if old else ()))
        print(f"{PROTOCOL}: test days {proto['test_days']} x {proto['test_draws']} draws; tasks frozen now: {added}")
    for n, row in result["tasks"].items():
        print(f"{n:16s} best {row['best_classical']:16s} room {row['plan_room_pct']:6.2f} % {row['plan_room_pct_ci95']} "
              f"causal {row['causal_room_pct']:6.2f} % {row['causal_room_pct_ci95']} -> {row['scored_as']}")


if __name__ == "__main__":
    main()
