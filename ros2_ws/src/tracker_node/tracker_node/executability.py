"""Executable intensity ("auto lambda"): the strongest style, up to what the caller allows, that the robot can still
execute -- the tracker's own prediction of its success on a reference, and the search over lambda built on it.

The paper leaves lambda to the user and shows hardware success falling with it. The search (``choose_intensity``)
goes down a grid of the requested maximum (1, 0.75, 0.5, 0.25, 0 of it) and returns the first lambda whose G1
reference passes the retargeter's feasibility filter and whose predicted tracking success is at least the caller's
bound. It knows nothing of how a reference is made: the caller passes ``make_reference(lam)`` (the trial director
asks the generator and the retargeter; ``training.generator.auto_lambda_eval`` calls their cores). The predictor is
measured, not learned: ``rollouts`` seeded rollouts of the shipped tracking policy on that reference in the simulator
core at 1 kHz, with the bridge's domain randomisation and pushes (``tracker_node.offline``, the tracker evaluation's
own rollout), on seeds of its own (the evaluation's are others).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

GRID = (1.0, 0.75, 0.5, 0.25, 0.0)
PREDICTOR_SEED = 500_000  # the predictor's rollouts never share a seed with an evaluation's (0, 1000 i + k)


@dataclass(frozen=True)
class IntensityConfig:
    min_success: float = 0.95
    rollouts: int = 4
    grid: tuple[float, ...] = GRID


@dataclass
class IntensityChoice:
    lam: float | None                       # None: nothing on the grid passed
    predicted: float                        # predicted success of the chosen motion (nan when none)
    tried: list[dict] = field(default_factory=list)  # every candidate: lam, feasible, predicted, verdict

    def report(self) -> list[str]:
        return [f"lambda {t['lam']:g}: {t['verdict']}" for t in self.tried]


class ExecutabilityPredictor:
    """Tracking success of a reference, predicted by seeded rollouts of the shipped policy on ``sim`` (a
    ``g1_sim_bridge.sim.G1Sim`` of the caller's own: the tracker knows no simulator package)."""

    def __init__(self, sim, policy: Path | None, rollouts: int = 4):
        from .controller import TrackingController

        self.sim = sim
        self.ctl = TrackingController.from_checkpoint(Path(policy) if policy else None)
        self.rollouts = int(rollouts)

    def predict(self, ref, rollouts: int | None = None) -> tuple[float, list[dict]]:
        from .offline import run_rollout

        n = int(rollouts or self.rollouts)
        res = [run_rollout(self.sim, self.ctl, ref, PREDICTOR_SEED + k) for k in range(n)]
        return float(np.mean([r["success"] for r in res])), res


def choose_intensity(make_reference: Callable[[float], tuple[object | None, str]], predictor: ExecutabilityPredictor,
                     lam_max: float, cfg: IntensityConfig = IntensityConfig()) -> IntensityChoice:
    """``make_reference(lam)`` -> (G1 reference, "") or (None, why it is not executable)."""
    if not 0.0 < cfg.min_success <= 1.0:
        raise ValueError(f"min_success {cfg.min_success} must be in (0, 1]")
    choice = IntensityChoice(None, float("nan"))
    for frac in cfg.grid:
        lam = round(lam_max * frac, 6)
        if any(t["lam"] == lam for t in choice.tried):
            continue  # (lam_max 0: one candidate)
        ref, why = make_reference(lam)
        if ref is None:
            choice.tried.append({"lam": lam, "feasible": False, "predicted": None, "verdict": f"refused: {why}"})
            continue
        p, _ = predictor.predict(ref, cfg.rollouts)
        ok = p >= cfg.min_success
        choice.tried.append({"lam": lam, "feasible": True, "predicted": p,
                             "verdict": (f"chosen: predicted success {100 * p:.0f} % >= {100 * cfg.min_success:.0f} %"
                                         if ok else f"refused: predicted success {100 * p:.0f} % < "
                                                    f"{100 * cfg.min_success:.0f} % ({cfg.rollouts} rollouts)")})
        if ok:
            choice.lam, choice.predicted = lam, p
            return choice
    return choice
