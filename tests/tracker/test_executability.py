"""Auto lambda: the search over the grid and the refusals it reports; the predictor's verdict on real references
(real simulator rollouts of the shipped tracker). The ROS path (the trial director's /trial/generate) is
tests/test_demo_options.py."""
from __future__ import annotations

import math

import pytest

from tracker_node.executability import IntensityChoice, IntensityConfig, choose_intensity


class _Predictor:
    def __init__(self, table):
        self.table, self.asked = table, []

    def predict(self, ref, rollouts=None):
        self.asked.append(ref)
        return self.table[ref], []


def test_the_search_goes_down_the_grid_and_reports_every_candidate():
    made = []

    def make_reference(lam):
        made.append(lam)
        return (None, "self-collision") if lam == 1.0 else (lam, "")

    pred = _Predictor({0.75: 0.5, 0.5: 1.0, 0.25: 1.0, 0.0: 1.0})
    c = choose_intensity(make_reference, pred, 1.0, IntensityConfig(min_success=0.95))
    assert isinstance(c, IntensityChoice) and c.lam == 0.5 and c.predicted == 1.0
    assert made == [1.0, 0.75, 0.5]  # stops at the first that passes
    rep = c.report()
    assert rep[0] == "lambda 1: refused: self-collision" and "50 % < 95 %" in rep[1] and rep[2].startswith("lambda 0.5: chosen")


def test_nothing_executable_and_bad_bounds():
    c = choose_intensity(lambda lam: (lam, ""), _Predictor({v: 0.0 for v in (2.0, 1.5, 1.0, 0.5, 0.0)}), 2.0)
    assert c.lam is None and math.isnan(c.predicted) and len(c.tried) == 5
    one = choose_intensity(lambda lam: (lam, ""), _Predictor({0.0: 1.0}), 0.0)
    assert one.lam == 0.0 and len(one.tried) == 1  # lambda_max 0: one candidate, not five
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="min_success"):
            choose_intensity(lambda lam: (lam, ""), _Predictor({}), 1.0, IntensityConfig(min_success=bad))


def test_the_predictor_rolls_a_generated_walk_out_in_the_simulator():
    """The predictor's rollouts are real: a generated walk (lambda 0) is predicted to succeed, and in every rollout the
    simulated pelvis went where the reference's went (displacement ratio within 0.5-1.5, not a robot standing)."""
    import numpy as np

    from g1_sim_bridge.sim import G1Sim
    from human_motion.bvh import rep103_to_generator
    from retarget_node.core import retarget_generated_why
    from style_gen_node.service import GeneratorService, Request
    from styleg1_common.paths import deployed_tracker_policy
    from tracker_node.executability import ExecutabilityPredictor

    s = GeneratorService.from_model_dir()
    assert not s.not_trained, s.not_trained  # the repository ships the checkpoints
    r = s.handle(Request("walk", "proud", 0.0, 0, 0, 3.0))
    assert r.success, r.message
    ref, why = retarget_generated_why(rep103_to_generator(np.asarray(r.positions, dtype=np.float64)), "walk-l0", 20.0)
    assert ref is not None, why
    p, res = ExecutabilityPredictor(G1Sim(), deployed_tracker_policy(), rollouts=2).predict(ref)
    assert p == 1.0 and len(res) == 2, [x["reason"] for x in res]
    for x in res:
        assert x["path"]["reference_displacement_m"] > 1.0, x["path"]
        assert 0.5 < x["path"]["displacement_ratio"] < 1.5, x["path"]
