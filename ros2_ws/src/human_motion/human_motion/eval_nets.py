"""Frozen evaluation networks: style classifier (SRA), content classifier (CRA), FMD features.

One small temporal conv net with a shared trunk, a 256-d penultimate embedding (the FMD
feature space) and two heads (style over :data:`dataset.STYLES`, content over
:data:`dataset.CONTENTS`), as in MCM-LDM's evaluation (an ST-GCN with content and style heads
on root-relative joints). Its input is computed inside the network from *raw* 263-dim
features through ``J(.)`` (:func:`features.recover_from_ric`), so real and generated motion
are scored by the same path. It is trained on the real training split only and is
independent of the generator's style encoder.

Input representation (:func:`root_relative_joints`): joint positions from ``J(.)`` of the
window (which starts at the origin facing +Z), minus the pelvis x/z of each frame; heights
are kept. The global trajectory is removed on purpose: the generator keeps the content's
trajectory, and a classifier that read style from speed or path would report the content
clip's style (leakage) instead of the generated one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn as nn

from .features import recover_from_ric
from .skeleton import NUM_JOINTS

CHECKPOINT_FORMAT = "styleg1-motion-eval-net/1"
IN_DIM = NUM_JOINTS * 3


def root_relative_joints(features: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Raw features ``(B, T, 263)`` -> ``(B, T, 66)`` joints with the per-frame pelvis x/z removed."""
    j = recover_from_ric(features)
    off = torch.zeros_like(j[..., :1, :])
    off = off + torch.stack([j[..., 0:1, 0], torch.zeros_like(j[..., 0:1, 1]), j[..., 0:1, 2]], dim=-1)
    x = (j - off).reshape(j.shape[:-2] + (IN_DIM,))
    if mask is not None:
        x = x * mask[..., None].to(x.dtype)
    return x


class _Block(nn.Module):
    """Conv1d -> LayerNorm over channels (per frame, so padding does not leak) -> ReLU -> dropout, residual."""

    def __init__(self, c_in: int, c_out: int, kernel: int, dropout: float) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2)
        self.norm = nn.LayerNorm(c_out)
        self.drop = nn.Dropout(dropout)
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:  # x (B, C, T), m (B, 1, T)
        h = self.norm(self.conv(x).transpose(1, 2)).transpose(1, 2)
        h = self.drop(torch.relu(h))
        return (h + self.skip(x)) * m


class MotionEvalNet(nn.Module):
    """Temporal conv classifier; ``forward`` returns style/content logits and the 256-d embedding."""

    def __init__(self, n_styles: int, n_contents: int, hidden: int = 128, embed_dim: int = 256,
                 kernel: int = 5, layers: int = 4, dropout: float = 0.2) -> None:
        super().__init__()
        self.config = dict(n_styles=n_styles, n_contents=n_contents, hidden=hidden, embed_dim=embed_dim,
                           kernel=kernel, layers=layers, dropout=dropout)
        self.register_buffer("in_mean", torch.zeros(IN_DIM))
        self.register_buffer("in_std", torch.ones(IN_DIM))
        chans = [IN_DIM] + [hidden] * (layers - 1) + [embed_dim]
        self.blocks = nn.ModuleList(_Block(a, b, kernel, dropout) for a, b in zip(chans[:-1], chans[1:]))
        self.proj = nn.Linear(2 * embed_dim, embed_dim)
        self.drop = nn.Dropout(dropout)
        self.style_head = nn.Linear(embed_dim, n_styles)
        self.content_head = nn.Linear(embed_dim, n_contents)

    def set_input_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.in_mean.copy_(mean)
        self.in_std.copy_(torch.clamp(std, min=1e-3))

    def encode_joints(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Root-relative joints ``(B, T, 66)`` -> 256-d embedding (masked mean + max pooling)."""
        if mask is None:
            mask = torch.ones(x.shape[:2], dtype=torch.bool, device=x.device)
        m = mask[:, None, :].to(x.dtype)
        h = ((x - self.in_mean) / self.in_std).transpose(1, 2) * m
        for blk in self.blocks:
            h = blk(h, m)
        n = m.sum(-1).clamp(min=1.0)
        mean = h.sum(-1) / n
        mx = h.masked_fill(m == 0, -1e4).amax(-1)
        return torch.relu(self.proj(torch.cat([mean, mx], dim=-1)))

    def forward(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Raw (de-normalised) features ``(B, T, 263)`` (only dims 0:67 are read) -> logits + embedding."""
        emb = self.encode_joints(root_relative_joints(features, mask), mask)
        h = self.drop(emb)
        return {"style_logits": self.style_head(h), "content_logits": self.content_head(h), "embedding": emb}


class MotionEvalGRU(MotionEvalNet):
    """The second, independently trained judge: a bidirectional GRU instead of the temporal convolutions.

    Same input (root-relative joints), pooling, embedding and heads as :class:`MotionEvalNet`, so SRA / CRA /
    FMD are computed identically; a different inductive bias (recurrent, whole-window context rather than a
    5-frame receptive field per layer), so a style that fools one judge has to fool a different kind of model
    too to count twice."""

    def __init__(self, n_styles: int, n_contents: int, hidden: int = 128, embed_dim: int = 256,
                 kernel: int = 5, layers: int = 2, dropout: float = 0.2) -> None:
        super().__init__(n_styles, n_contents, hidden=hidden, embed_dim=embed_dim, kernel=kernel, layers=2,
                         dropout=dropout)
        self.config.update(layers=layers, arch="gru")
        del self.blocks
        self.gru = nn.GRU(IN_DIM, hidden, num_layers=layers, batch_first=True, bidirectional=True,
                          dropout=dropout if layers > 1 else 0.0)
        self.out = nn.Linear(2 * hidden, embed_dim)

    def encode_joints(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        if mask is None:
            mask = torch.ones(x.shape[:2], dtype=torch.bool, device=x.device)
        m = mask[..., None].to(x.dtype)                      # (B, T, 1)
        h, _ = self.gru(((x - self.in_mean) / self.in_std) * m)
        h = torch.relu(self.out(h)) * m                       # (B, T, E)
        n = m.sum(1).clamp(min=1.0)
        mean = h.sum(1) / n
        mx = h.masked_fill(m == 0, -1e4).amax(1)
        return torch.relu(self.proj(torch.cat([mean, mx], dim=-1)))


ARCHS = {"conv": MotionEvalNet, "gru": MotionEvalGRU}


# ----------------------------------------------------------------------------- checkpoints

def save_eval_net(path: str | Path, model: MotionEvalNet, styles: Sequence[str], contents: Sequence[str],
                  meta: dict | None = None) -> None:
    """Small checkpoint loadable with ``torch.load(..., weights_only=True)`` (tensors, str, numbers)."""
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    torch.save({"format": CHECKPOINT_FORMAT, "config": dict(model.config), "styles": list(styles),
                "contents": list(contents), "meta": dict(meta or {}), "state_dict": state}, str(path))


def load_eval_net(path: str | Path) -> tuple[MotionEvalNet, dict]:
    """Frozen model in eval mode and the checkpoint dict (labels, meta). Uses ``weights_only=True``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: evaluation checkpoint not found")
    ck = torch.load(str(p), map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{p}: not a {CHECKPOINT_FORMAT} checkpoint")
    cfg = dict(ck["config"])
    model = ARCHS[cfg.pop("arch", "conv")](**cfg)
    model.load_state_dict(ck["state_dict"])
    model.eval()
    for prm in model.parameters():
        prm.requires_grad_(False)
    return model, ck


# ----------------------------------------------------------------------------- scoring

def windows_of(features: np.ndarray | torch.Tensor, window: int = 60, stride: int = 30) -> tuple[torch.Tensor, torch.Tensor]:
    """Cut one clip ``(T, 263)`` into windows ``(N, window, 263)`` + masks (last aligned to the end)."""
    x = torch.as_tensor(np.asarray(features, dtype=np.float32)) if not isinstance(features, torch.Tensor) else features.float()
    T = x.shape[0]
    if T < 2:
        raise ValueError(f"clip too short to score: {T} frames")
    if T <= window:
        w = torch.zeros((1, window, x.shape[1]), dtype=x.dtype)
        w[0, :T] = x
        m = torch.zeros((1, window), dtype=torch.bool)
        m[0, :T] = True
        return w, m
    starts = list(range(0, T - window + 1, stride))
    if starts[-1] != T - window:
        starts.append(T - window)
    return torch.stack([x[s:s + window] for s in starts]), torch.ones((len(starts), window), dtype=torch.bool)


@torch.no_grad()
def score_clips(model: MotionEvalNet, clips: Sequence[np.ndarray | torch.Tensor], window: int = 60,
                stride: int = 30, batch: int = 256) -> dict[str, np.ndarray]:
    """Per-clip outputs for raw feature clips ``(T_i, 263)``.

    Returns ``style_logits`` / ``content_logits`` (clip-level: mean of window logits),
    ``embedding`` (clip-level mean of window embeddings) and the window-level arrays
    (``win_*``, ``win_clip``: the clip index of each window).
    """
    ws, ms, owner = [], [], []
    for i, c in enumerate(clips):
        w, m = windows_of(c, window, stride)
        ws.append(w)
        ms.append(m)
        owner += [i] * len(w)
    W, M = torch.cat(ws), torch.cat(ms)
    outs: dict[str, list] = {"style_logits": [], "content_logits": [], "embedding": []}
    model.eval()
    for s in range(0, len(W), batch):
        o = model(W[s:s + batch], M[s:s + batch])
        for k in outs:
            outs[k].append(o[k])
    win = {k: torch.cat(v).numpy() for k, v in outs.items()}
    owner_a = np.array(owner)
    res = {f"win_{k}": v for k, v in win.items()}
    res["win_clip"] = owner_a
    for k, v in win.items():
        res[k] = np.stack([v[owner_a == i].mean(0) for i in range(len(clips))])
    return res


def judge_motion(model: MotionEvalNet, ck: dict, features: np.ndarray, style: str | None = None,
                 content: str | None = None) -> dict:
    """What one judge reads in one motion ``(T, 263)``: the style and content it names (top-1 of the clip's mean
    window logits, the rule SRA / CRA count), its probability for each, and for ``style`` / ``content`` (labels of
    the judge, e.g. the exemplar's style) the probability it gives them and whether it names them."""
    out = score_clips(model, [features])
    res: dict = {"frames": int(np.asarray(features).shape[0])}
    for kind, labels, want in (("style", list(ck["styles"]), style), ("content", list(ck["contents"]), content)):
        p = torch.softmax(torch.as_tensor(out[f"{kind}_logits"][0]), -1).numpy()
        k = int(p.argmax())
        res[f"{kind}_named"], res[f"{kind}_named_p"] = labels[k], float(p[k])
        if want is not None and want in labels:
            res[f"{kind}_target"], res[f"{kind}_target_p"] = want, float(p[labels.index(want)])
            res[f"{kind}_hit"] = labels[k] == want
    return res


def accuracy(logits: np.ndarray, labels: Sequence[int] | np.ndarray) -> float:
    labels = np.asarray(labels)
    if len(labels) == 0:
        raise ValueError("no labels")
    return float((np.asarray(logits).argmax(-1) == labels).mean())


def generation_scores(model: MotionEvalNet, clips: Sequence[np.ndarray | torch.Tensor], target_styles: Sequence[int],
                      content_styles: Sequence[int], content_labels: Sequence[int], window: int = 60,
                      stride: int = 30) -> dict[str, float | np.ndarray]:
    """SRA against the exemplar's (target) style, SRA against the content clip's own style
    (leakage check: high means the output kept the content's style), CRA, and the clip embeddings."""
    out = score_clips(model, clips, window, stride)
    return {
        "SRA": accuracy(out["style_logits"], target_styles),
        "SRA_content_style": accuracy(out["style_logits"], content_styles),
        "CRA": accuracy(out["content_logits"], content_labels),
        "embedding": out["embedding"],
    }


def _sqrtm_psd(a: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh((a + a.T) / 2)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


def frechet_distance(mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray) -> float:
    """||mu1 - mu2||^2 + Tr(S1 + S2 - 2 (S1 S2)^(1/2)) for Gaussians (covariances PSD).

    Tr((S1 S2)^(1/2)) is computed as Tr((S1^(1/2) S2 S1^(1/2))^(1/2)), which is symmetric PSD,
    so only symmetric eigendecompositions are needed (no scipy).
    """
    mu1, mu2 = np.asarray(mu1, np.float64), np.asarray(mu2, np.float64)
    s1, s2 = np.atleast_2d(np.asarray(sigma1, np.float64)), np.atleast_2d(np.asarray(sigma2, np.float64))
    r1 = _sqrtm_psd(s1)
    cross = np.sqrt(np.clip(np.linalg.eigvalsh((r1 @ s2 @ r1 + (r1 @ s2 @ r1).T) / 2), 0, None)).sum()
    d = float(((mu1 - mu2) ** 2).sum() + np.trace(s1) + np.trace(s2) - 2.0 * cross)
    return max(d, 0.0)  # rounding can give about -1e-4 for identical sets; the distance is >= 0


def fmd(feats_a: np.ndarray, feats_b: np.ndarray) -> float:
    """Fréchet Motion Distance between two sets of embeddings ``(N, D)`` (each N >= 2)."""
    a, b = np.asarray(feats_a, np.float64), np.asarray(feats_b, np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"need two (N, D) sets with the same D, got {a.shape} and {b.shape}")
    if len(a) < 2 or len(b) < 2:
        raise ValueError("need at least 2 samples per set")
    return frechet_distance(a.mean(0), np.cov(a, rowvar=False), b.mean(0), np.cov(b, rowvar=False))
