"""Physics losses, overfit checks of each training loss, and the training scripts end to end (tiny)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from gen_helpers import overfit, synthetic_features, tiny_models
from style_gen_node.diffusion import NoiseSchedule
from human_motion.features import FeatureStats
from training.generator import physics as P
from training.generator.configs import VARIANTS
from training.generator.train_diffusion import Frozen, diffusion_loss
from training.generator.train_style_encoder import style_loss
from training.generator.train_vae import vae_loss

torch.set_num_threads(1)


def _walker(T: int = 40, slide: float = 0.0, sink: float = 0.0) -> torch.Tensor:
    """Joints (1, T, 22, 3): pelvis moving forward; the left foot joints planted at y=0, the right ones
    swinging. ``slide`` moves the planted foot by that many metres per frame, ``sink`` pushes it below ground."""
    q = torch.zeros(1, T, 22, 3)
    t = torch.arange(T, dtype=torch.float32)
    q[0, :, :, 2] = 0.02 * t[:, None]
    q[0, :, :, 1] = 1.0
    for j in (7, 10):  # left ankle, left foot: planted
        q[0, :, j, 2] = 0.3 + slide * t
        q[0, :, j, 1] = 0.05 if j == 7 else -sink
    for j in (8, 11):  # right: moving at 2 cm/frame
        q[0, :, j, 2] = 0.04 * t
        q[0, :, j, 1] = 0.1
    return q


def test_physics_losses_zero_for_planted_feet_positive_for_sliding():
    ref = _walker()
    assert P.contact_loss(ref, ref).item() == 0.0
    assert P.smoothness_loss(ref, ref).item() == 0.0
    slide = _walker(slide=0.01)
    assert P.contact_loss(slide, ref).item() > 0.003  # 2 of 4 foot joints slide 8 mm/frame above delta_v
    assert P.smoothness_loss(slide, ref).item() > 0
    sink = _walker(sink=0.02)
    assert P.contact_loss(sink, ref).item() == pytest.approx(0.019 / 4, rel=1e-4)  # one joint of four, 1.9 cm
    jitter = ref + 0.01 * torch.randn(ref.shape, generator=torch.Generator().manual_seed(0))
    assert P.smoothness_loss(jitter, ref).item() > 0.01
    # sliding within the stance tolerance (< delta_v per frame) is not penalised
    assert P.contact_loss(_walker(slide=0.001), ref).item() == 0.0
    # masked (padding) frames do not count
    mask = torch.ones(1, 40, dtype=torch.bool)
    mask[:, 20:] = False
    late = ref.clone()
    late[:, 25:, 10, 2] += 0.5
    assert P.contact_loss(late, ref, mask).item() == 0.0 and P.smoothness_loss(late, ref, mask).item() == 0.0
    ab = torch.tensor([0.9, 0.1])
    tt = torch.tensor([100, 800])
    assert torch.equal(P.timestep_weight(ab, tt, "alpha_bar"), ab)
    assert P.timestep_weight(ab, tt, "threshold").tolist() == [1.0, 0.0]


def _fixed_motion(B=4, T=40):
    x = torch.stack([torch.as_tensor(synthetic_features(T, s), dtype=torch.float32) for s in range(B)])
    return x, torch.ones(B, T, dtype=torch.bool)




def test_vae_loss_overfits_a_small_batch():
    vae, _, _ = tiny_models(0)
    x, m = _fixed_motion()
    torch.manual_seed(0)
    zero, one = torch.zeros(263), torch.ones(263)
    losses = overfit(lambda: vae_loss(vae, x, m, zero, one)[0], vae.parameters())
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses


def test_style_loss_overfits_a_small_batch():
    _, enc, _ = tiny_models(0)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(8, 60, 263, generator=g)
    labels = torch.tensor([0, 0, 1, 1, 2, 2, 3, 3])
    x = x + 2 * labels[:, None, None].float()  # a learnable style signal
    m = torch.ones(8, 60, dtype=torch.bool)
    losses = overfit(lambda: style_loss(enc, x, m, labels)[0], enc.parameters())
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5]), losses


@pytest.mark.parametrize("variant", ["full", "no_both", "mcm_ldm"])
def test_diffusion_loss_overfits_a_small_batch(variant):
    vae, enc, den = tiny_models(0, "mcm_ldm" if variant == "mcm_ldm" else "full")
    stats = FeatureStats(np.zeros(263), np.ones(263))
    fz = Frozen(vae, enc, torch.zeros(263), torch.ones(263), stats)
    x, m = _fixed_motion()
    b = {"content": x, "mask": m, "traj": x[..., :3], "exemplar": x[:, :30], "exemplar_mask": m[:, :30]}
    c = fz.conditions(b, "cpu")
    sched = NoiseSchedule()
    v = VARIANTS[variant]
    t = torch.tensor([50, 150, 250, 400])
    loss0, parts = diffusion_loss(den, fz, sched, c, v, torch.Generator().manual_seed(0), t=t)
    assert ("contact" in parts) == (variant == "full") and ("smooth" in parts) == (variant == "full")
    mse = []

    def step():
        loss, parts = diffusion_loss(den, fz, sched, c, v, torch.Generator().manual_seed(0), t=t)
        mse.append(parts["mse"])
        return loss

    losses = overfit(step, den.parameters(), steps=40)
    assert np.mean(losses[-5:]) < np.mean(losses[:5]), losses
    assert np.mean(mse[-5:]) < 0.7 * np.mean(mse[:5]), mse
    # the frozen models did not change
    assert all(not p.requires_grad for p in vae.parameters())


def test_training_scripts_run_resume_and_export(tmp_path, shared_bvh):
    """Each script, tiny size, a few steps on the real training split; then resumed to more steps."""
    from style_gen_node.pipeline import GeneratorBundle
    from training.generator import train_diffusion, train_style_encoder, train_vae

    out, runs = tmp_path / "m", tmp_path / "runs"
    common = ["--size", "tiny", "--out", str(out), "--log-every", "1", "--save-every", "2", "--val-every", "100"]
    assert train_vae.main(common + ["--steps", "2", "--batch", "4", "--state-dir", str(runs / "vae")]) == 0
    assert train_vae.main(common + ["--steps", "3", "--batch", "4", "--state-dir", str(runs / "vae")]) == 0
    with open(runs / "vae" / "curves.csv") as fh:
        assert [int(r["step"]) for r in csv.DictReader(fh)] == [1, 2, 3]
    # re-running at the reached step count keeps the export (and its uid, which denoisers are tied to)
    uid = torch.load(out / "vae.pt", weights_only=True)["uid"]
    assert train_vae.main(common + ["--steps", "3", "--batch", "4", "--state-dir", str(runs / "vae")]) == 0
    assert torch.load(out / "vae.pt", weights_only=True)["uid"] == uid
    with pytest.raises(SystemExit, match="does not fit"):  # a state of another architecture
        train_vae.main(["--size", "default", "--out", str(tmp_path / "m2"), "--steps", "4",
                        "--state-dir", str(runs / "vae")])
    assert train_style_encoder.main(common + ["--steps", "2", "--batch", "16", "--state-dir", str(runs / "se")]) == 0
    assert train_diffusion.main(common + ["--steps", "2", "--batch", "2", "--state-dir", str(runs / "df")]) == 0
    # resumed with paired items switched on: the checkpoint records from which step
    assert train_diffusion.main(common + ["--steps", "3", "--batch", "2", "--state-dir", str(runs / "df"),
                                          "--pair-prob", "1.0"]) == 0
    meta = torch.load(out / "denoiser.pt", weights_only=True)["meta"]
    assert meta["steps"] == 3 and meta["pair_prob"] == 1.0 and meta["pair_from_step"] == 2
    assert train_diffusion.main(common + ["--config", "mcm_ldm", "--steps", "1", "--batch", "2",
                                          "--state-dir", str(runs / "mc")]) == 0
    # a weight average: exported instead of the last weights, kept in the state, resumed from it
    assert train_diffusion.main(common + ["--steps", "2", "--batch", "2", "--state-dir", str(runs / "ema"),
                                          "--config", "no_smooth", "--ema", "0.5"]) == 0
    st = torch.load(runs / "ema" / "last.pt", weights_only=True)
    exported = torch.load(out / "denoiser_no_smooth.pt", weights_only=True)
    assert exported["meta"]["ema"] == 0.5 and "ema" in st["extra"]
    floats = [k for k, v in st["model"].items() if v.is_floating_point()]
    assert all(torch.allclose(exported["state_dict"][k].float(), st["extra"]["ema"][k], atol=1e-2) for k in floats)
    assert any(not torch.equal(st["model"][k], st["extra"]["ema"][k]) for k in floats)  # the average lags the last step
    assert train_diffusion.main(common + ["--steps", "3", "--batch", "2", "--state-dir", str(runs / "ema"),
                                          "--config", "no_smooth", "--ema", "0.5"]) == 0
    assert torch.load(out / "denoiser_no_smooth.pt", weights_only=True)["meta"]["steps"] == 3
    # the same script under torchrun, 2 CPU ranks (gloo): rank 0 alone writes the curves and the export
    import os
    import socket
    import subprocess
    import sys

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr",
                    "127.0.0.1", "--master_port", str(port), "-m", "training.generator.train_diffusion", *common,
                    "--steps", "2", "--batch", "2", "--state-dir", str(runs / "df2"), "--config", "no_both"],
                   check=True, env=env, timeout=600)
    with open(runs / "df2" / "curves.csv") as fh:
        assert [int(r["step"]) for r in csv.DictReader(fh)] == [1, 2]
    assert torch.load(out / "denoiser_no_both.pt", weights_only=True)["meta"]["steps"] == 2
    ck = torch.load(out / "vae.pt", weights_only=True)
    assert ck["trained"] and ck["meta"]["steps"] == 3
    b = GeneratorBundle.load(out)
    assert b.trained and b.denoiser.cfg.fusion == "cross_attention"
    assert GeneratorBundle.load(out, "denoiser_mcm_ldm.pt").denoiser.cfg.fusion == "modulation"
    # a re-exported VAE (new uid) refuses the denoiser state trained against the old one, saying what to do
    assert train_vae.main(common + ["--steps", "4", "--batch", "4", "--state-dir", str(runs / "vae")]) == 0
    with pytest.raises(SystemExit, match="another VAE.*--state-dir"):
        train_diffusion.main(common + ["--steps", "4", "--batch", "2", "--state-dir", str(runs / "df")])
