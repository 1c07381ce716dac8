"""The blend measurement on the shipped generator (8 dataset-2 test actions, weights 0 and 1; the 64-action table
is in reports/evaluation/report.md): the style moves to the exemplar that carries the weight."""
from __future__ import annotations

import json


def test_blend_moves_the_style_towards_the_weighted_exemplar(tmp_path, shared_data):
    from training.generator import blend_eval

    out = tmp_path / "blends.json"
    assert blend_eval.main(["--actions", "8", "--weights", "0", "1", "--out", str(out)]) == 0
    r = {row["weight_A"]: row for row in json.loads(out.read_text())["rows"]}
    for k in (1, 2):  # both judges
        assert r[1.0][f"towards_A_judge{k}"] > r[0.0][f"towards_A_judge{k}"]
        assert r[0.0][f"towards_B_judge{k}"] > r[1.0][f"towards_B_judge{k}"]
