"""PyTorch datasets over the motion index, for the generator's and the evaluation networks' training.

* :class:`StyleTransferDataset` yields what the generator trains on (content window, a
  style exemplar from *another* clip of the target style, the root trajectory, labels);
* :class:`MotionWindowDataset` yields fixed-length windows for the evaluation classifiers.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from human_motion import features as F
from human_motion.dataset import MotionIndex
from human_motion.labels import DATASETS, STYLES, Clip


def _crop(x: np.ndarray, start: int, length: int, pad_to: int) -> tuple[np.ndarray, np.ndarray]:
    """Window ``x[start:start+length]`` zero-padded to ``pad_to`` rows, plus its bool mask."""
    out = np.zeros((pad_to,) + x.shape[1:], dtype=np.float32)
    out[:length] = x[start:start + length]
    mask = np.zeros(pad_to, dtype=bool)
    mask[:length] = True
    return out, mask


class StyleTransferDataset(Dataset):
    """Generator training items.

    Each item (all tensors float32 unless noted; features normalised with ``stats``):

    * ``content`` (W, 263): a window of the content clip (random crop in training, the
      first W frames otherwise), zero-padded; ``mask`` (W,) bool, ``length`` (int64);
    * ``traj`` (W, 3): the content's root trajectory, normalised dims 0:3 (yaw velocity, xz
      velocity), the trajectory stream's input;
    * ``exemplar`` (E, 263) and ``exemplar_mask``: ~3 s of ANOTHER clip whose style is the
      target style (random crop in training, centre crop otherwise);
    * ``style`` (int64): target style id (unified :data:`STYLES`); ``content_style``: the content
      clip's own style id; ``content_label``: content id (:data:`CONTENTS`); ``dataset`` 0/1;
      ``content_key`` / ``exemplar_key`` (str).

    * ``source`` (W, 263) and ``source_mask``: the window the *content condition* is encoded from.
      It is the content window itself, except for a *paired* item (probability ``pair_prob``,
      training with ``target='same'``): then it is a window of another clip of the same content
      label and data set performed in a different style (``source_key``, ``source_style``).
      Self-reconstruction alone lets the denoiser copy the content latent, which already holds
      the target's style, and ignore the style condition (measured: SRA flat in the guidance
      scale); a paired item can only be reconstructed by taking the style from the exemplar.
      The Bandai-Namco sets record every content in every style, so such pairs exist, though
      not frame-aligned (the target's own trajectory is the trajectory condition).

    ``target='same'`` makes the target style the content clip's own style (self-reconstruction
    training with an exemplar from another take/clip of that style); ``'random'`` draws a target
    style uniformly from the styles other than the content's (transfer evaluation).
    Exemplars come from ``exemplar_split`` (default: the content's split); when that split has
    no other long-enough clip of the target style (dataset-1-only styles have one val and one
    test clip), they fall back to the train split, and ``exemplar_split`` in the item says so.
    Randomness is a function of (seed, epoch, item index): call :meth:`set_epoch` each epoch.
    """

    def __init__(self, index: MotionIndex, split: str = "train", window: int = 196, exemplar_len: int = 60,
                 stats: F.FeatureStats | None = None, target: str = "same", random_crop: bool | None = None,
                 exemplar_split: str | None = None, exemplar_min_len: int = 30, min_len: int = 16,
                 seed: int = 0, pair_prob: float = 0.0) -> None:
        if target not in ("same", "random"):
            raise ValueError(f"target must be 'same' or 'random', got {target!r}")
        if not 0.0 <= pair_prob <= 1.0:
            raise ValueError(f"pair_prob must be in [0, 1], got {pair_prob}")
        self.pair_prob = float(pair_prob)
        self.index = index
        self.split = split
        self.window = int(window)
        self.exemplar_len = int(exemplar_len)
        self.stats = stats if stats is not None else index.feature_stats("train")
        self.target = target
        self.random_crop = (split == "train") if random_crop is None else random_crop
        self.seed = seed
        self.epoch = 0
        self.clips = [c for c in index.clips(split) if index.data(c).num_frames >= min_len]
        if not self.clips:
            raise ValueError(f"no clips of at least {min_len} frames in split {split!r}")
        self.exemplar_split = exemplar_split or split
        self._pools: dict[str, dict[int, list[Clip]]] = {}
        for part in {self.exemplar_split, "train"}:
            pool: dict[int, list[Clip]] = defaultdict(list)
            for c in index.clips(part):
                if index.data(c).num_frames >= exemplar_min_len:
                    pool[c.style_id].append(c)
            self._pools[part] = pool
        self._norm: dict[str, np.ndarray] = {}
        self._partners: dict[tuple[str, str], list[Clip]] = defaultdict(list)
        for c in self.clips:
            self._partners[(c.dataset, c.content)].append(c)

    def partners(self, clip: Clip) -> list[Clip]:
        """Clips of the same content label and data set in another style (candidates for a paired item)."""
        return [c for c in self._partners[(clip.dataset, clip.content)] if c.style_id != clip.style_id]

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.clips)

    def _normed(self, clip: Clip) -> np.ndarray:
        if clip.key not in self._norm:
            self._norm[clip.key] = self.stats.normalize(self.index.data(clip).features).astype(np.float32)
        return self._norm[clip.key]

    def exemplar_candidates(self, style: int, exclude: str) -> tuple[str, list[Clip]]:
        """(split used, clips of ``style`` other than ``exclude``) for the exemplar draw."""
        for part in (self.exemplar_split, "train"):
            cands = [c for c in self._pools[part].get(style, []) if c.key != exclude]
            if cands:
                return part, cands
        raise ValueError(f"no exemplar clip of style {STYLES[style]!r} other than {exclude}")

    def __getitem__(self, i: int) -> dict:
        clip = self.clips[i]
        rng = np.random.default_rng([self.seed, self.epoch, i])
        x = self._normed(clip)
        T = x.shape[0]
        L = min(T, self.window)
        s = int(rng.integers(0, T - L + 1)) if self.random_crop else 0
        content, mask = _crop(x, s, L, self.window)

        if self.target == "same":
            style = clip.style_id
        else:
            others = [k for k in range(len(STYLES)) if k != clip.style_id and self._pools["train"].get(k)]
            style = int(rng.choice(others))
        part, cands = self.exemplar_candidates(style, clip.key)
        ex_clip = cands[int(rng.integers(len(cands)))]
        ex = self._normed(ex_clip)
        E = min(ex.shape[0], self.exemplar_len)
        es = int(rng.integers(0, ex.shape[0] - E + 1)) if self.random_crop else (ex.shape[0] - E) // 2
        exemplar, ex_mask = _crop(ex, es, E, self.exemplar_len)
        source, source_mask, src_clip = content, mask, clip
        if self.pair_prob > 0 and self.target == "same" and rng.random() < self.pair_prob:
            cands = self.partners(clip)
            if cands:
                src_clip = cands[int(rng.integers(len(cands)))]
                xs = self._normed(src_clip)
                Ls = min(xs.shape[0], self.window)
                ss = int(rng.integers(0, xs.shape[0] - Ls + 1)) if self.random_crop else 0
                source, source_mask = _crop(xs, ss, Ls, self.window)
        return {
            "content": torch.from_numpy(content),
            "mask": torch.from_numpy(mask),
            "length": torch.tensor(L, dtype=torch.int64),
            "traj": torch.from_numpy(content[:, 0:3].copy()),
            "exemplar": torch.from_numpy(exemplar),
            "exemplar_mask": torch.from_numpy(ex_mask),
            "style": torch.tensor(style, dtype=torch.int64),
            "content_style": torch.tensor(clip.style_id, dtype=torch.int64),
            "content_label": torch.tensor(clip.content_id, dtype=torch.int64),
            "dataset": torch.tensor(DATASETS.index(clip.dataset), dtype=torch.int64),
            "content_key": clip.key,
            "exemplar_key": ex_clip.key,
            "exemplar_split": part,
            "source": torch.from_numpy(source),
            "source_mask": torch.from_numpy(source_mask),
            "source_style": torch.tensor(src_clip.style_id, dtype=torch.int64),
            "source_key": src_clip.key,
        }


class MotionWindowDataset(Dataset):
    """Windows of raw (un-normalised) 263-dim features for the evaluation classifiers.

    Training mode (``train=True``): ``samples_per_epoch`` random windows; the clip is drawn
    with probability balanced over styles (each style equally likely, then a clip of it), the
    length uniformly in [``min_len``, ``window``] (capped by the clip), so a short window is not
    a give-away of short contents such as runs. Evaluation mode: every clip cut into windows of
    ``window`` frames with ``stride`` (the last one aligned to the clip end); a clip shorter
    than ``window`` is one window. Clips shorter than ``min_clip_len`` are skipped.
    Items: ``features`` (window, 263), ``mask`` (window,) bool, ``style``, ``content``, ``clip`` (index into ``clips``).
    """

    def __init__(self, index: MotionIndex, split: str | Sequence[str] = "train", window: int = 60,
                 train: bool | None = None, samples_per_epoch: int = 4096, min_len: int = 40, stride: int = 30,
                 min_clip_len: int = 20, seed: int = 0, clips: Sequence[Clip] | None = None) -> None:
        self.index = index
        self.window = int(window)
        self.train = (split == "train") if train is None else train
        self.samples_per_epoch = int(samples_per_epoch)
        self.min_len = min(int(min_len), self.window)
        self.stride = int(stride)
        self.seed = seed
        self.epoch = 0
        pool = list(clips) if clips is not None else index.clips(split)
        self.clips = [c for c in pool if index.data(c).num_frames >= min_clip_len]
        self.skipped = [c.key for c in pool if index.data(c).num_frames < min_clip_len]
        if not self.clips:
            raise ValueError(f"no clips of at least {min_clip_len} frames in split {split!r}")
        self.windows: list[tuple[int, int, int]] = []
        for ci, c in enumerate(self.clips):
            T = index.data(c).num_frames
            if T <= self.window:
                self.windows.append((ci, 0, T))
                continue
            starts = list(range(0, T - self.window + 1, stride))
            if starts[-1] != T - self.window:
                starts.append(T - self.window)
            self.windows += [(ci, s, self.window) for s in starts]
        by_style: dict[int, list[int]] = defaultdict(list)
        for ci, c in enumerate(self.clips):
            by_style[c.style_id].append(ci)
        self._by_style = [by_style[k] for k in sorted(by_style)]

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.samples_per_epoch if self.train else len(self.windows)

    def window_spec(self, i: int) -> tuple[int, int, int]:
        if not self.train:
            return self.windows[i]
        rng = np.random.default_rng([self.seed, self.epoch, i])
        group = self._by_style[int(rng.integers(len(self._by_style)))]
        ci = group[int(rng.integers(len(group)))]
        T = self.index.data(self.clips[ci]).num_frames
        hi = min(T, self.window)
        lo = min(self.min_len, hi)
        L = int(rng.integers(lo, hi + 1))
        return ci, int(rng.integers(0, T - L + 1)), L

    def __getitem__(self, i: int) -> dict:
        ci, s, L = self.window_spec(i)
        c = self.clips[ci]
        x, mask = _crop(self.index.data(c).features, s, L, self.window)
        return {
            "features": torch.from_numpy(x),
            "mask": torch.from_numpy(mask),
            "style": torch.tensor(c.style_id, dtype=torch.int64),
            "content": torch.tensor(c.content_id, dtype=torch.int64),
            "clip": torch.tensor(ci, dtype=torch.int64),
        }

    def batch(self, indices: Sequence[int]) -> dict[str, torch.Tensor]:
        """Collate items quickly without a DataLoader (the windows are tiny)."""
        items = [self[i] for i in indices]
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}

