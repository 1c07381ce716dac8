"""Trainers of the comparison baselines (paper table 2), loaded by ``style_gen_node/baselines.py``:

    python -m training.baselines.train_motion_puzzle --steps N    -> models/generator/motion_puzzle.pt
    python -m training.baselines.train_motion_diffuse --steps N   -> models/generator/motion_diffuse.pt

Both use the training split only, normalise with the statistics of the frozen ``<out>/vae.pt`` (its uid is
recorded in the export and checked by the loader), share the generator trainers' options
(``training.generator.common.add_run_args``; state in ``runs/baselines/<name>``) and resume from their state.
This module holds what the two share: options, statistics, label vocabularies, the resume guard, the export
and Motion Puzzle's window-pair sampler.
"""

from __future__ import annotations

import argparse
import uuid
from pathlib import Path

import numpy as np
import torch

from human_motion import features as F
from style_gen_node.models.common import checkpoint_payload, count_parameters
from style_gen_node.pipeline import VAE_FILE, load_checkpoint, vae_from_checkpoint
from training.generator import common as C

SIZE_CHOICES = ("default", "tiny")


def run_parser(doc: str, name: str, *, steps: int, batch: int, lr: float, val_every: int,
               export_every: int) -> argparse.ArgumentParser:
    """The generator trainers' options, with the state in ``runs/baselines/<name>`` and sizes default | tiny."""
    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    C.add_run_args(p, state_dir=Path(f"runs/baselines/{name}"), steps=steps, batch=batch, lr=lr,
                   val_every=val_every, export_every=export_every)
    for act in p._actions:  # the baselines have two sizes, not the generator's four
        if act.dest == "size":
            act.choices = SIZE_CHOICES
    return p


def frozen_stats(out: Path) -> tuple[F.FeatureStats, dict]:
    """The feature statistics of ``<out>/vae.pt`` (the normalisation every model of the comparison shares)."""
    v = load_checkpoint(Path(out) / VAE_FILE, "vae")
    if not v.get("trained"):
        print(f"[baselines] WARNING: {Path(out) / VAE_FILE} is flagged untrained", flush=True)
    return vae_from_checkpoint(v)[1], v


def vocabularies(index) -> tuple[list[str], list[str]]:
    """(content labels, style labels) of the training split, sorted."""
    clips = index.clips("train")
    return sorted({c.content for c in clips}), sorted({c.style for c in clips})


def data_summary(index, used: int) -> dict:
    contents, styles = vocabularies(index)
    return {"split": "train", "train_clips": len(index.clips("train")), "clips_used": int(used),
            "contents": contents, "styles": styles, "split_sha1": index.record()["sha1"]}


def resume(state: Path, model: torch.nn.Module, opt, device, vae_uid: str, name: str) -> tuple[int, dict]:
    """``load_state`` when the state was trained against this VAE's statistics and fits the model."""
    if state.is_file():
        old = torch.load(state, map_location="cpu", weights_only=True).get("extra", {}).get("vae_uid")
        if old is not None and old != vae_uid:
            raise SystemExit(f"{state} was trained with the statistics of another VAE (uid {old}, now {vae_uid}): "
                             f"pass a new --state-dir or remove it to start over")
    try:
        step, extra = C.load_state(state, model, opt, device)
    except RuntimeError as e:
        raise SystemExit(f"{state} does not fit this {name} model ({str(e).splitlines()[0]}): "
                         f"pass a new --state-dir or remove it to start over") from e
    if step:
        print(f"[{name}] resuming from {state} at step {step}", flush=True)
    return step, extra


def export(path: Path, kind: str, model: torch.nn.Module, cfg, vae_ck: dict, step: int, meta: dict) -> Path:
    """The loadable checkpoint (float16 weights, a new uid, the VAE uid of its statistics)."""
    dev = next(model.parameters()).device
    payload = checkpoint_payload(kind, model.cpu(), cfg, trained=step > 0, uid=uuid.uuid4().hex,
                                 vae_uid=vae_ck["uid"], meta={"steps": step, "params": count_parameters(model), **meta})
    model.to(dev)
    payload["state_dict"] = C.half_weights(payload["state_dict"])
    C.atomic_save(payload, path)
    return path


class PairWindows:
    """Window pairs of one split for Motion Puzzle: item i = a window of a clip A and a window of a clip B of
    another style, every window of a batch ``L`` frames long (instance statistics are per sequence, so a batch
    has no padding), ``L`` uniform in [min_len, max_len] per batch. A's style is drawn uniformly over the styles
    with a clip of >= L frames, then a clip of it (so the few dataset-1-only style clips are seen as often as
    the others); B likewise among the other styles. Deterministic in (seed, step)."""

    def __init__(self, index, split: str, stats: F.FeatureStats, min_len: int, max_len: int, seed: int) -> None:
        self.clips = [c for c in index.clips(split) if index.data(c).num_frames >= min_len]
        if not self.clips:
            raise ValueError(f"no {split} clip has {min_len} frames")
        self.x = [stats.normalize(index.data(c).features.astype(np.float64)).astype(np.float32) for c in self.clips]
        self.min_len, self.max_len, self.seed = int(min_len), int(max_len), seed

    def _by_style(self, L: int) -> dict[int, list[int]]:
        out: dict[int, list[int]] = {}
        for i, c in enumerate(self.clips):
            if self.x[i].shape[0] >= L:
                out.setdefault(c.style_id, []).append(i)
        return out

    def batch(self, step: int, size: int, length: int | None = None) -> dict:
        rng = np.random.default_rng([self.seed, step])
        L = int(length or rng.integers(self.min_len, self.max_len + 1))
        by = self._by_style(L)
        if len(by) < 2:
            L = self.min_len
            by = self._by_style(L)
        styles = sorted(by)

        def crop(i: int) -> np.ndarray:
            s = int(rng.integers(0, self.x[i].shape[0] - L + 1))
            return self.x[i][s:s + L]

        a, b, sa, sb, ca = [], [], [], [], []
        for _ in range(size):
            s1 = styles[int(rng.integers(len(styles)))]
            s2 = [s for s in styles if s != s1][int(rng.integers(len(styles) - 1))]
            i = by[s1][int(rng.integers(len(by[s1])))]
            j = by[s2][int(rng.integers(len(by[s2])))]
            a.append(crop(i))
            b.append(crop(j))
            sa.append(s1)
            sb.append(s2)
            ca.append(self.clips[i].content_id)
        t = lambda v: torch.from_numpy(np.stack(v))  # noqa: E731
        return {"a": t(a), "b": t(b), "style_a": torch.tensor(sa), "style_b": torch.tensor(sb),
                "content_a": torch.tensor(ca)}
