"""Auto lambda: the search over the grid, the refusals it reports, and the service's end-to-end answer with the
shipped generator and tracker (the predictor's rollouts are real simulator rollouts)."""
from __future__ import annotations

import math

import pytest

from style_gen_node.intensity import IntensityChoice, IntensityConfig, choose_intensity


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


def test_the_service_chooses_an_executable_intensity():
    from style_gen_node.service import GeneratorService, Request

    s = GeneratorService.from_model_dir()
    assert not s.not_trained, s.not_trained  # the repository ships the checkpoints
    r = s.handle(Request("walk", "proud", 1.0, 0, 0, 3.0, "", True, 0.9))
    assert r.success, r.message
    assert 0.0 <= r.style_intensity <= 1.0 and r.predicted_success >= 0.9 and r.intensity_trials
    assert r.intensity_trials[-1].startswith(f"lambda {r.style_intensity:g}: chosen") and "auto lambda" in r.message
    # bad input for the new fields: a clear error, and the service keeps serving
    for req, needle in ((Request("walk", "proud", 1.0, 0, 0, 3.0, "", True, float("nan")), "min_success"),
                        (Request("walk", "proud", 1.0, 0, 0, 3.0, "", True, 1.5), "min_success"),
                        (Request("walk", "proud", 1.0, 0, 0, 3.0, "", False, 0.9), "auto_intensity")):
        bad = s.handle(req)
        assert not bad.success and needle in bad.message, bad.message
    assert s.handle(Request("walk", "proud", 0.5, 0, 0, 2.0)).success
