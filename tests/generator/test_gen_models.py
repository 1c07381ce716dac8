"""Shapes, determinism and initialisation of the generator networks; the schedule, DDIM and CFG."""

from __future__ import annotations

import pytest
import torch

from gen_helpers import tiny_models
from style_gen_node.diffusion import NoiseSchedule, ddim_sample, ddim_step
from style_gen_node.models.denoiser import Denoiser, DenoiserConfig
from style_gen_node.models.style_encoder import StyleEncoder, StyleEncoderConfig, supcon_loss
from style_gen_node.models.vae import MotionVAE, VAEConfig

torch.set_num_threads(1)


def _randomise_zero_layers(m: torch.nn.Module) -> None:
    g = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for p in m.parameters():
            if p.abs().sum() == 0:
                p.copy_(torch.randn(p.shape, generator=g) * 0.1)


def test_vae_shapes_determinism_and_padding():
    vae = MotionVAE(VAEConfig(d_model=32, layers=1, heads=2, ff=64, latent_tokens=4, latent_dim=8, max_frames=40)).eval()
    x = torch.randn(2, 37, 263)
    mu, logvar = vae.encode(x)
    assert mu.shape == logvar.shape == (2, 4, 8)
    assert torch.equal(vae.encode_mean(x), vae.encode_mean(x))
    for T in (1, 5, 37, 40):
        assert vae.decode(mu, T).shape == (2, T, 263)
    rec, mu2, _ = vae(x, sample=False)
    assert rec.shape == x.shape and torch.allclose(mu, mu2)
    # padding is ignored: a 20-frame motion padded to 37 frames encodes like the 20-frame motion
    mask = torch.zeros(2, 37, dtype=torch.bool)
    mask[:, :20] = True
    assert torch.allclose(vae.encode_mean(x, mask), vae.encode_mean(x[:, :20]), atol=1e-5)
    with pytest.raises(ValueError):
        vae.encode(torch.randn(1, 41, 263))



@pytest.mark.parametrize("overlap", [False, True])
def test_aligned_vae_tokens_own_their_frames(overlap):
    """Time-aligned latent: a fixed 10-token sequence for up to 40 frames (patch 4); tokens past a shorter
    motion's end are exactly zero, and changing the last frames leaves the first tokens' decoding alone
    beyond the conv's reach (what makes a stance foot a local property of the latent)."""
    cfg = VAEConfig(d_model=32, layers=1, heads=2, ff=64, patch=4, latent_tokens=10, latent_dim=8, max_frames=40,
                    aligned=True, overlap=overlap, dropout=0.0)
    vae = MotionVAE(cfg).eval()
    x = torch.randn(2, 22, 263)
    mu, logvar = vae.encode(x)
    assert mu.shape == logvar.shape == (2, 10, 8)
    assert torch.all(mu[:, 6:] == 0) and torch.all(logvar[:, 6:] == 0)  # 22 frames -> 6 patches
    assert mu[:, :6].abs().sum() > 0
    for T in (1, 9, 22, 40):
        assert vae.decode(mu, T).shape == (2, T, 263)
    # the decoder of a prefix reads only the prefix's tokens: decoding 8 frames ignores tokens 2..9
    z2 = mu.clone()
    z2[:, 2:] = torch.randn_like(z2[:, 2:])
    assert torch.allclose(vae.decode(mu, 8), vae.decode(z2, 8), atol=1e-6)
    with pytest.raises(ValueError, match="latent_tokens"):
        MotionVAE(VAEConfig(patch=4, latent_tokens=8, max_frames=40, aligned=True))
    with pytest.raises(ValueError, match="aligned"):
        MotionVAE(VAEConfig(overlap=True))

def test_style_encoder_shapes_unit_norm_and_masking():
    enc = StyleEncoder(StyleEncoderConfig(hidden=32, blocks=2, embed_dim=16)).eval()
    x = torch.randn(3, 60, 263)
    e = enc.embed(x)
    assert e.shape == (3, 16)
    assert torch.allclose(e.norm(dim=-1), torch.ones(3), atol=1e-5)
    assert torch.equal(e, enc.embed(x))
    mask = torch.zeros(3, 60, dtype=torch.bool)
    mask[:, :45] = True
    padded = torch.cat([x[:, :45], torch.randn(3, 15, 263) * 100], dim=1)
    assert torch.allclose(enc.embed(padded, mask), enc.embed(x[:, :45]), atol=1e-5)
    long = enc.embed_exemplar(torch.randn(200, 263))  # several windows -> one vector
    assert long.shape == (16,) and abs(float(long.norm()) - 1) < 1e-5
    labels = torch.tensor([0, 0, 1])
    assert supcon_loss(e, labels).item() > 0


@pytest.mark.parametrize("fusion", ["cross_attention", "modulation"])
def test_denoiser_shapes_and_adaln_zero_init(fusion):
    cfg = DenoiserConfig(latent_tokens=8, latent_dim=16, d_model=32, blocks=2, heads=2, ff=64, style_dim=16,
                         max_frames=50, fusion=fusion)
    den = Denoiser(cfg).eval()
    B = 3
    x = torch.randn(B, 8, 16)
    t = torch.tensor([0, 500, 999])
    args = (torch.randn(B, 8, 16), torch.randn(B, 50, 3), None, torch.randn(B, 16))
    eps = den(x, t, *args)
    assert eps.shape == x.shape
    # adaLN-Zero: zero gates, zero cross-attention output and zero head -> exactly zero output
    assert torch.count_nonzero(eps) == 0
    cond = den.encode_conditions(*args)
    h = torch.randn(B, 8, 32)
    e_t = den.t_embed(t)
    prefix, sa, ff, kv, final = den._mods(e_t, cond.content, cond.traj, cond.style + 0)
    for blk, m1, m2, kvb in zip(den.blocks, sa, ff, kv):
        assert torch.count_nonzero(m1) == 0 and torch.count_nonzero(m2) == 0  # zero-modulated
        assert torch.equal(blk(h, m1, m2, kvb), h)  # every block starts as the identity


@pytest.mark.parametrize("fusion", ["cross_attention", "modulation"])
def test_plan_and_step_match_the_plain_forward(fusion):
    cfg = DenoiserConfig(latent_tokens=4, latent_dim=8, d_model=32, blocks=2, heads=2, ff=64, style_dim=16,
                         max_frames=40, fusion=fusion, dropout=0.0)
    den = Denoiser(cfg).eval()
    _randomise_zero_layers(den)
    B = 2
    cond = den.encode_conditions(torch.randn(B, 4, 8), torch.randn(B, 40, 3), None, torch.randn(B, 16))
    ts = torch.tensor([981, 501, 1])
    plan = den.plan(cond, ts, "both")
    x = torch.randn(B, 4, 8)
    with torch.no_grad():
        for n, t in enumerate(ts.tolist()):
            eps = den.step(plan, n, torch.cat([x, x]))
            tt = torch.full((B,), t)
            assert torch.allclose(eps[:B], den.forward_with(x, tt, cond, uncond=True), atol=1e-5)
            assert torch.allclose(eps[B:], den.forward_with(x, tt, cond), atol=1e-5)
        # CFG: lambda = 0 is the unconditional pass, lambda = 1 the conditional one
        tt = torch.full((B,), 501)
        eps_u, eps_c = den.forward_with(x, tt, cond, uncond=True), den.forward_with(x, tt, cond)
        assert not torch.allclose(eps_u, eps_c)
        # drop_style replaces the embedding by zeros before the projection
        drop = torch.tensor([True, False])
        mixed = den.forward_with(x, tt, cond, drop_style=drop)
        assert torch.allclose(mixed[0], eps_u[0], atol=1e-6) and torch.allclose(mixed[1], eps_c[1], atol=1e-6)


def test_sampler_cfg_paths_and_determinism():
    _, _, den = tiny_models(0)
    den.eval()
    _randomise_zero_layers(den)
    sched = NoiseSchedule()
    S, dz = den.cfg.latent_tokens, den.cfg.latent_dim
    cond = den.encode_conditions(torch.randn(1, S, dz), torch.randn(1, 30, 3), None, torch.randn(1, 16))
    noise = torch.randn(1, S, dz)
    z0 = ddim_sample(den, cond, sched, 10, 0.0, noise=noise)
    z0b = ddim_sample(den, cond, sched, 10, 0.0, noise=noise, batched_cfg=True)
    z1 = ddim_sample(den, cond, sched, 10, 1.0, noise=noise)
    z1b = ddim_sample(den, cond, sched, 10, 1.0, noise=noise, batched_cfg=True)
    assert torch.allclose(z0, z0b, atol=1e-5) and torch.allclose(z1, z1b, atol=1e-5)
    assert not torch.allclose(z0, z1)
    # lambda = 0 is exactly the unconditional sampler
    x = noise.clone()
    with torch.no_grad():
        for t in sched.ddim_timesteps(10).tolist():
            eps = den.forward_with(x, torch.tensor([t]), cond, uncond=True)
            x = ddim_step(x, eps, float(sched.alphas_cumprod[t]), sched.prev_alpha_bar(t, 10))
    assert torch.allclose(z0, x, atol=1e-5)
    # lambda = 2.5 (the MCM-LDM-style evaluation scale): the production sampler equals an explicit step-by-step
    # computation with two plain forward passes per step and eps_u + 2.5 (eps_c - eps_u), written out here
    z25 = ddim_sample(den, cond, sched, 10, 2.5, noise=noise)
    x = noise.clone()
    with torch.no_grad():
        for t in sched.ddim_timesteps(10).tolist():
            tt = torch.tensor([t])
            e_u = den.forward_with(x, tt, cond, uncond=True)
            e_c = den.forward_with(x, tt, cond)
            eps = e_u + 2.5 * (e_c - e_u)
            ab_t, ab_prev = float(sched.alphas_cumprod[t]), sched.prev_alpha_bar(t, 10)
            x0 = (x - (1.0 - ab_t) ** 0.5 * eps) / ab_t ** 0.5
            x = ab_prev ** 0.5 * x0 + (1.0 - ab_prev) ** 0.5 * eps
    assert torch.allclose(z25, x, atol=1e-4), (z25 - x).abs().max()
    assert not torch.allclose(z25, z1, atol=1e-3)  # and 2.5 is not 1 (a clamped guidance would be caught)
    assert torch.equal(ddim_sample(den, cond, sched, 10, 0.7, seed=3), ddim_sample(den, cond, sched, 10, 0.7, seed=3))
    assert not torch.equal(ddim_sample(den, cond, sched, 10, 0.7, seed=3), ddim_sample(den, cond, sched, 10, 0.7, seed=4))


def test_schedule_and_ddim_50_of_1000():
    s = NoiseSchedule()
    assert s.betas.shape == (1000,)
    assert float(s.betas[0]) == pytest.approx(0.00085) and float(s.betas[-1]) == pytest.approx(0.012)
    mid = ((0.00085 ** 0.5 + 0.012 ** 0.5) / 2) ** 2  # scaled-linear: linear in sqrt(beta)
    assert float((s.betas[499] + s.betas[500]) / 2) == pytest.approx(mid, rel=1e-3)
    assert float(s.alphas_cumprod[-1]) ** 0.5 == pytest.approx(0.068, abs=0.002)  # SPEC 12
    ts = s.ddim_timesteps(50)
    assert ts.tolist() == list(range(981, 0, -20))
    assert len(ts) == 50 and (ts[:-1] - ts[1:] == 20).all()
    assert s.prev_alpha_bar(1, 50) == 1.0 and s.prev_alpha_bar(981, 50) == float(s.alphas_cumprod[961])
    with pytest.raises(ValueError):
        s.ddim_timesteps(0)
    # an oracle epsilon makes deterministic DDIM land exactly on x0
    x0 = torch.randn(2, 4, 8, dtype=torch.float64)
    eps0 = torch.randn_like(x0)
    t0 = int(ts[0])
    ab = float(s.alphas_cumprod[t0])
    x = ab ** 0.5 * x0 + (1 - ab) ** 0.5 * eps0
    for t in ts.tolist():
        a = float(s.alphas_cumprod[t])
        eps = (x - a ** 0.5 * x0) / (1 - a) ** 0.5
        x = ddim_step(x, eps, a, s.prev_alpha_bar(t, 50))
    assert torch.allclose(x, x0, atol=1e-9)
    # q_sample / predict_x0 are inverse
    t = torch.tensor([10, 900])
    xt = s.q_sample(x0.float(), t, eps0.float())
    assert torch.allclose(s.predict_x0(xt, t, eps0.float()), x0.float(), atol=1e-3)


def test_style_matters_exactly_when_guided():
    """lambda = 0 is the style-free sampler: two exemplars give the same motion; lambda > 0 they differ."""
    _, _, den = tiny_models(0)
    den.eval()
    _randomise_zero_layers(den)
    sched = NoiseSchedule()
    S, dz = den.cfg.latent_tokens, den.cfg.latent_dim
    content, traj = torch.randn(1, S, dz), torch.randn(1, 30, 3)
    style_a, style_b = torch.randn(1, 16), torch.randn(1, 16)
    cond_a = den.encode_conditions(content, traj, None, style_a)
    cond_b = den.encode_conditions(content, traj, None, style_b)
    noise = torch.randn(1, S, dz)
    for batched in (False, True):
        za = ddim_sample(den, cond_a, sched, 10, 0.0, noise=noise, batched_cfg=batched)
        zb = ddim_sample(den, cond_b, sched, 10, 0.0, noise=noise, batched_cfg=batched)
        assert torch.allclose(za, zb, atol=1e-6), "the unconditional branch must not see the style"
    for g in (0.5, 1.0, 2.5):
        za = ddim_sample(den, cond_a, sched, 10, g, noise=noise)
        zb = ddim_sample(den, cond_b, sched, 10, g, noise=noise)
        assert (za - zb).abs().max() > 1e-3, f"lambda {g}: the style changed nothing"
