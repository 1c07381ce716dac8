"""Clip index, label vocabularies, train/val/test split, cached features and PyTorch datasets.

Data: the Bandai-Namco Research Motiondataset (parts 1 and 2) under ``$STYLEG1_DATA``
(default ``<repo>/../shared/data``). It is read in place and never copied into the repo.

* :func:`build_index` lists every clip with its content and style labels, read from
  ``manifest.csv`` and cross-checked against the file name (``dataset-{1|2}_{content}_{style}_{take}``).
  Styles are mapped onto one vocabulary (:data:`STYLE_SYNONYMS`: old -> elderly,
  tired -> exhausted, childish -> youthful, masculinity -> masculine); the raw label is kept.
* :func:`make_split` is a deterministic, seeded split that holds out whole takes
  (dataset-2: takes of every content x style group; dataset-1, which has one take per
  content x style: whole content x style clips, one for val and one for test per style).
  Performers cannot be held out: every style comes from one actor (see SOURCE.md).
* :func:`load_clip` turns a BVH into SMPL-22 joints (20 fps, metres, y up) and 263-dim
  features, cached under ``.cache/motion/`` (git-ignored) keyed by file size and mtime.
* :class:`StyleTransferDataset` yields what the generator trains on (content window, a
  style exemplar from *another* clip of the target style, the root trajectory, labels);
  :class:`MotionWindowDataset` yields fixed-length windows for the evaluation classifiers.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import random
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from . import bvh as B
from . import features as F

# ----------------------------------------------------------------------------- locations

DATA_ENV = "STYLEG1_DATA"
CACHE_ENV = "STYLEG1_CACHE"
BANDAI_DIR = "bandai_namco_motion"
DATASETS: tuple[str, ...] = ("dataset-1", "dataset-2")
FPS: float = 20.0
#: Bump when the BVH -> joints -> features pipeline changes: old cache entries are then ignored.
PIPELINE_VERSION = "v1"
SPLIT_VERSION = 1


def repo_root() -> Path:
    """The StyleG1 checkout (``$STYLEG1_ROOT`` if set, else found from this file)."""
    env = os.environ.get("STYLEG1_ROOT")
    if env:
        return Path(env)
    # .../ros2_ws/src/style_gen_node/style_gen_node/motion/dataset.py -> parents[5] is the repo
    return Path(__file__).resolve().parents[5]


def data_root() -> Path:
    """``$STYLEG1_DATA`` or ``<repo>/../shared/data``."""
    env = os.environ.get(DATA_ENV)
    return Path(env) if env else repo_root().parent / "shared" / "data"


def cache_root() -> Path:
    """``$STYLEG1_CACHE`` or ``<repo>/.cache/motion``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else repo_root() / ".cache" / "motion"


# ----------------------------------------------------------------------------- labels

class LabelError(ValueError):
    """An unknown content/style label or a file name outside the label scheme."""


RAW_STYLES: Mapping[str, tuple[str, ...]] = {
    "dataset-1": ("active", "angry", "childish", "chimpira", "feminine", "giant", "happy", "masculinity",
                  "musical", "normal", "not-confident", "old", "proud", "sad", "tired"),
    "dataset-2": ("active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful"),
}
RAW_CONTENTS: Mapping[str, tuple[str, ...]] = {
    "dataset-1": ("walk", "run", "dash", "walk-back", "walk-left", "walk-right", "bow", "bye", "byebye", "guide",
                  "call", "punch", "slash", "kick", "respond", "dance-short", "dance-long"),
    "dataset-2": ("walk", "walk-turn-left", "walk-turn-right", "run", "wave-both-hands", "raise-up-both-hands",
                  "wave-left-hand", "wave-right-hand", "raise-up-left-hand", "raise-up-right-hand"),
}
#: dataset-1 synonyms -> the unified (dataset-2) name; every other raw style keeps its name.
STYLE_SYNONYMS: Mapping[str, Mapping[str, str]] = {
    "dataset-1": {"old": "elderly", "tired": "exhausted", "childish": "youthful", "masculinity": "masculine"},
    "dataset-2": {},
}
#: Unified style vocabulary (index = class id of the style heads / labels).
STYLES: tuple[str, ...] = tuple(sorted({STYLE_SYNONYMS[d].get(s, s) for d in DATASETS for s in RAW_STYLES[d]}))
#: Unified content vocabulary (raw names; "walk" and "run" are shared by both parts).
CONTENTS: tuple[str, ...] = tuple(sorted({c for d in DATASETS for c in RAW_CONTENTS[d]}))
STYLE_INDEX: dict[str, int] = {s: i for i, s in enumerate(STYLES)}
CONTENT_INDEX: dict[str, int] = {c: i for i, c in enumerate(CONTENTS)}


def unify_style(raw: str, dataset: str) -> str:
    """Raw style label of ``dataset`` -> unified style name (raises :class:`LabelError`)."""
    if dataset not in RAW_STYLES:
        raise LabelError(f"unknown data set {dataset!r}; known: {list(RAW_STYLES)}")
    if raw not in RAW_STYLES[dataset]:
        raise LabelError(f"unknown style {raw!r} for {dataset}; known: {list(RAW_STYLES[dataset])}")
    return STYLE_SYNONYMS[dataset].get(raw, raw)


def style_id(name: str) -> int:
    """Unified style name (or a raw synonym such as 'old') -> class id."""
    for d in DATASETS:
        name = STYLE_SYNONYMS[d].get(name, name)
    if name not in STYLE_INDEX:
        raise LabelError(f"unknown style {name!r}; known: {list(STYLES)}")
    return STYLE_INDEX[name]


def content_id(name: str) -> int:
    if name not in CONTENT_INDEX:
        raise LabelError(f"unknown content {name!r}; known: {list(CONTENTS)}")
    return CONTENT_INDEX[name]


@dataclass(frozen=True)
class Clip:
    """One BVH take with its labels."""

    key: str  # file stem, unique, e.g. dataset-2_walk_normal_001
    path: Path
    dataset: str
    content: str
    style: str  # unified
    raw_style: str
    take: int
    frames: int  # at the source rate (manifest), -1 if unknown
    fps: float

    @property
    def style_id(self) -> int:
        return STYLE_INDEX[self.style]

    @property
    def content_id(self) -> int:
        return CONTENT_INDEX[self.content]

    @property
    def group(self) -> tuple[str, str, str]:
        """(data set, content, raw style): the takes of one group are repetitions of one action."""
        return (self.dataset, self.content, self.raw_style)


def parse_clip_name(name: str) -> tuple[str, str, str, int]:
    """``dataset-2_walk_normal_001[.bvh]`` -> (dataset, content, raw style, take). Validates labels."""
    stem = Path(name).name
    if stem.endswith(".bvh"):
        stem = stem[:-4]
    parts = stem.split("_")
    if len(parts) != 4 or not parts[3].isdigit():
        raise LabelError(f"{name}: not in the label scheme dataset-{{1|2}}_{{content}}_{{style}}_{{take:03d}}")
    dataset, content, style, take = parts
    if dataset not in RAW_CONTENTS:
        raise LabelError(f"{name}: unknown data set {dataset!r}")
    if content not in RAW_CONTENTS[dataset]:
        raise LabelError(f"{name}: unknown content {content!r} for {dataset}")
    unify_style(style, dataset)  # raises on unknown style
    return dataset, content, style, int(take)


def build_index(root: str | os.PathLike | None = None, check_files: bool = True) -> list[Clip]:
    """Every clip of both parts, sorted by key.

    Reads ``manifest.csv`` when present (and checks each row against its file name), otherwise
    lists ``dataset/*/data/*.bvh``. ``check_files`` makes a missing BVH an error naming the file.
    """
    base = Path(root) if root is not None else data_root()
    bandai = base / BANDAI_DIR if (base / BANDAI_DIR).is_dir() else base
    if not bandai.is_dir():
        raise FileNotFoundError(f"{bandai}: motion data set not found (set ${DATA_ENV})")
    manifest = bandai / "manifest.csv"
    clips: list[Clip] = []
    if manifest.is_file():
        with open(manifest, newline="") as fh:
            for row in csv.DictReader(fh):
                path = bandai / row["file"]
                dataset, content, raw, take = parse_clip_name(path.name)
                if (row["dataset"], row["content"], row["style"], int(row["take"])) != (dataset, content, raw, take):
                    raise LabelError(f"{manifest}: row for {path.name} disagrees with its file name")
                clips.append(Clip(path.stem, path, dataset, content, unify_style(raw, dataset), raw, take,
                                  int(row["frames"]), float(row["fps"])))
    else:
        for path in sorted(bandai.glob("dataset/*/data/*.bvh")):
            dataset, content, raw, take = parse_clip_name(path.name)
            clips.append(Clip(path.stem, path, dataset, content, unify_style(raw, dataset), raw, take, -1, 30.0))
    if not clips:
        raise FileNotFoundError(f"{bandai}: no BVH clips found")
    if check_files:
        missing = [str(c.path) for c in clips if not c.path.is_file()]
        if missing:
            raise FileNotFoundError(f"{len(missing)} indexed BVH file(s) missing, first: {missing[0]}")
    keys = Counter(c.key for c in clips)
    dup = [k for k, n in keys.items() if n > 1]
    if dup:
        raise LabelError(f"duplicate clips in the index: {dup[:3]}")
    return sorted(clips, key=lambda c: c.key)


# ----------------------------------------------------------------------------- split

#: Clips kept in train regardless of the draw (documented in the split record):
#: single cycles too short for a 2-3 s window (SOURCE.md) ...
SHORT_CYCLES = frozenset({"dataset-1_walk_normal_002", "dataset-1_walk-back_normal_001",
                          "dataset-1_run_normal_001", "dataset-1_dash_normal_001"})


def make_split(clips: Sequence[Clip], seed: int = 0, val_frac: float = 0.15, test_frac: float = 0.15) -> dict[str, str]:
    """Deterministic clip key -> 'train' | 'val' | 'test'; whole takes only, every style in every split.

    * dataset-2 (many takes per content x style): in each group the takes are shuffled with a
      seed derived from (seed, group) and ``round(frac * n)`` (at least 1 when n >= 3) go to
      test and val.
    * dataset-1 (one take per content x style): per style, one whole content x style clip goes
      to test and one to val, drawn from the contents recorded in every style, picking the
      least-held-out content first so held-out contents spread evenly. Contents recorded only
      in the normal style (one clip each) and the short single cycles stay in train, since a
      classifier could not know a content it never saw.
    The result depends only on the clip keys and the seed (not on the order of ``clips``).
    """
    out: dict[str, str] = {}
    by_group: dict[tuple, list[Clip]] = defaultdict(list)
    for c in clips:
        by_group[c.group].append(c)
    content_styles: dict[tuple[str, str], set[str]] = defaultdict(set)
    for c in clips:
        content_styles[(c.dataset, c.content)].add(c.raw_style)

    # dataset-2 (and any multi-take group): hold out takes
    d1_single: dict[str, list[Clip]] = defaultdict(list)
    for g in sorted(by_group):
        members = sorted(by_group[g], key=lambda c: c.take)
        if g[0] == "dataset-1":
            for c in members:
                if c.key in SHORT_CYCLES or len(content_styles[(c.dataset, c.content)]) < 2 or c.take != 1:
                    out[c.key] = "train"
                else:
                    d1_single[c.raw_style].append(c)
            continue
        n = len(members)
        rng = random.Random(f"styleg1-split:{seed}:{':'.join(g)}")
        order = members[:]
        rng.shuffle(order)
        n_test = max(1, round(test_frac * n)) if n >= 3 else 0
        n_val = max(1, round(val_frac * n)) if n >= 3 else 0
        for i, c in enumerate(order):
            out[c.key] = "test" if i < n_test else "val" if i < n_test + n_val else "train"

    # dataset-1: hold out whole content x style clips, balanced over contents
    held: Counter = Counter()
    rng = random.Random(f"styleg1-split:{seed}:dataset-1")
    for style in sorted(d1_single):
        cands = sorted(d1_single[style], key=lambda c: c.key)
        for part in ("test", "val"):
            if len(cands) < 3:
                break
            rng.shuffle(cands)
            cands.sort(key=lambda c: held[c.content])  # stable: random among the least held out
            pick = cands.pop(0)
            held[pick.content] += 1
            out[pick.key] = part
        for c in cands:
            out[c.key] = "train"
    missing = [c.key for c in clips if c.key not in out]
    assert not missing, missing
    return out


def split_record(clips: Sequence[Clip], split: Mapping[str, str], seed: int) -> dict:
    """JSON-able record of a split (version, seed, rules, counts, keys per part)."""
    parts = {p: sorted(k for k, v in split.items() if v == p) for p in ("train", "val", "test")}
    by_key = {c.key: c for c in clips}
    counts = {p: {d: sum(by_key[k].dataset == d for k in ks) for d in DATASETS} for p, ks in parts.items()}
    digest = hashlib.sha1(json.dumps(parts, sort_keys=True).encode()).hexdigest()
    return {
        "version": SPLIT_VERSION,
        "seed": seed,
        "rules": "dataset-2: per content x style, round(0.15 n) takes to test and to val (min 1 when n >= 3); "
                 "dataset-1: per style one whole content x style clip to test and one to val, contents balanced; "
                 "normal-only contents and short single cycles stay in train",
        "counts": counts,
        "sha1": digest,
        "splits": parts,
    }


# ----------------------------------------------------------------------------- cached features

@dataclass
class ClipData:
    """One clip at 20 fps: SMPL-22 joints (T, 22, 3) and 263-dim features (T-1, 263), float32."""

    joints: np.ndarray
    features: np.ndarray

    @property
    def num_frames(self) -> int:
        """Feature frames (the unit windows are counted in)."""
        return int(self.features.shape[0])


def _source_stamp(path: Path) -> np.ndarray:
    st = path.stat()
    return np.array([st.st_size, st.st_mtime_ns], dtype=np.int64)


def load_clip(clip: Clip | str | os.PathLike, cache_dir: str | os.PathLike | None = None, use_cache: bool = True) -> ClipData:
    """BVH -> (joints, features) at 20 fps, cached as ``<cache>/<version>/<key>.npz``.

    A cache entry is used only if the source file's size and mtime match the stored stamp;
    entries are written atomically, so concurrent runs cannot read half-written files.
    """
    path = clip.path if isinstance(clip, Clip) else Path(clip)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: BVH file not found")
    stamp = _source_stamp(path)
    cfile = None
    if use_cache:
        cdir = Path(cache_dir) if cache_dir is not None else cache_root()
        digest = hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]
        cfile = cdir / PIPELINE_VERSION / f"{path.stem}-{digest}.npz"
        if cfile.is_file():
            try:
                with np.load(cfile) as z:
                    if np.array_equal(z["stamp"], stamp):
                        return ClipData(z["joints"], z["features"])
            except (OSError, KeyError, ValueError):
                pass  # unreadable entry: recompute
    joints = B.load_bvh_smpl22(path, target_fps=FPS)
    feats = F.extract_features(joints)
    data = ClipData(joints.astype(np.float32), feats.astype(np.float32))
    if cfile is not None:
        cfile.parent.mkdir(parents=True, exist_ok=True)
        tmp = cfile.with_name(f"{cfile.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, joints=data.joints, features=data.features, stamp=stamp)
        os.replace(tmp, cfile)
    return data


def load_clips(clips: Iterable[Clip], cache_dir: str | os.PathLike | None = None, progress: bool = False) -> dict[str, ClipData]:
    clips = list(clips)
    out = {}
    for i, c in enumerate(clips):
        out[c.key] = load_clip(c, cache_dir)
        if progress and (i + 1) % 50 == 0:
            print(f"  loaded {i + 1}/{len(clips)} clips", flush=True)
    return out


# ----------------------------------------------------------------------------- index + split bundle

class MotionIndex:
    """All clips, their split and cached data: the one object the datasets and scripts share."""

    def __init__(self, clips: Sequence[Clip], split: Mapping[str, str], seed: int = 0,
                 cache_dir: str | os.PathLike | None = None) -> None:
        self.all_clips = list(clips)
        self.split = dict(split)
        self.seed = seed
        self.cache_dir = cache_dir
        self._data: dict[str, ClipData] = {}
        self._by_key = {c.key: c for c in self.all_clips}

    @classmethod
    def build(cls, root: str | os.PathLike | None = None, seed: int = 0,
              cache_dir: str | os.PathLike | None = None) -> "MotionIndex":
        clips = build_index(root)
        return cls(clips, make_split(clips, seed), seed, cache_dir)

    def clips(self, split: str | Sequence[str] | None = None) -> list[Clip]:
        if split is None:
            return list(self.all_clips)
        parts = {split} if isinstance(split, str) else set(split)
        bad = parts - {"train", "val", "test"}
        if bad:
            raise ValueError(f"unknown split {sorted(bad)}; use train, val or test")
        return [c for c in self.all_clips if self.split[c.key] in parts]

    def clip(self, key: str) -> Clip:
        if key not in self._by_key:
            raise KeyError(f"unknown clip {key!r}")
        return self._by_key[key]

    def data(self, clip: Clip | str) -> ClipData:
        key = clip if isinstance(clip, str) else clip.key
        if key not in self._data:
            self._data[key] = load_clip(self.clip(key), self.cache_dir)
        return self._data[key]

    def preload(self, split: str | Sequence[str] | None = None, progress: bool = False) -> None:
        for i, c in enumerate(self.clips(split)):
            self.data(c)
            if progress and (i + 1) % 100 == 0:
                print(f"  features for {i + 1} clips", flush=True)

    def feature_stats(self, split: str = "train") -> F.FeatureStats:
        """FeatureStats over one split (train for normalisation), cached beside the features."""
        clips = self.clips(split)
        tag = hashlib.sha1(("|".join(c.key for c in clips) + PIPELINE_VERSION).encode()).hexdigest()[:12]
        cdir = Path(self.cache_dir) if self.cache_dir is not None else cache_root()
        cfile = cdir / PIPELINE_VERSION / f"stats-{split}-{tag}.npz"
        if cfile.is_file():
            return F.FeatureStats.load(cfile)
        stats = F.FeatureStats.compute([self.data(c).features for c in clips])
        cfile.parent.mkdir(parents=True, exist_ok=True)
        tmp = cfile.with_name(f"{cfile.stem}.{os.getpid()}.tmp.npz")
        stats.save(tmp)
        os.replace(tmp, cfile)
        return stats

    def record(self) -> dict:
        return split_record(self.all_clips, self.split, self.seed)


# ----------------------------------------------------------------------------- torch datasets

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
