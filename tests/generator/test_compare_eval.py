"""The comparison table (issue 20, training.generator.compare_eval) end to end on a tiny protocol: the shipped full
model and Motion Puzzle-style baseline on 2 dataset-2 walking actions, each retargeted and tracked once; every row
scored on the same actions, the paired account written, the cache reused by a second run."""
from __future__ import annotations

import json

import numpy as np


def test_the_comparison_runs_scores_every_row_and_reuses_its_cache(shared_data, tmp_path):
    from training.generator import compare_eval as CE

    argv = ["--rows", "full", "motion_puzzle", "--actions", "2", "--rollouts", "1", "--frames", "40",
            "--workers", "1", "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "cmp.json")]
    assert CE.main(argv) == 0
    out = json.loads((tmp_path / "cmp.json").read_text())
    assert [r["name"] for r in out["rows"]] == ["full", "motion_puzzle"] and out["actions"] == 2
    for r in out["rows"]:
        assert len(r["per_action_sr"]) == 2 and 0.0 <= r["SR"] <= 1.0
        assert np.isfinite(r["FMD"]) and 0.0 <= r["SRA"] <= 1.0 and "SRA_judge2" in r
        assert r["checkpoint"].startswith(r["name"] + "-")  # the cache is keyed by the checkpoint
    md = (tmp_path / "cmp.md").read_text()
    assert "| motion_puzzle (λ 1) — Motion Puzzle |" in md and "[67.1 %]" in md  # the paper's figure beside ours
    assert "| motion_puzzle | " in md.split("## Paired")[1]
    cached = sorted(p.name for p in (tmp_path / "cache").rglob("*.json"))
    assert CE.main(argv) == 0  # everything from the cache: nothing is generated or tracked again
    assert sorted(p.name for p in (tmp_path / "cache").rglob("*.json")) == cached
    assert json.loads((tmp_path / "cmp.json").read_text())["rows"][0]["SR"] == out["rows"][0]["SR"]
