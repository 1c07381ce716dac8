"""The comparison baselines (Motion Puzzle, MotionDiffuse): losses learn, trainers resume and export, the bundles
load (weights_only), generate finite motion through the evaluation's generate_set, and refuse bad checkpoints."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from gen_helpers import overfit, synthetic_features, write_tiny_checkpoints
from style_gen_node.baselines import MOTION_DIFFUSE_FILE, MOTION_PUZZLE_FILE, MotionDiffuseBundle, MotionPuzzleBundle
from style_gen_node.models import motion_diffuse as MD
from style_gen_node.models import motion_puzzle as MP
from style_gen_node.pipeline import NotTrained, save_checkpoint
from training.baselines.train_motion_puzzle import puzzle_loss

torch.set_num_threads(1)


def _fixed(B=4, T=48, seed=0):
    return torch.stack([torch.as_tensor(synthetic_features(T, seed + s), dtype=torch.float32) for s in range(B)])




def test_part_columns_partition_the_features():
    cols = MP.part_columns()
    assert [len(c) for c in cols] == [67, 96, 100]
    assert sorted(np.concatenate(cols).tolist()) == list(range(263))
    torso, arms, legs = (set(c.tolist()) for c in cols)
    assert {0, 1, 2, 3, 193, 194, 195} <= torso and {259, 260, 261, 262} <= legs
    assert set(range(4 + 3 * 15, 4 + 3 * 16)) <= arms  # ric of joint 16, the left shoulder


def test_motion_puzzle_shapes_parts_and_intensity():
    torch.manual_seed(0)
    m = MP.MotionPuzzle(MP.SIZES["tiny"]).eval()
    x, ex = torch.randn(2, 37, 263), torch.randn(2, 50, 263)
    assert m(x, ex).shape == (2, 37, 263) and m.style_codes(ex).shape == (2, 3, 8)
    for blk in m.modules():  # make AdaIN depend on the codes (zero-initialised)
        if isinstance(blk, MP.PartAdaIN):
            for lin in blk.affine:
                torch.nn.init.normal_(lin.weight, std=0.5)
    codes = m.style_codes(ex)
    own = m.style_codes(x)
    assert torch.allclose(m.transfer(x, codes, 0.0), m(x, codes=own), atol=1e-5)  # lambda 0: the content's style
    assert torch.allclose(m.transfer(x, codes.flatten(1), 1.0), m(x, ex), atol=1e-5)
    # changing only the legs' code changes only through the decoder's shared convs, and the legs' head most
    c2 = codes.clone()
    c2[:, 2] += 3.0
    d = (m(x, codes=c2) - m(x, codes=codes)).abs().mean(1)[0]
    cols = MP.part_columns()
    assert d[cols[2]].mean() > d[cols[1]].mean()


def test_motion_puzzle_loss_learns_a_fixed_batch():
    torch.manual_seed(0)
    m = MP.MotionPuzzle(MP.SIZES["tiny"])
    a, b = _fixed(seed=0), _fixed(seed=10)
    mean, std = torch.zeros(263), torch.ones(263)
    sa, sb = torch.tensor([0, 0, 1, 1]), torch.tensor([2, 2, 3, 3])
    losses = overfit(lambda: puzzle_loss(m, a, b, mean, std, sa, sb)[0], m.parameters(), steps=30)
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5]), losses


@pytest.mark.parametrize("prediction", ["x0", "eps"])
def test_motion_diffuse_loss_learns_and_guidance_branches(prediction):
    torch.manual_seed(0)
    cfg = MD.MotionDiffuseConfig(**{**MD.SIZES["tiny"].__dict__, "contents": ["run", "walk"], "styles": ["proud", "sad"],
                                    "prediction": prediction})
    m = MD.MotionDiffuse(cfg)
    sched = cfg.schedule()
    x = _fixed(T=30) / 0.1
    mask = torch.ones(4, 30, dtype=torch.bool)
    mask[2:, 20:] = False
    cond = torch.tensor([[1, 1], [2, 2], [1, 2], [2, 1]])
    t = torch.tensor([10, 200, 500, 900])
    losses = overfit(lambda: MD.diffusion_loss(m, sched, x, mask, cond, torch.Generator().manual_seed(0), t=t,
                                                drop=False), m.parameters(), steps=40)
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5]), losses
    # padding is not attended to: a padded row predicts like the unpadded one on its valid frames
    m.eval()
    tt = torch.tensor([300])
    full = m(x[2:3, :20], tt, cond[2:3])
    padded = m(x[2:3], tt, cond[2:3], mask[2:3])
    assert torch.allclose(full, padded[:, :20], atol=1e-5) and padded[:, 20:].abs().max() == 0
    assert m.tokens("walk", "sad") == (2, 2)
    with pytest.raises(ValueError, match="vocabulary"):
        m.tokens("dance", "sad")
    dropped = m.drop_labels(cond.repeat(200, 1), torch.Generator().manual_seed(0))
    assert 0.05 < (dropped == MD.NULL).float().mean() < 0.15  # p_drop 0.1 per label
    a = m.sample(cond[:1], 12, guidance=0.0, steps=3, seed=1)
    b = m.sample(cond[:1], 12, guidance=2.5, steps=3, seed=1)
    assert a.shape == b.shape == (1, 12, 263) and torch.isfinite(b).all()
    assert torch.equal(b, m.sample(cond[:1], 12, guidance=2.5, steps=3, seed=1))  # seeded
    # the epsilon and x0 of a prediction are consistent with x_t = sqrt(ab) x0 + sqrt(1 - ab) eps
    xt, tt = torch.randn(2, 12, 263), torch.tensor([5, 700])
    eps, x0 = m.eps_and_x0(xt, tt, cond[:2], sched)
    ab = sched.alpha_bar(tt).view(-1, 1, 1)
    assert torch.allclose(ab.sqrt() * x0 + (1 - ab).sqrt() * eps, xt, atol=1e-4)


@pytest.fixture(scope="module")
def index(shared_data):
    from training.generator import common as C

    return C.load_index(str(shared_data), 0)


def test_trainers_resume_export_and_bundles_generate(tmp_path, index):
    from training.baselines import train_motion_diffuse, train_motion_puzzle
    from training.generator.protocol import generate_set, select_actions

    out = write_tiny_checkpoints(tmp_path / "m", trained=True, library=False)
    common = ["--size", "tiny", "--out", str(out), "--log-every", "1", "--save-every", "2", "--val-every", "2",
              "--export-every", "2", "--batch", "4"]
    for mod, name in ((train_motion_puzzle, "mp"), (train_motion_diffuse, "md")):
        sd = ["--state-dir", str(tmp_path / name)]
        assert mod.main(common + sd + ["--steps", "2"], index=index) == 0
        assert mod.main(common + sd + ["--steps", "3"], index=index) == 0  # resumed: continues at step 2
        with open(tmp_path / name / "curves.csv") as fh:
            assert [int(r["step"]) for r in csv.DictReader(fh)] == [1, 2, 3]
        assert torch.load(tmp_path / name / "last.pt", weights_only=True)["step"] == 3
        with pytest.raises(SystemExit, match="does not fit"):  # a state of another size
            mod.main(["--size", "default", "--out", str(out), "--steps", "4"] + sd, index=index)

    vae_uid = torch.load(out / "vae.pt", weights_only=True)["uid"]
    for f, kind in ((MOTION_PUZZLE_FILE, "motion_puzzle"), (MOTION_DIFFUSE_FILE, "motion_diffuse")):
        ck = torch.load(out / f, weights_only=True)
        assert ck["kind"] == kind and ck["trained"] and ck["vae_uid"] == vae_uid and ck["meta"]["steps"] == 3
        assert all(v.dtype == torch.float16 for v in ck["state_dict"].values() if v.is_floating_point())
        assert ck["meta"]["data"]["split"] == "train" and ck["meta"]["data"]["train_clips"] == len(index.clips("train"))
    assert torch.load(out / MOTION_DIFFUSE_FILE, weights_only=True)["config"]["styles"] == \
        sorted({c.style for c in index.clips("train")})

    mp, md = MotionPuzzleBundle.load(out), MotionDiffuseBundle.load(out)
    assert mp.trained and md.trained and mp.library is None and mp.max_frames == md.max_frames == 200
    actions = select_actions(index, 2, seed=0, split="val")
    for bundle, embed in ((mp, None), (md, lambda a: md.label_condition(a.content_label, a.target_style)[0])):
        gen = generate_set(bundle, index, actions, 1.0, 4, embed=embed)
        for a, g in zip(actions, gen):
            assert g["features"].shape == (a.frames, 263) and g["joints"].shape == (a.frames, 22, 3)
            assert np.isfinite(g["features"]).all() and np.isfinite(g["joints"]).all()
    x = mp.normalize(index.data(actions[0].content).features[:40])[None].repeat(2, 1, 1)
    emb = mp.style_embedding(mp.normalize(index.data(actions[0].exemplar).features))
    f, j = mp.stylize(x, emb[None].repeat(2, 1), lam=0.5)
    assert f.shape == (2, 40, 263) and j.shape == (2, 40, 22, 3) and torch.isfinite(j).all()
    cond = md.label_condition([actions[0].content_label] * 2, ["old", actions[0].target_style])  # raw synonym too
    assert cond.shape == (2, 2) and md.label_condition("walk", "proud").shape == (1, 2)
    f, j = md.stylize(x, cond, lam=1.0, seed=3, steps=3)
    assert f.shape == (2, 40, 263) and j.shape == (2, 40, 22, 3) and torch.isfinite(f).all()
    f1, _ = md.stylize(x, cond[:1], lam=1.0, seed=3, steps=3)  # one pair serves every row
    assert f1.shape == (2, 40, 263)
    with pytest.raises(NotImplementedError, match="label_condition"):
        md.style_embedding(x[0])
    with pytest.raises(ValueError, match="label condition"):
        md.stylize(x, torch.randn(2, 16))
    with pytest.raises(ValueError, match="label condition"):
        md.stylize(x, torch.ones(3, 2, dtype=torch.int64))
    with pytest.raises(ValueError, match="vocabulary"):
        md.label_condition("moonwalk", "proud")


def test_missing_or_mismatched_checkpoints_raise_not_trained(tmp_path):
    d = write_tiny_checkpoints(tmp_path / "m", trained=True, library=False)
    for cls in (MotionPuzzleBundle, MotionDiffuseBundle):
        with pytest.raises(NotTrained, match=r"missing.*train it: python -m training\.baselines"):
            cls.load(d)
    m = MP.MotionPuzzle(MP.SIZES["tiny"])
    from style_gen_node.models.common import checkpoint_payload

    save_checkpoint(d / MOTION_PUZZLE_FILE, checkpoint_payload("motion_puzzle", m, m.cfg, True, uid="x", vae_uid="other"))
    with pytest.raises(NotTrained, match="another VAE"):
        MotionPuzzleBundle.load(d)
    vu = torch.load(d / "vae.pt", weights_only=True)["uid"]
    save_checkpoint(d / MOTION_PUZZLE_FILE, checkpoint_payload("motion_puzzle", m, m.cfg, False, uid="x", vae_uid=vu))
    b = MotionPuzzleBundle.load(d)
    assert not b.trained and b.info["untrained"] == ["motion_puzzle"]
    ck = torch.load(d / MOTION_PUZZLE_FILE, weights_only=True)
    ck["config"]["hidden"] = 48  # weights of another size
    save_checkpoint(d / MOTION_PUZZLE_FILE, ck)
    with pytest.raises(NotTrained, match="does not fit"):
        MotionPuzzleBundle.load(d)
    save_checkpoint(d / MOTION_DIFFUSE_FILE, ck)  # a checkpoint of the other kind
    with pytest.raises(NotTrained, match="not a motion_diffuse checkpoint"):
        MotionDiffuseBundle.load(d)
    (d / "vae.pt").unlink()
    with pytest.raises(NotTrained, match="vae.pt missing"):
        MotionPuzzleBundle.load(d)


def test_the_service_serves_the_shipped_baselines_and_refuses_what_they_cannot_do():
    """model:=motion_puzzle / motion_diffuse through the same service: library ids served, the label-conditioned
    baseline refuses exemplars and blends with a message, a live change needs the proposed model's latent."""
    from style_gen_node.service import ChangeRequest, GeneratorService, Request

    for model, ok_style in (("motion_puzzle", "proud*0.5 + sad*0.5"), ("motion_diffuse", "tired")):
        s = GeneratorService.from_model_dir(model=model)
        assert s.not_trained is None, s.not_trained  # the repository ships both
        r = s.handle(Request("walk", ok_style, 1.0, 0, duration_s=2.0))
        assert r.success and r.positions.shape == (40, 22, 3) and np.isfinite(r.positions).all(), r.message
        assert model.split("_")[1].lower() in r.message.lower().replace("-", ""), r.message
        c = s.change(ChangeRequest(r.motion_id, 10, 0.5))
        assert not c.success and "needs the proposed model" in c.message
    bad = s.handle(Request("walk", "proud*0.5 + sad*0.5", 1.0, 0))
    assert not bad.success and "conditioned on content and style labels" in bad.message
    with pytest.raises(ValueError, match="expected one of"):
        GeneratorService.from_model_dir(model="nope")
