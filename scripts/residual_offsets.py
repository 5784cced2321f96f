"""How sharp is a classical controller's optimum? Its TTS with a constant green correction at every ramp.

    python scripts/residual_offsets.py [--task nominal] [--base hero-tuned] [--days 100-119]
                                       [--offsets -1,-0.5,0,0.5,1]

Runs :class:`agents.residual.ResidualActor` with a model that always answers the same correction
(s of green, added to the base controller's at every ramp and every cycle) on validation days,
and prints JSON: per offset the mean TTS (veh h per day) and its change against no correction (%).
docs/agents.md quotes it for ``hero-tuned`` on ``nominal``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from agents.evaluation import run_task
from agents.residual import BASE_ACTION, ResidualActor, ResidualSpec
from agents.rollout import Policy


class ConstantCorrection:
    """A stand-in for a trained residual model: the correction ``fraction`` (of the largest) everywhere."""

    def __init__(self, fraction: float, n_ramps: int):
        self.fraction, self.n_ramps = fraction, n_ramps

    def predict(self, obs, deterministic=True, **_):
        return np.full((obs.shape[0], self.n_ramps), self.fraction, np.float32), None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="nominal")
    parser.add_argument("--base", default="hero-tuned")
    parser.add_argument("--days", default="100-119", help="validation days, first-last")
    parser.add_argument("--offsets", default="-1,-0.5,0,0.5,1", help="corrections, s of green")
    args = parser.parse_args()
    first, last = (int(x) for x in args.days.split("-"))
    days = list(range(first, last + 1))
    spec = ResidualSpec(args.base)

    def policy(offset_s: float) -> Policy:
        def build(venv, seeds):
            model = ConstantCorrection(offset_s / spec.max_correction_s, venv.task.n_ramps)
            return ResidualActor(model, lambda o: o, venv, spec)
        return Policy(f"{args.base}{offset_s:+g}s", {"action": BASE_ACTION}, build)

    offsets = sorted({0.0, *(float(o) for o in args.offsets.split(","))})  # 0: the base itself, the change's reference
    tts = {o: float(np.mean([r["tts"] for r in run_task(policy(o), args.task, days)[0]])) for o in offsets}
    base = tts[0.0]
    print(json.dumps({"task": args.task, "base": args.base, "days": args.days,
                      "offsets": [{"correction_s": o, "tts_vehh": round(t, 1), "change_pct": round(100 * (t / base - 1), 2)}
                                  for o, t in tts.items()]}, indent=2))


if __name__ == "__main__":
    main()
