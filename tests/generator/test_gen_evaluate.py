"""The generation evaluation (training.generator.evaluate) on a tiny checkpoint set and the real test split."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from training.generator import evaluate as GE
from training.generator import protocol as GP
from training.generator import scores as GS


def test_evaluation_tables_are_computed_cached_and_reported(tiny_dir, tmp_path, shared_data):
    out = tmp_path / "eval"
    argv = ["--model-dir", str(tiny_dir), "--actions", "6", "--variants", "full", "--sweep", "0", "1", "--steps", "2",
            "--out", str(out), "--threads", "1", "--data", str(shared_data)]
    assert GE.main(argv) == 0
    rep = json.loads((out / "report.json").read_text())
    ref, rows, sweep = rep["reference"], rep["variants"], rep["sweep"]
    assert [r["name"] for r in rows] == ["full_g1"] and [r["guidance"] for r in sweep] == [0.0, 1.0]
    # the real content clips are what the evaluation network was trained to recognise: their content
    # accuracy is high, and they carry their own style, not the exemplar's
    assert ref["CRA"] >= 0.5
    assert ref["SRA"] <= 0.2 and ref["SRA_content_style"] >= 0.5
    # the scores are those of the cached generations: recomputed here from the stored features and joints
    # with the evaluation network, they agree exactly (a table that reported anything else would fail)
    from human_motion import eval_nets as E

    net, ck = E.load_eval_net("models/eval/motion_eval_net.pt")
    actions = [GP.Action(**a) for a in json.loads(next((out / "cache").rglob("actions.json")).read_text())]
    cache_dirs = {p.stem: p.parent for p in (out / "cache").rglob("*.npz")}
    for r in rows + sweep:
        z = np.load(cache_dirs[r["name"]] / f"{r['name']}.npz")
        feats = [z[f"f{i}"] for i in range(6)]
        joints = [z[f"j{i}"] for i in range(6)]
        k = GS.kinematic_scores(joints)
        for m in ("FSF", "A_pos", "J_pos", "contact_fraction"):
            assert r[m] == pytest.approx(k[m], rel=1e-9), (r["name"], m)
        styles, contents = list(ck["styles"]), list(ck["contents"])
        sc = E.generation_scores(net, feats, [styles.index(a.target_style) for a in actions],
                                 [styles.index(a.content_style) for a in actions],
                                 [contents.index(a.content_label) for a in actions])
        assert (r["SRA"], r["CRA"]) == (sc["SRA"], sc["CRA"]), r["name"]
        assert round(r["SRA"] * 6, 9) == int(round(r["SRA"] * 6)) and round(r["CRA"] * 6, 9) == int(round(r["CRA"] * 6))
        assert np.isfinite(r["FMD"]) and r["FMD"] > 0
    # lambda = 1 and the variant "full" at its evaluation guidance 1 are the same actions, noise and model
    assert rows[0]["FMD"] == sweep[1]["FMD"] and rows[0]["A_pos"] == sweep[1]["A_pos"]
    md = (out / "report.md").read_text()
    assert "| real content clip (no transfer) |" in md and "| λ = 0 |" in md and (out / "sweep.png").is_file()
    # resumable: a rerun reads the cached scores instead of generating again
    cached = sorted(p for p in (out / "cache").rglob("*.json") if p.name != "actions.json")
    stamps = [p.stat().st_mtime_ns for p in cached]
    assert GE.main(argv) == 0
    assert [p.stat().st_mtime_ns for p in cached] == stamps


def test_simulated_success_of_a_real_walk(shared_data, tmp_path):
    """The SR column's path: a walking motion (here a real test-split clip through J(.)) is retargeted and
    tracked by the shipped policy; a clip that is not walking-type is left out of the SR."""
    from human_motion import dataset as D
    from human_motion import features as F

    index = D.MotionIndex.build(shared_data, seed=0)
    clip = next(c for c in index.clips("test") if c.content == "walk")
    joints = F.recover_from_ric(torch.as_tensor(index.data(clip).features[:100])).numpy()
    a = GP.Action(clip.key, clip.key, "walk", clip.style, clip.style, 0, 100)
    other = GP.Action(clip.key, clip.key, "bow", clip.style, clip.style, 0, 100)
    r = GE.simulate([joints, joints], [a, other], GE.Path("models/tracker/walk_generalist/policy.pt"), 1,
                    tmp_path / "refs", workers=1)
    assert r["sim_motions"] == 1 and r["sim_rollouts"] == 1
    # one seeded rollout of a held-out real walk by the shipped policy: it completes (the evaluation is
    # deterministic for a seed), with the error of tracking
    assert r["SR"] == 1.0 and 0.0 < r["tracking_error"] < 0.04, r
    assert len(list((tmp_path / "refs").glob("*.npz"))) == 1


def test_vae_ceiling_of_the_shipped_vae(shared_data, capsys):
    """What the shipped VAE keeps of held-out clips, the bound on every denoiser that the models card states:
    style and content recognisable well above chance but not more than in the clips themselves, and the
    stance feet (the query-token VAE it replaced kept 1.5 % contact frames, real motion 54 %)."""
    from training.experiments import vae_ceiling

    assert vae_ceiling.main(["--data", str(shared_data), "--threads", "1"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    real, rec = out["real"], out["vae_reconstruction"]
    assert out["clips"] >= 50
    assert real["style_accuracy"] > 0.8 and real["content_accuracy"] > 0.7
    assert 0.5 < rec["style_accuracy"] <= real["style_accuracy"] + 0.05
    assert 0.5 < rec["content_accuracy"] <= real["content_accuracy"] + 0.05
    assert rec["contact_fraction"] > 0.3 and real["contact_fraction"] > 0.4
    assert 0.0 < rec["joint_error_m"] < 0.3


def test_paired_fsf_is_also_compared_where_both_clips_have_contacts(tmp_path):
    """A clip that never touches the floor has FSF 0 by construction; the paired table says so."""
    from human_motion.metrics import FEET

    T = 40
    rng = np.random.default_rng(0)
    base = rng.normal(0, 0.01, (T, 22, 3)).astype(np.float32) + np.array([0, 1.0, 0], np.float32)
    planted = base.copy()
    planted[:, list(FEET)] = np.array([0.1, 0.0, 0.0], np.float32)  # on the floor, still: contact pairs, no sliding
    sliding = planted.copy()
    sliding[:, list(FEET), 0] += np.linspace(0, 0.3, T)[:, None]  # on the floor, 7.7 mm per frame
    hovering = planted.copy()  # stamping, every other frame 30 cm up: contact frames but no contact pair
    hovering[:, list(FEET), 1] = np.where(np.arange(T)[:, None] % 2 == 0, 0.0, 0.3)
    a = {"j0": planted, "j1": planted}
    b = {"j0": sliding, "j1": hovering}
    np.savez(tmp_path / "a.npz", **a)
    np.savez(tmp_path / "b.npz", **b)
    p = GS.paired(tmp_path, "a", "b", 2)["FSF"]
    assert p["both_defined"] == 1  # action 1: the hovering clip has no contact pair
    assert p["lower_defined"] == 1 and p["mean_a_defined"] < p["mean_b_defined"]
    assert p["lower"] == 1 and p["equal"] == 1  # action 1: both 0
