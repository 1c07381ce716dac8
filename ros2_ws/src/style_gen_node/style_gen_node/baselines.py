"""The comparison baselines of the paper's table 2 behind :class:`~style_gen_node.pipeline.GeneratorBundle`'s
calling surface, so the evaluation (``training/generator/protocol.py: generate_set``) and the node use them as
they are.

  ``MotionPuzzleBundle.load(model_dir)``   ``<model_dir>/motion_puzzle.pt``  (models/motion_puzzle.py)
  ``MotionDiffuseBundle.load(model_dir)``  ``<model_dir>/motion_diffuse.pt`` (models/motion_diffuse.py)

Both normalise with the feature statistics stored in ``<model_dir>/vae.pt`` (every model of the comparison sees
the same normalisation): a checkpoint records the uid of the VAE checkpoint whose statistics it was trained
with, and is refused (:class:`NotTrained`) beside another one. Checkpoints: ``kind``, ``config``, ``state_dict``
(float16), ``trained``, ``uid``, ``vae_uid``, ``meta`` (steps, data summary, validation losses); they load with
``torch.load(weights_only=True)``. Train with ``python -m training.baselines.train_motion_puzzle`` /
``train_motion_diffuse``.

Differences from the product bundle a caller must know:
  * Motion Puzzle is deterministic and feed-forward: ``seed``, ``sampler`` and ``steps`` are ignored;
    ``style_embedding`` is the exemplar's flattened body-part codes and ``lam`` interpolates them with the
    content's own codes.
  * MotionDiffuse is label-to-motion (its text prompt is the data's labels): it has no exemplar input, so
    ``style_embedding`` raises; ``label_condition(content_label, style_label)`` gives the tensor ``stylize``
    takes as ``style_emb``. ``stylize`` reads only the length T (and the batch size) of ``content_norm``; it
    samples from pure noise with its own DDIM schedule (``steps`` or the config's ``sample_steps``), guidance
    weight ``config.guidance x lam`` on the style label. A product :class:`~style_gen_node.pipeline.Sampler`
    (SDEdit start from the content, gain tuned for the proposed model) does not apply and is ignored.
    ``label_condition`` is batched like ``style_emb`` ((1, 2) for one pair), so with ``generate_set`` (which adds
    the batch axis itself): ``embed=lambda a: bundle.label_condition(a.content_label, a.target_style)[0]``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from human_motion import features as F
from human_motion.labels import STYLES, LabelError, style_id
from .models.motion_diffuse import MotionDiffuse
from .models.motion_puzzle import MotionPuzzle
from .pipeline import VAE_FILE, NotTrained, default_model_dir, load_checkpoint, vae_from_checkpoint

MOTION_PUZZLE_FILE, MOTION_DIFFUSE_FILE = "motion_puzzle.pt", "motion_diffuse.pt"


class _BaselineBundle:
    kind = ""
    file = ""
    model_cls: type = torch.nn.Module
    train_command = ""

    def __init__(self, model: torch.nn.Module, stats: F.FeatureStats, trained: bool = True,
                 info: dict | None = None) -> None:
        self.model, self.stats, self.trained, self.info = model, stats, bool(trained), dict(info or {})
        self.library = None
        self.to("cpu")

    @property
    def max_frames(self) -> int:
        return int(self.model.cfg.max_frames)

    @classmethod
    def load(cls, model_dir: str | os.PathLike | None = None, file: str | None = None, device: str = "cpu"):
        """Load ``<model_dir>/<file>`` with the statistics of ``<model_dir>/vae.pt``; raises :class:`NotTrained`
        saying what is missing or mismatched."""
        d = Path(model_dir) if model_dir is not None else default_model_dir()
        path = d / (file or cls.file)
        hint = f" (train it: {cls.train_command})"
        try:
            ck = load_checkpoint(path, cls.kind)
        except NotTrained as e:
            raise NotTrained(f"{e}{hint}") from None
        v = load_checkpoint(d / VAE_FILE, "vae")
        if ck.get("vae_uid") != v.get("uid"):
            raise NotTrained(f"{path} was trained with the statistics of another VAE checkpoint (uid {ck.get('vae_uid')}) "
                             f"than {d / VAE_FILE} (uid {v.get('uid')}){hint}")
        _, stats = vae_from_checkpoint(v)
        try:
            model = cls.model_cls.from_config_dict(ck["config"])
            model.load_state_dict(ck["state_dict"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise NotTrained(f"{path} does not fit the {cls.kind} model: {str(e).splitlines()[0]}{hint}") from None
        untrained = [name for name, c in ((cls.kind, ck), ("vae", v)) if not c.get("trained")]
        meta = ck.get("meta", {})
        info = {"model_dir": str(d), "file": path.name, "kind": cls.kind, "untrained": untrained,
                "steps": meta.get("steps"), "uid": ck.get("uid"), "vae_uid": ck.get("vae_uid"), "library": "no library"}
        return cls(model, stats, trained=not untrained, info=info).to(device)

    def to(self, device: str) -> "_BaselineBundle":
        self.model.to(device).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.device = device
        return self

    def normalize(self, raw_features: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(self.stats.normalize(np.asarray(raw_features, dtype=np.float64)), dtype=torch.float32)

    def _output(self, x_norm: torch.Tensor, sampler=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw features and joints, with the sampler's finish (foot lock) when one is given, so a baseline is
        served and compared with the same post-process as the full model."""
        feats = self.stats.denormalize(x_norm)
        joints = F.recover_from_ric(feats)
        return sampler.finish(feats, joints) if sampler is not None else (feats, joints)

    @torch.no_grad()
    def generate(self, content_norm: torch.Tensor, style_emb: torch.Tensor, guidance: float = 1.0, seed: int = 0,
                 steps: int | None = None, content_latent=None, noise=None, strength: float = 0.0):
        """``GeneratorBundle.generate``'s signature (``generate_set`` without a sampler): ``guidance`` is lambda."""
        return self.stylize(content_norm, style_emb, guidance, seed, None, steps)


class MotionPuzzleBundle(_BaselineBundle):
    kind, file, model_cls = "motion_puzzle", MOTION_PUZZLE_FILE, MotionPuzzle
    train_command = "python -m training.baselines.train_motion_puzzle"

    @torch.no_grad()
    def style_embedding(self, x_norm: torch.Tensor) -> torch.Tensor:
        """One exemplar (T, 263) normalised -> its flattened body-part codes (3 * style_dim,)."""
        return self.model.style_codes(x_norm.to(self.device)[None])[0].reshape(-1)

    @torch.no_grad()
    def stylize(self, content_norm: torch.Tensor, style_emb: torch.Tensor, lam: float = 1.0, seed: int = 0,
                sampler=None, steps: int | None = None, content_latent=None) -> tuple[torch.Tensor, torch.Tensor]:
        """content_norm (B, T, 263), style_emb (B, 3 * style_dim) -> (raw features (B, T, 263), joints
        (B, T, 22, 3)); the part codes are the content's own + ``lam`` (exemplar's - own). Deterministic:
        ``seed``, ``steps`` and ``content_latent`` are accepted for the common surface and unused; ``sampler``
        only contributes its finish (foot lock)."""
        x = content_norm.to(self.device)
        emb = style_emb.to(self.device)
        if emb.dim() == 1:
            emb = emb[None].expand(x.shape[0], -1)
        if emb.shape[-1] != self.model.cfg.code_size:
            raise ValueError(f"style_emb of size {emb.shape[-1]} is not this model's part codes "
                             f"({self.model.cfg.code_size}): make it with style_embedding()")
        return self._output(self.model.transfer(x, emb, lam), sampler)


class MotionDiffuseBundle(_BaselineBundle):
    kind, file, model_cls = "motion_diffuse", MOTION_DIFFUSE_FILE, MotionDiffuse
    train_command = "python -m training.baselines.train_motion_diffuse"

    def style_embedding(self, x_norm: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError("MotionDiffuse is label-conditioned (text-to-motion) and takes no style exemplar: "
                                  "use label_condition(content_label, style_label) and pass its result as style_emb")

    @staticmethod
    def _canonical_style(name: str) -> str:
        try:
            return STYLES[style_id(name)]  # the data's raw names too ("old" -> "elderly")
        except LabelError:
            return name

    def label_condition(self, content_label: str | Sequence[str], style_label: str | Sequence[str]) -> torch.Tensor:
        """Label names -> the condition ``stylize`` takes as ``style_emb``: (B, 2) int64 (content token, style
        token), B = 1 for one pair of names, B = len for sequences. Raises ValueError for a label outside the
        training split's vocabulary."""
        if isinstance(content_label, str) and isinstance(style_label, str):
            content_label, style_label = [content_label], [style_label]
        return torch.tensor([self.model.tokens(c, self._canonical_style(s))
                             for c, s in zip(content_label, style_label, strict=True)], dtype=torch.int64)

    @property
    def contents(self) -> list[str]:
        return list(self.model.cfg.contents)

    @property
    def styles(self) -> list[str]:
        return list(self.model.cfg.styles)

    @torch.no_grad()
    def stylize(self, content_norm: torch.Tensor, style_emb: torch.Tensor, lam: float = 1.0, seed: int = 0,
                sampler=None, steps: int | None = None, content_latent=None) -> tuple[torch.Tensor, torch.Tensor]:
        """``style_emb``: the (B, 2) label condition from :meth:`label_condition` (not an exemplar embedding;
        one pair (2,) / (1, 2) is used for every row). Only the length T and batch size B of ``content_norm`` are used. Pure-noise DDIM with
        ``steps`` (default the config's), guidance ``config.guidance x lam``, start noise from ``seed``;
        ``content_latent`` is accepted for the common surface and unused; ``sampler`` only contributes its finish
        (foot lock)."""
        B, T = content_norm.shape[0], content_norm.shape[1]
        cond = torch.as_tensor(style_emb)
        if cond.is_floating_point() or cond.dim() == 0 or cond.shape[-1] != 2 or cond.numel() not in (2, 2 * B):
            raise ValueError(f"MotionDiffuse's style_emb is the (B, 2) label condition from "
                             f"label_condition(content_label, style_label), not an exemplar embedding "
                             f"(got {tuple(cond.shape)} {cond.dtype} for B = {B})")
        cond = cond.reshape(-1, 2).expand(B, 2)
        if T > self.max_frames or T < 1:
            raise ValueError(f"length {T} outside 1..{self.max_frames} frames")
        x = self.model.sample(cond.to(self.device), T, self.model.cfg.guidance * float(lam), steps, seed=seed)
        return self._output(x, sampler)


__all__ = ["MotionPuzzleBundle", "MotionDiffuseBundle", "MOTION_PUZZLE_FILE", "MOTION_DIFFUSE_FILE", "NotTrained"]
