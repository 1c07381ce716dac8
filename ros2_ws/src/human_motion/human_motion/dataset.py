"""The motion-capture data set: clip index, train/val/test split and cached features.

Data: the Bandai-Namco Research Motiondataset (parts 1 and 2) under ``$STYLEG1_DATA``
(default ``<repo>/../shared/data``). It is read in place and never copied into the repo.

* :func:`build_index` lists every clip with its content and style labels (:mod:`human_motion.labels`), read
  from ``manifest.csv`` and cross-checked against the file name (``dataset-{1|2}_{content}_{style}_{take}``).
* :func:`make_split` is a deterministic, seeded split that holds out whole takes
  (dataset-2: takes of every content x style group; dataset-1, which has one take per
  content x style: whole content x style clips, one for val and one for test per style).
  Performers cannot be held out: every style comes from one actor (see SOURCE.md).
* :func:`load_clip` turns a BVH into SMPL-22 joints (20 fps, metres, y up) and 263-dim
  features, cached under ``.cache/motion/`` (git-ignored) keyed by file size and mtime.

The PyTorch datasets built on this index live beside the training code (``training/datasets.py``).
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

from styleg1_common.paths import data_root, repo_root

from . import bvh as B
from . import features as F
from .labels import DATASETS, Clip, LabelError, parse_clip_name, unify_style

# ----------------------------------------------------------------------------- locations

CACHE_ENV = "STYLEG1_CACHE"
BANDAI_DIR = "bandai_namco_motion"
FPS: float = 20.0
#: Bump when the BVH -> joints -> features pipeline changes: old cache entries are then ignored.
PIPELINE_VERSION = "v1"
SPLIT_VERSION = 1


def cache_root() -> Path:
    """``$STYLEG1_CACHE`` or ``<repo>/.cache/motion``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else repo_root() / ".cache" / "motion"


def build_index(root: str | os.PathLike | None = None, check_files: bool = True) -> list[Clip]:
    """Every clip of both parts, sorted by key.

    Reads ``manifest.csv`` when present (and checks each row against its file name), otherwise
    lists ``dataset/*/data/*.bvh``. ``check_files`` makes a missing BVH an error naming the file.
    """
    base = Path(root) if root is not None else data_root()
    bandai = base / BANDAI_DIR if (base / BANDAI_DIR).is_dir() else base
    if not bandai.is_dir():
        raise FileNotFoundError(f"{bandai}: motion data set not found (set $STYLEG1_DATA)")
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


