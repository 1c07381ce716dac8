"""Evaluation network: shipped checkpoint (weights_only, size, recorded test accuracy), FMD, tiny training."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from human_motion import dataset as D
from human_motion import labels as L
from training import datasets as TD
from human_motion import eval_nets as E

REPO_ROOT = Path(__file__).resolve().parents[2]
EVAL_DIR = REPO_ROOT / "models" / "eval"
CKPT = EVAL_DIR / "motion_eval_net.pt"
CARD = REPO_ROOT / "models" / "MODELS.md"
TOL = 0.01  # re-evaluation is deterministic; allow float noise across machines


@pytest.fixture(scope="module")
def shipped() -> tuple[E.MotionEvalNet, dict, dict]:
    if not CKPT.is_file():
        pytest.fail(f"{CKPT} missing: run python -m training.eval_classifiers --out models/eval")
    model, ck = E.load_eval_net(CKPT)
    metrics = json.loads((EVAL_DIR / "metrics.json").read_text())
    return model, ck, metrics


def test_checkpoint_is_small_and_loads_weights_only(shipped):
    assert CKPT.stat().st_size < 4_000_000
    raw = torch.load(str(CKPT), map_location="cpu", weights_only=True)
    assert raw["format"] == E.CHECKPOINT_FORMAT
    assert raw["styles"] == list(L.STYLES) and raw["contents"] == list(L.CONTENTS)
    model, ck, _ = shipped
    assert not any(p.requires_grad for p in model.parameters()) and not model.training


def test_recorded_test_accuracy_reproduces(shipped, shared_data):
    model, ck, metrics = shipped
    index = D.MotionIndex.build(shared_data, seed=ck["meta"]["seed"])
    assert index.record()["sha1"] == ck["meta"]["split_sha1"] == metrics["split_sha1"]
    ds = TD.MotionWindowDataset(index, "test", window=ck["meta"]["window"], stride=ck["meta"]["stride"])
    out = E.score_clips(model, [index.data(c).features for c in ds.clips], ds.window, ds.stride)
    styles = np.array([c.style_id for c in ds.clips])
    contents = np.array([c.content_id for c in ds.clips])
    got = {
        "style_clip": E.accuracy(out["style_logits"], styles),
        "content_clip": E.accuracy(out["content_logits"], contents),
        "style_win": E.accuracy(out["win_style_logits"], styles[out["win_clip"]]),
        "content_win": E.accuracy(out["win_content_logits"], contents[out["win_clip"]]),
    }
    for k, v in got.items():
        assert abs(v - metrics["test"][k]) <= TOL, (k, v, metrics["test"][k])
        assert abs(v - ck["meta"][f"test_{k}"]) <= TOL
    # the models card quotes the same numbers
    card = CARD.read_text()
    for head in ("style", "content"):
        row = re.search(rf"\| {head} \(\d+ classes in test\) \| ([\d.]+) % \| ([\d.]+) % \|", card)
        assert row, f"no {head} row in {CARD}"
        assert abs(float(row.group(1)) / 100 - got[f"{head}_win"]) <= TOL
        assert abs(float(row.group(2)) / 100 - got[f"{head}_clip"]) <= TOL
    # generation_scores on real clips with their own labels is the classifier accuracy
    sc = E.generation_scores(model, [index.data(c).features for c in ds.clips[:20]], styles[:20], styles[:20],
                             contents[:20])
    assert sc["SRA"] == sc["SRA_content_style"] == pytest.approx(E.accuracy(out["style_logits"][:20], styles[:20]))
    assert sc["embedding"].shape == (20, 256)


def test_fmd_zero_for_same_set_and_grows_with_shift():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(400, 16))
    assert E.fmd(a, a) == pytest.approx(0.0, abs=1e-6)
    d = [E.fmd(a, a + s) for s in (0.1, 0.5, 1.0)]
    assert d[0] < d[1] < d[2]
    assert d[2] == pytest.approx(16.0, rel=1e-6)  # mean shift only: ||1||^2 over 16 dims
    # closed form for 1-D Gaussians: (m1 - m2)^2 + (s1 - s2)^2
    assert E.frechet_distance(np.array([1.0]), np.array([[4.0]]), np.array([0.0]), np.array([[1.0]])) == pytest.approx(2.0)
    assert E.fmd(a, 2 * a) > 1.0  # scale change
    with pytest.raises(ValueError):
        E.fmd(a, a[:, :3])
    with pytest.raises(ValueError):
        E.fmd(a[:1], a)


def test_network_is_differentiable_through_J():
    model = E.MotionEvalNet(len(L.STYLES), len(L.CONTENTS), hidden=16, layers=2)
    x = torch.randn(2, 30, 263, requires_grad=True) * 0.01
    mask = torch.ones(2, 30, dtype=torch.bool)
    mask[1, 20:] = False
    out = model(x, mask)
    assert out["embedding"].shape == (2, 256)
    out["style_logits"].sum().backward()
    # padding is ignored: changing padded frames does not change the output
    y = x.detach().clone()
    y[1, 20:] += 5.0
    model.eval()
    torch.testing.assert_close(model(x.detach(), mask)["embedding"][1], model(y, mask)["embedding"][1])
    with pytest.raises(FileNotFoundError):
        E.load_eval_net("/nonexistent/net.pt")


def test_training_script_tiny_and_resumes(tmp_path, shared_data, capsys):
    from training import eval_classifiers as T
    args = ["--out", str(tmp_path / "out"), "--state-dir", str(tmp_path / "state"), "--data", str(shared_data),
            "--limit-clips", "10", "--samples-per-epoch", "64", "--batch", "32", "--hidden", "16", "--layers", "2",
            "--patience", "5"]
    m1 = T.main(args + ["--epochs", "1"])
    assert m1["epochs_run"] == 1
    for f in ("motion_eval_net.pt", "metrics.json", "curves.csv", "curves.png", "split.json"):
        assert (tmp_path / "out" / f).stat().st_size > 0
    m2 = T.main(args + ["--epochs", "2"])
    assert "resumed" in capsys.readouterr().out and m2["epochs_run"] == 2
    model, ck = E.load_eval_net(tmp_path / "out" / "motion_eval_net.pt")
    assert ck["config"]["hidden"] == 16


def test_second_judge_is_another_architecture_and_round_trips(tmp_path, shared_data):
    """The GRU judge trains through the same script and loads through the same loader as the conv net."""
    from training import eval_classifiers as T

    T.main(["--arch", "gru", "--out", str(tmp_path / "gru"), "--state-dir", str(tmp_path / "state"), "--data",
            str(shared_data), "--limit-clips", "10", "--samples-per-epoch", "64", "--batch", "32", "--hidden", "16",
            "--layers", "1", "--epochs", "1"])
    model, ck = E.load_eval_net(tmp_path / "gru" / "motion_eval_net.pt")
    assert isinstance(model, E.MotionEvalGRU) and ck["config"]["arch"] == "gru"
    assert not any(isinstance(m, torch.nn.Conv1d) for m in model.modules())
    x = torch.randn(3, 60, 263)
    a, b = model(x), model(x)
    assert a["style_logits"].shape == (3, len(L.STYLES)) and a["embedding"].shape == (3, 256)
    torch.testing.assert_close(a["embedding"], b["embedding"])  # eval mode: deterministic


def test_judge_table_reports_each_data_set_and_split(shipped, shared_data):
    """The per-data-set ceiling every SRA is read beside (training/generator/judges.py)."""
    from training.generator.judges import judge_table, markdown

    model, ck, _ = shipped
    index = D.MotionIndex.build(shared_data, seed=ck["meta"]["seed"])
    rows = judge_table(model, index, splits=("test",))
    by = {r["dataset"]: r for r in rows}
    assert set(by) == {"dataset-1", "dataset-2"} and all(r["split"] == "test" for r in rows)
    # dataset-2 has many takes per style: the judge recognises its real test clips; dataset-1 (one take per
    # style and content) is the weak part, which is why SRA is reported per data set
    assert by["dataset-2"]["style_accuracy"] >= 0.95 > by["dataset-1"]["style_accuracy"]
    assert "| dataset-1 | test |" in markdown(rows)


def test_mirroring_swaps_sides_and_side_labels_and_is_an_involution():
    import torch

    import human_motion.labels as L
    from human_motion.skeleton import SMPL22_JOINT_NAMES as N, mirror_label, mirror_permutation
    from training.eval_classifiers import mirror_windows

    p = mirror_permutation()
    assert N[p[N.index("left_wrist")]] == "right_wrist" and p[N.index("head")] == N.index("head")
    assert mirror_label("walk-turn-left") == "walk-turn-right" and mirror_label("bow") == "bow"
    x = torch.randn(6, 8, 66)
    c = torch.tensor([L.CONTENTS.index(n) for n in ("walk-left", "walk-right", "bow", "walk", "wave-left-hand", "run")])
    y, cy = mirror_windows(x, c, 1.0, list(L.CONTENTS))
    assert [L.CONTENTS[i] for i in cy] == ["walk-right", "walk-left", "bow", "walk", "wave-right-hand", "run"]
    j, k = x.reshape(6, 8, 22, 3), y.reshape(6, 8, 22, 3)
    assert torch.equal(k[..., N.index("right_hip"), 0], -j[..., N.index("left_hip"), 0])
    assert torch.equal(k[..., N.index("right_hip"), 1:], j[..., N.index("left_hip"), 1:])
    z, cz = mirror_windows(y, cy, 1.0, list(L.CONTENTS))
    assert torch.equal(z, x) and torch.equal(cz, c)
    u, cu = mirror_windows(x, c, 0.0, list(L.CONTENTS))
    assert torch.equal(u, x) and torch.equal(cu, c)
