"""A failed trial's summary is JSON any parser reads: null for what was not measured, and why beside it."""
from __future__ import annotations

import json
import math

import numpy as np

from styleg1_bringup.jsonio import NOT_MEASURED, finite_json, write_json


def test_non_finite_values_become_null_with_the_reason_beside_them(tmp_path):
    summary = {"success": False, "tracking_error": float("nan"), "timings": {"track_s": 1.5, "report_s": math.inf},
               "errors": [np.float64("nan"), 0.5], "n": np.int64(3)}
    write_json(tmp_path / "s.json", summary, reasons={"tracking_error": "the trial did not track"})
    text = (tmp_path / "s.json").read_text()
    assert ": NaN" not in text and ": Infinity" not in text
    back = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))  # strict parse
    assert back["tracking_error"] is None and back["tracking_error_null_because"] == "the trial did not track"
    assert back["timings"]["report_s"] is None and back["timings"]["report_s_null_because"] == NOT_MEASURED
    assert back["errors"] == [None, 0.5] and back["n"] == 3 and back["timings"]["track_s"] == 1.5


def test_a_finite_document_is_unchanged():
    doc = {"a": 1.0, "b": [1, 2, {"c": "x"}], "d": None}
    assert json.loads(finite_json(doc)) == doc
