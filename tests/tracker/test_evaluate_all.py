"""The tracker table of `make evaluate` (training.evaluate_all.tracker_table) on one synthetic reference."""
from __future__ import annotations

import json


from training import evaluate_all as EA
from training.tracker.synthetic import synthetic_reference


def test_tracker_table_rows_for_every_variant(tmp_path):
    ref = synthetic_reference(2.0)
    f = tmp_path / "synthetic.npz"
    ref.save(f)
    rows = EA.tracker_table(tmp_path / "out", [f], [f], rollouts=1, workers=1)
    by = {r["variant"]: r for r in rows}
    assert set(by) == {"PD playback", *EA.TRACKER_VARIANTS}
    trained = ["PD playback"] + [n for n, p in EA.TRACKER_VARIANTS.items() if EA.is_trained(p)]
    assert "SP-original" in trained  # shipped
    for name in trained:
        for part in ("real", "stylized"):
            r = by[name][part]
            # a 2 s synthetic squat-and-swing that PD playback reproduces (training/tracker/synthetic.py): one
            # seeded rollout, which every shipped variant completes (measured: errors 0.006 PD, 0.017-0.036)
            assert r["rollouts"] == 1 and r["sim_success_rate"] == 1.0, (name, part, r)
            assert 0.0 < r["tracking_error"] < 0.05, (name, part, r)
    # the same reference and seed in both parts: the same result
    assert by["SP-original"]["real"]["tracking_error"] == by["SP-original"]["stylized"]["tracking_error"]
    missing = [n for n, p in EA.TRACKER_VARIANTS.items() if not EA.is_trained(p)]
    assert all("not trained" in by[n]["note"] for n in missing)
    # cached: a second call reads the stored results
    cached = sorted((tmp_path / "out" / "cache").rglob("*.json"))
    assert len(cached) == 2 * len(trained)
    stamps = [p.stat().st_mtime_ns for p in cached]
    EA.tracker_table(tmp_path / "out", [f], [f], rollouts=1, workers=1)
    assert [p.stat().st_mtime_ns for p in cached] == stamps


def test_a_cached_score_of_another_policy_is_computed_again(tmp_path, capsys):
    """Replacing a shipped policy must not leave its old success rate in the report (caches carry a hash)."""
    from training.tracker.evaluate import policy_fingerprint

    ref = synthetic_reference(2.0)
    f = tmp_path / "synthetic.npz"
    ref.save(f)
    EA.tracker_table(tmp_path / "out", [f], [], rollouts=1, workers=1)
    cache = tmp_path / "out" / "cache" / "tracker_r1" / "SP-original_real.json"
    r = json.loads(cache.read_text())
    first = dict(r)
    assert r["policy_sha"] == policy_fingerprint(EA.TRACKER_VARIANTS["SP-original"])
    assert policy_fingerprint(None) == "pd-playback" != r["policy_sha"]
    r["policy_sha"], r["sim_success_rate"] = "another-policy", -1.0
    cache.write_text(json.dumps(r))
    capsys.readouterr()
    rows = EA.tracker_table(tmp_path / "out", [f], [], rollouts=1, workers=1)
    assert "SP-original_real.json: computed with another policy" in capsys.readouterr().out
    by = {row["variant"]: row for row in rows}
    # recomputed, not the planted -1: the value the first call computed (deterministic for the seed)
    assert by["SP-original"]["real"]["sim_success_rate"] == first["sim_success_rate"] == 1.0
    assert json.loads(cache.read_text())["policy_sha"] == policy_fingerprint(EA.TRACKER_VARIANTS["SP-original"])


def test_judges_and_dataset2_sections_of_the_report(tmp_path, shared_data):
    """make evaluate's first part: the judges' ceilings and the dataset-2 protocol by both judges, cached per
    checkpoint (2 actions, one lambda, to keep it short)."""
    md = EA.judges_section(tmp_path)
    assert "| dataset-2 | test |" in "\n".join(md)
    j = json.loads((tmp_path / "judges.json").read_text())["judges"]
    assert {v["arch"] for v in j.values()} == {"conv", "gru"}  # both shipped judges
    runs = (("full", "denoiser.pt", (1.0,)),)
    md = EA.dataset2_section(tmp_path, 2, runs=runs)
    rows = [line for line in md if line.startswith("| full | 1 |")]
    assert len(rows) == 1 and rows[0].count("%") == 5, md  # SRA and leakage by both judges, CRA
    f = tmp_path / "dataset2" / "full_a2.json"
    stamp = f.stat().st_mtime_ns
    EA.dataset2_section(tmp_path, 2, runs=runs)
    assert f.stat().st_mtime_ns == stamp  # the same checkpoint: read from the cache
