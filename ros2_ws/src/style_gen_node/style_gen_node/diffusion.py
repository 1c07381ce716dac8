"""Noise schedule and the DDIM sampler with batched classifier-free guidance.

Schedule (as MLD / MCM-LDM): 1000 training steps, scaled-linear betas from 0.00085 to 0.012
(``betas = linspace(sqrt(b0), sqrt(b1), 1000) ** 2``), epsilon prediction. DDIM (eta = 0) uses the
"leading" spacing of diffusers with ``steps_offset = 1``: for 50 steps t = 981, 961, ..., 1, and the
final step goes to alpha_bar = 1 (``set_alpha_to_one``).

Guidance: eps = eps_u + lambda (eps_c - eps_u). The conditional and unconditional passes run as one
batch of 2B rows; for lambda = 0 (or 1) only the unconditional (conditional) pass is run, which gives
exactly that pass. All timestep-dependent condition tensors are precomputed once per sample
(:meth:`Denoiser.plan`), so each DDIM step is only the blocks' attention/FFN work.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .models.denoiser import Conditions, Denoiser


@dataclass
class NoiseSchedule:
    num_train_timesteps: int = 1000
    beta_start: float = 0.00085
    beta_end: float = 0.012
    steps_offset: int = 1

    def __post_init__(self) -> None:
        self.betas = torch.linspace(self.beta_start ** 0.5, self.beta_end ** 0.5, self.num_train_timesteps,
                                    dtype=torch.float64) ** 2
        self.alphas_cumprod = torch.cumprod(1.0 - self.betas, dim=0)

    def alpha_bar(self, t: torch.Tensor) -> torch.Tensor:
        """alpha_bar_t for integer t (>= 0), float32, on t's device."""
        return self.alphas_cumprod.to(t.device)[t].float()

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        ab = self.alpha_bar(t).view(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1.0 - ab).sqrt() * noise

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
        ab = self.alpha_bar(t).view(-1, *([1] * (x_t.dim() - 1)))
        return (x_t - (1.0 - ab).sqrt() * eps) / ab.sqrt()

    def ddim_timesteps(self, steps: int) -> torch.Tensor:
        """Descending timesteps of a ``steps``-step DDIM run (leading spacing, offset 1)."""
        if not 1 <= steps <= self.num_train_timesteps:
            raise ValueError(f"steps must be in 1..{self.num_train_timesteps}, got {steps}")
        ratio = self.num_train_timesteps // steps
        ts = torch.arange(steps, dtype=torch.int64) * ratio + self.steps_offset
        ts = ts.clamp(max=self.num_train_timesteps - 1)
        return ts.flip(0)

    def prev_alpha_bar(self, t: int, steps: int) -> float:
        prev = t - self.num_train_timesteps // steps
        return float(self.alphas_cumprod[prev]) if prev >= 0 else 1.0


def ddim_step(x: torch.Tensor, eps: torch.Tensor, ab_t: float, ab_prev: float) -> torch.Tensor:
    """One deterministic DDIM update (eta = 0)."""
    x0 = (x - (1.0 - ab_t) ** 0.5 * eps) / ab_t ** 0.5
    return ab_prev ** 0.5 * x0 + (1.0 - ab_prev) ** 0.5 * eps


def guide(eps_uncond: torch.Tensor, eps_cond: torch.Tensor, guidance: float) -> torch.Tensor:
    """Classifier-free guidance, the one formula the sampler uses: eps_u + lambda (eps_c - eps_u)."""
    return eps_uncond + guidance * (eps_cond - eps_uncond)


def branches_for(guidance: float) -> str:
    return "uncond" if guidance == 0.0 else "cond" if guidance == 1.0 else "both"


def sampling_timesteps(schedule: NoiseSchedule, steps: int, t_start: int | None = None) -> list[int]:
    """The descending timesteps of a run: the ``steps``-step DDIM schedule, or -- starting from a noised clean
    latent at ``t_start`` -- ``t_start`` followed by the schedule's steps below it."""
    ts = schedule.ddim_timesteps(steps).tolist()
    if t_start is None:
        return ts
    if not 0 < t_start < schedule.num_train_timesteps:
        raise ValueError(f"t_start must be in 1..{schedule.num_train_timesteps - 1}, got {t_start}")
    return [int(t_start)] + [t for t in ts if t < t_start]


@torch.no_grad()
def ddim_sample(model: Denoiser, cond: Conditions, schedule: NoiseSchedule, steps: int = 50, guidance: float = 1.0,
                seed: int | None = 0, noise: torch.Tensor | None = None, batched_cfg: bool | None = None,
                x_start: torch.Tensor | None = None, t_start: int | None = None,
                keep: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
    """Sample clean latents ``(B, S, latent_dim)`` for the conditions ``cond`` (B rows).

    ``noise`` (B, S, latent_dim) overrides the seeded start noise. ``batched_cfg=True`` forces the
    2B-row guided pass even for lambda in {0, 1} (tests compare both paths). ``x_start`` (a clean latent,
    e.g. the content clip's) with ``t_start``: the run starts from it noised to ``t_start`` instead of from pure
    noise (SDEdit), so the steps that decide the motion's quality -- the high-noise ones, where the denoiser
    leans on the trajectory alone -- begin from real motion; each step's alpha_bar_prev is that of the next
    step actually taken (1 after the last), which for the plain schedule is the usual stride.

    ``keep`` = (z_known (B, S, latent_dim), token mask (S,) bool): inpainting. After every step the masked tokens
    are replaced by z_known noised to the next step's level with the run's own noise, so they end exactly at
    z_known and the rest of the latent is denoised in agreement with them (how a live change regenerates the rest of
    a motion while the frames the robot has committed to stay what they were).
    """
    B = cond.content.shape[0]
    cfg = model.cfg
    if noise is None:
        g = torch.Generator().manual_seed(int(seed or 0))
        noise = torch.randn(B, cfg.latent_tokens, cfg.latent_dim, generator=g)
    noise = noise.to(cond.content.device, torch.float32)
    ts = sampling_timesteps(schedule, steps, t_start if x_start is not None else None)
    ac = schedule.alphas_cumprod
    if x_start is not None:
        ab0 = float(ac[ts[0]])
        x = ab0 ** 0.5 * x_start.to(noise.device, torch.float32) + (1.0 - ab0) ** 0.5 * noise
    else:
        x = noise
    if keep is not None:
        z_known, kmask = keep[0].to(noise.device, torch.float32), keep[1].to(noise.device).bool()
        if z_known.shape != noise.shape or kmask.shape != noise.shape[1:2]:
            raise ValueError(f"keep: latent {tuple(z_known.shape)} / mask {tuple(kmask.shape)} do not match the "
                             f"sampled latent {tuple(noise.shape)}")
        kmask = kmask[None, :, None]

        def known_at(ab: float) -> torch.Tensor:
            return ab ** 0.5 * z_known + (1.0 - ab) ** 0.5 * noise

        x = torch.where(kmask, known_at(float(ac[ts[0]])), x)
    br = "both" if batched_cfg else branches_for(guidance)
    plan = model.plan(cond, torch.as_tensor(ts, dtype=torch.int64, device=x.device), br)
    for n, t in enumerate(ts):
        if br == "both":
            eps = model.step(plan, n, torch.cat([x, x]))
            eps = guide(eps[:B], eps[B:], guidance)
        else:
            eps = model.step(plan, n, x)
        ab_prev = float(ac[ts[n + 1]]) if n + 1 < len(ts) else 1.0
        x = ddim_step(x, eps, float(ac[t]), ab_prev)
        if keep is not None:
            x = torch.where(kmask, known_at(ab_prev), x)
    return x
