"""The probe behind the report's "What FMD measures": a real clip's round trip is the identity for the judge, the
blocks the judges do not read cannot move FMD, and a generated skeleton is measured as non-rigid."""
from __future__ import annotations

import json


def test_reextract_probe_on_four_actions(shared_data, tmp_path):
    from training.experiments.reextract_probe import main

    out = tmp_path / "probe.json"
    assert main(["--split", "val", "--actions", "4", "--sigmas", "1.0", "--data", str(shared_data),
                 "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert abs(r["real_contents_reextracted"] - r["real_contents"]) < 0.05 * r["real_contents"]
    for block in ("rot", "vel", "contact"):  # the judges read dims 0:67 only
        assert r["raw_with_reextracted_block"][block] == r["generated"]
        assert r["reextracted_with_raw_block"][block] == r["generated_reextracted"]
    assert r["bone_length_std_m"]["real"] < 1e-5 < r["bone_length_std_m"]["generated"]
    assert r["joint_shift_m"]["real"] < r["joint_shift_m"]["generated"]
