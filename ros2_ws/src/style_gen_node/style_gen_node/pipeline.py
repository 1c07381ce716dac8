"""Load the generator's checkpoints and run content + style -> stylised motion (no rclpy).

Checkpoints (``models/generator/`` by default; each loadable with ``torch.load(weights_only=True)``):
  vae.pt            motion VAE + the training split's feature statistics
  style_encoder.pt  frozen style encoder (one embedding per exemplar)
  denoiser.pt       the denoiser of the full model (ablations: denoiser_<config>.pt)
  library.pt        style/content library built by these models (style_gen_node/library.py)
Every checkpoint carries ``trained`` (False for randomly initialised smoke/test weights) and a ``uid``;
the denoiser and the library record the uids of the VAE and style encoder they were built with, so a
mismatched set is refused instead of producing noise passed off as motion.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from .diffusion import NoiseSchedule, ddim_sample
from .models.denoiser import Denoiser
from .models.style_encoder import StyleEncoder
from .models.vae import MotionVAE
from human_motion import features as F
from human_motion.dataset import FPS
from styleg1_common.paths import repo_root

MODEL_DIR_ENV = "STYLEG1_GENERATOR_DIR"
VAE_FILE, STYLE_FILE, DENOISER_FILE, LIBRARY_FILE = "vae.pt", "style_encoder.pt", "denoiser.pt", "library.pt"
TRAIN_COMMANDS = ("python -m training.generator.train_vae && python -m training.generator.train_style_encoder && "
                  "python -m training.generator.train_diffusion --config full && python -m style_gen_node.library")


@dataclass(frozen=True)
class Sampler:
    """How a request's style intensity lambda becomes a sampling run: the one definition the node, the evaluation
    and the renders share.

    The product sampler starts from the content clip's own latent noised to ``start`` of the schedule (SDEdit):
    measured on the dataset-2 validation protocol, the motion's quality is decided at high noise, where the
    denoiser leans on the trajectory alone, and starting there from real motion lowers FMD 836 -> 659 and FSF
    0.0071 -> 0.0061 at equal or better SRA / CRA (reports/evaluation/report.md, the sampler's lever table). Starting from
    the content keeps more of it, so the guidance weight is ``guidance_gain`` x lambda (2.25, chosen on validation
    for the served, weight-averaged denoiser: at lambda 1 SRA 85 %, leakage 10 %, CRA 88 %, where gain 2 gave 73 %,
    19 %, 90 %; reports/evaluation/report.md, "Realism by stage"). ``steps`` is the schedule's
    length; from ``start`` = 0.75 a 10-step schedule runs 8 steps (as good as 20 there: same SRA / CRA / FMD).

    ``foot_lock`` pins each stance foot where it landed (``human_motion.foot_lock``: legs only, by two-bone IK,
    written back into the features so both outputs agree): the denoiser's motion slides its stance feet at 2.6x
    real clips, which a robot cannot do; on validation the lock takes FSF 0.0061 -> 0.0001 at unchanged SRA, CRA
    and FMD (reports/evaluation/report.md, the foot lock's table).

    Near lambda = 0 ("the content as it is") the start comes down with lambda: from ``start`` at ``ramp`` and
    above to ``start_min`` at 0 (``start_at``). Noising the content's latent to 0.75 and denoising it without style
    guidance is a round trip through the denoiser that costs realism by itself (validation, lambda 0: FMD 420 from
    0.75, 177 from 0.05, real content clips 150; J_pos 0.531 -> 0.437, real 0.367), and at lambda 0 nothing
    calls for it.

    ``rigid`` holds every bone at one length (``human_motion.rigid``: the motion's own median length of each bone,
    the length errors shared between both ends of each bone, written back into the features), before the lock: the
    decoder's bones vary by 6-7 mm within a motion (real clips: 0); on validation the rigid skeleton leaves SRA, CRA,
    FMD, FSF and J_pos within noise (reports/evaluation/report.md, the rigid skeleton's table).

    ``smooth`` low-passes the pose channels over frames (``human_motion.smoothing``: a Gaussian of ``smooth`` frames;
    the root channels, i.e. the path, and the contact labels as decoded), before the rigid skeleton: the decoded
    motion's jerk is 1.5x real clips' at lambda 1, frame-to-frame noise the judges do not see; on validation sigma
    0.7 takes J_pos at lambda 1 from 1.49x to 1.11x real (lambda 0: 0.97x) with SRA, CRA and FMD unchanged
    (reports/evaluation/report.md, the pose smoothing's table).
    """

    steps: int = 10
    start: float = 0.75          # 0: pure noise (the paper's sampler)
    guidance_gain: float = 2.25  # guidance weight = gain x lambda
    foot_lock: bool = True
    rigid: bool = True
    start_min: float = 0.05      # the start at lambda 0 (0 < start_min <= start)
    ramp: float = 0.25           # lambda from which the start is ``start`` (0: no ramp)
    smooth: float = 0.7          # Gaussian low-pass over frames (sigma, frames) before the rigid pass (0: off)

    def weight(self, lam: float) -> float:
        return float(self.guidance_gain * lam)

    def start_at(self, lam: float) -> float:
        """The noise level the content's latent is taken to for a request at ``lam`` (0: pure noise)."""
        if self.start <= 0.0 or self.ramp <= 0.0 or lam >= self.ramp:
            return float(self.start)
        lo = min(self.start_min, self.start)
        return float(lo + (self.start - lo) * max(lam, 0.0) / self.ramp)

    def finish(self, feats: torch.Tensor, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Decoded (B, T, 263) raw features and (B, T, 22, 3) joints -> what a request is served (rigid skeleton,
        foot lock)."""
        if not (self.foot_lock or self.rigid or self.smooth > 0):
            return feats, joints
        from human_motion.features import joints_from_features
        from human_motion.foot_lock import lock_features
        from human_motion.rigid import rigid_features
        from human_motion.smoothing import smooth_features

        def one(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            j = None
            if self.smooth > 0:
                f = smooth_features(f, self.smooth)
            if self.rigid:
                f, j = rigid_features(f, "own")
            if self.foot_lock:
                f, j = lock_features(f, joints=j)  # (j: the rigid pass's decode of f, or None)
            return f, (joints_from_features(f) if j is None else j)

        out = [one(f) for f in feats.detach().cpu().double().numpy()]
        return (torch.as_tensor(np.stack([o[0] for o in out])).to(feats),
                torch.as_tensor(np.stack([o[1] for o in out])).to(joints))


PRODUCT_SAMPLER = Sampler()
NOISE_SAMPLER = Sampler(steps=20, start=0.0, guidance_gain=1.0, foot_lock=False, rigid=False, ramp=0.0, smooth=0.0)  # the paper's: DDIM from pure noise, weight = lambda


def default_model_dir() -> Path:
    env = os.environ.get(MODEL_DIR_ENV)
    return Path(env) if env else repo_root() / "models" / "generator"


class NotTrained(RuntimeError):
    """The generator has no (trained, consistent) checkpoint set."""


def remove_root(x: torch.Tensor, stats: F.FeatureStats) -> torch.Tensor:
    """Normalised features with the root trajectory channels (dims 0:3: yaw and xz velocity) set to a
    raw value of zero, i.e. the root-removed content the content stream sees."""
    x = x.clone()
    zero = torch.as_tensor(-stats.mean[0:3] / stats.std[0:3], dtype=x.dtype, device=x.device)
    x[..., 0:3] = zero
    return x


def trajectory(x: torch.Tensor) -> torch.Tensor:
    """The trajectory stream's input: normalised dims 0:3 of the content."""
    return x[..., 0:3]


def load_checkpoint(path: Path, kind: str) -> dict:
    if not path.is_file():
        raise NotTrained(f"{path} missing")
    ck = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("kind") != kind:
        raise NotTrained(f"{path} is not a {kind} checkpoint")
    return ck


def vae_from_checkpoint(v: dict) -> tuple[MotionVAE, F.FeatureStats]:
    """The VAE and the feature normalisation stored with it (a VAE is judged alone, before any denoiser)."""
    vae = MotionVAE.from_config_dict(v["config"])
    vae.load_state_dict(v["state_dict"])
    stats = F.FeatureStats(np.asarray(v["stats_mean"], dtype=np.float64), np.asarray(v["stats_std"], dtype=np.float64))
    return vae, stats


@dataclass
class GeneratorBundle:
    vae: MotionVAE
    style_encoder: StyleEncoder
    denoiser: Denoiser
    stats: F.FeatureStats
    schedule: NoiseSchedule = field(default_factory=NoiseSchedule)
    library: dict | None = None
    trained: bool = True
    info: dict = field(default_factory=dict)

    @property
    def max_frames(self) -> int:
        return min(self.vae.cfg.max_frames, self.denoiser.cfg.max_frames)

    @classmethod
    def load(cls, model_dir: str | os.PathLike | None = None, denoiser_file: str = DENOISER_FILE,
             device: str = "cpu") -> "GeneratorBundle":
        """Load a consistent checkpoint set; raises :class:`NotTrained` saying what is missing."""
        d = Path(model_dir) if model_dir is not None else default_model_dir()
        v = load_checkpoint(d / VAE_FILE, "vae")
        s = load_checkpoint(d / STYLE_FILE, "style_encoder")
        n = load_checkpoint(d / denoiser_file, "denoiser")
        if n.get("vae_uid") != v.get("uid") or n.get("style_encoder_uid") != s.get("uid"):
            raise NotTrained(f"{d / denoiser_file} was trained with other VAE/style-encoder checkpoints than the ones in {d}")
        vae, stats = vae_from_checkpoint(v)
        enc = StyleEncoder.from_config_dict(s["config"])
        enc.load_state_dict(s["state_dict"])
        den = Denoiser.from_config_dict(n["config"])
        den.load_state_dict(n["state_dict"])
        library, lib_note = None, "no library"
        lp = d / LIBRARY_FILE
        if lp.is_file():
            lib = torch.load(lp, map_location="cpu", weights_only=True)
            if lib.get("vae_uid") == v.get("uid") and lib.get("style_encoder_uid") == s.get("uid"):
                library, lib_note = lib, f"library {len(lib['contents'])} contents, {len(lib['styles'])} styles"
            else:
                lib_note = f"{lp} ignored: built with other models"
        trained = bool(v.get("trained") and s.get("trained") and n.get("trained"))
        untrained = [name for name, ck in (("vae", v), ("style encoder", s), ("denoiser", n)) if not ck.get("trained")]
        info = {"model_dir": str(d), "denoiser_file": denoiser_file, "library": lib_note, "untrained": untrained,
                "fusion": den.cfg.fusion}
        b = cls(vae, enc, den, stats, library=library, trained=trained, info=info)
        return b.to(device)

    def to(self, device: str) -> "GeneratorBundle":
        for m in (self.vae, self.style_encoder, self.denoiser):
            m.to(device).eval()
            for p in m.parameters():
                p.requires_grad_(False)
        self.device = device
        return self

    # ------------------------------------------------------------------ encodings
    def normalize(self, raw_features: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(self.stats.normalize(np.asarray(raw_features, dtype=np.float64)), dtype=torch.float32)

    @torch.no_grad()
    def style_embedding(self, x_norm: torch.Tensor) -> torch.Tensor:
        """One exemplar (T, 263) normalised -> (embed_dim,)."""
        return self.style_encoder.embed_exemplar(x_norm.to(self.device))

    @torch.no_grad()
    def content_latent(self, x_norm: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, 263) normalised content -> posterior mean of its root-removed version (B, S, dz)."""
        return self.vae.encode_mean(remove_root(x_norm.to(self.device), self.stats), mask)

    # ------------------------------------------------------------------ generation
    @torch.no_grad()
    def stylize(self, content_norm: torch.Tensor, style_emb: torch.Tensor, lam: float = 1.0, seed: int = 0,
                sampler: Sampler = PRODUCT_SAMPLER, steps: int | None = None,
                content_latent: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``generate`` at style intensity ``lam`` through ``sampler`` (what a request is served with)."""
        z = self.stylize_latent(content_norm, style_emb, lam, seed, sampler, steps, content_latent)
        return self.serve(z, content_norm.shape[1], sampler)

    @torch.no_grad()
    def serve(self, z: torch.Tensor, frames: int, sampler: Sampler = PRODUCT_SAMPLER
              ) -> tuple[torch.Tensor, torch.Tensor]:
        """A sampled latent -> the served (raw features, joints): ``decode`` then the sampler's finish."""
        return sampler.finish(*self.decode(z, frames))

    @torch.no_grad()
    def stylize_latent(self, content_norm: torch.Tensor, style_emb: torch.Tensor, lam: float = 1.0, seed: int = 0,
                       sampler: Sampler = PRODUCT_SAMPLER, steps: int | None = None,
                       content_latent: torch.Tensor | None = None,
                       keep: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """The clean latent (B, S, dz) ``stylize`` decodes; ``keep`` inpaints (``diffusion.ddim_sample``)."""
        return self.generate_latent(content_norm, style_emb, sampler.weight(lam), seed, steps or sampler.steps,
                                    content_latent=content_latent, strength=sampler.start_at(lam), keep=keep)

    @torch.no_grad()
    def decode(self, z: torch.Tensor, frames: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent (B, S, dz) -> (raw features (B, T, 263), joints (B, T, 22, 3), generator frame)."""
        feats = self.stats.denormalize(self.vae.decode(z.to(self.device), frames))
        return feats, F.recover_from_ric(feats)

    def last_frame_of_tokens(self, frames: int) -> np.ndarray | None:
        """(S,) the last frame each latent token writes, for a motion of ``frames`` frames, or None when the latent
        is not aligned in time. The time-aligned VAE's token k holds frames patch*k .. patch*(k+1)-1; with
        ``overlap`` its transposed conv (width 2 patch, padding patch/2) writes half a patch further. (Its
        transformer layers still let every token touch every frame a little: inpainting keeps the tokens, the
        splice in retarget_node keeps the frames.)"""
        c = self.vae.cfg
        if not getattr(c, "aligned", False):
            return None
        k = np.arange(c.latent_tokens)
        extra = c.patch // 2 if getattr(c, "overlap", False) else 0
        return np.minimum((k + 1) * c.patch + extra - 1, frames - 1)

    @torch.no_grad()
    def generate(self, content_norm: torch.Tensor, style_emb: torch.Tensor, guidance: float = 1.0, seed: int = 0,
                 steps: int = 50, content_latent: torch.Tensor | None = None,
                 noise: torch.Tensor | None = None, strength: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """content_norm (B, T, 263), style_emb (B, E) -> (raw features (B, T, 263), joints (B, T, 22, 3)).

        Joints are in the generator frame (y up, metres), recovered with ``J(.)``. ``strength`` in (0, 1): start
        the sampler from the content clip's own latent (root included) noised to ``strength`` of the schedule
        instead of from pure noise (0: pure noise).
        """
        z = self.generate_latent(content_norm, style_emb, guidance, seed, steps, content_latent, noise, strength)
        return self.decode(z, content_norm.shape[1])

    @torch.no_grad()
    def generate_latent(self, content_norm: torch.Tensor, style_emb: torch.Tensor, guidance: float = 1.0,
                        seed: int = 0, steps: int = 50, content_latent: torch.Tensor | None = None,
                        noise: torch.Tensor | None = None, strength: float = 0.0,
                        keep: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """The clean latent ``generate`` decodes."""
        x = content_norm.to(self.device)
        B, T, _ = x.shape
        if content_latent is None:
            content_latent = self.content_latent(x)
        cond = self.denoiser.encode_conditions(content_latent.to(self.device), trajectory(x), None,
                                               style_emb.to(self.device))
        if noise is None:
            g = torch.Generator().manual_seed(int(seed))
            noise = torch.randn(B, self.denoiser.cfg.latent_tokens, self.denoiser.cfg.latent_dim, generator=g)
        x_start = t_start = None
        if strength and strength > 0.0:
            if not strength < 1.0:
                raise ValueError(f"strength must be in [0, 1), got {strength}")
            x_start = self.vae.encode_mean(x)
            t_start = int(round(strength * (self.schedule.num_train_timesteps - 1)))
        return ddim_sample(self.denoiser, cond, self.schedule, steps, guidance, noise=noise, x_start=x_start,
                           t_start=t_start, keep=keep)


def save_checkpoint(path: str | os.PathLike, payload: dict) -> None:
    """Atomic torch.save (a reader never sees a half-written checkpoint)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


__all__ = ["GeneratorBundle", "NotTrained", "TRAIN_COMMANDS", "remove_root", "trajectory", "save_checkpoint",
           "default_model_dir", "FPS"]
