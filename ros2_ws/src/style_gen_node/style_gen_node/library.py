"""Style/content library: ids such as "walk" or "proud" -> what the trained models produced for them.

    python -m style_gen_node.library [--model-dir models/generator] [--data ../shared/data]

Built once from the training split after the models are trained, and saved as ``library.pt`` beside
the checkpoints, so the node runs on a fresh clone without ``../shared``:
  * contents: one id per content label (``walk``, ``run``, ``wave-left-hand`` ...): the normalised
    features of one training clip of that content (preferably the ``normal`` style, the longest take,
    first ``max_frames`` frames), the VAE posterior mean of its root-removed version, and its source;
  * styles: one id per unified style label (``proud``, ``elderly`` ...): the L2-normalised mean of the
    frozen style encoder's embeddings of every training clip of that style (each clip: the average over
    its 60-frame windows), and the sources.
The library records the uids of the VAE and style encoder it was built with; a library built with
other models is ignored by the loader.

``--model motion_puzzle`` builds the Motion Puzzle-style baseline's style library instead
(``library_motion_puzzle.pt``: per style the mean of its body-part codes over the same training clips, recording
the baseline checkpoint's uid); its contents are this library's.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as Fn

from .pipeline import LIBRARY_FILE, GeneratorBundle, default_model_dir, save_checkpoint


def library_ids(model_dir: Path | None = None) -> dict[str, list[str]]:
    """The content and style ids a request may name ({"contents": [...], "styles": [...]}; empty lists when the
    shipped library is missing)."""
    path = Path(model_dir or default_model_dir()) / LIBRARY_FILE
    if not path.is_file():
        return {"contents": [], "styles": []}
    lib = torch.load(path, map_location="cpu", weights_only=True)
    return {"contents": sorted(lib.get("contents", {})), "styles": sorted(lib.get("styles", {}))}


def build_library(bundle: GeneratorBundle, contents: Mapping[str, tuple[np.ndarray, str]],
                  styles: Mapping[str, Sequence[tuple[np.ndarray, str]]], vae_uid: str, style_encoder_uid: str) -> dict:
    """contents: id -> (raw features (T, 263), source); styles: id -> [(raw features, source), ...]."""
    lib: dict = {"kind": "library", "vae_uid": vae_uid, "style_encoder_uid": style_encoder_uid,
                 "fps": 20.0, "contents": {}, "styles": {}}
    T_max = bundle.max_frames
    for cid, (feats, src) in sorted(contents.items()):
        x = bundle.normalize(feats[:T_max])
        lib["contents"][cid] = {"features": x, "latent": bundle.content_latent(x[None])[0], "source": src}
    for sid, items in sorted(styles.items()):
        embs = torch.stack([bundle.style_embedding(bundle.normalize(f)) for f, _ in items])
        lib["styles"][sid] = {"embedding": Fn.normalize(embs.mean(0), dim=-1), "sources": [s for _, s in items]}
    return lib


def uids(model_dir: Path) -> tuple[str, str]:
    v = torch.load(model_dir / "vae.pt", map_location="cpu", weights_only=True)
    s = torch.load(model_dir / "style_encoder.pt", map_location="cpu", weights_only=True)
    return v["uid"], s["uid"]


def from_dataset(bundle: GeneratorBundle, index, split: str = "train") -> tuple[dict, dict]:
    """Pick the library's clips from a :class:`MotionIndex` split (see the module docstring)."""
    clips = index.clips(split)
    contents: dict = {}
    by_content: dict[str, list] = {}
    for c in clips:
        by_content.setdefault(c.content, []).append(c)
    for name, cs in by_content.items():
        cs = sorted(cs, key=lambda c: (c.style != "normal", -index.data(c).num_frames, c.key))
        if index.data(cs[0]).num_frames >= 20:
            contents[name] = (index.data(cs[0]).features, cs[0].key)
    styles: dict = {}
    for c in clips:
        if index.data(c).num_frames >= 20:
            styles.setdefault(c.style, []).append((index.data(c).features, c.key))
    return contents, styles


def build_baseline_styles(bundle, styles: Mapping[str, Sequence[tuple[np.ndarray, str]]], model_uid: str) -> dict:
    """A baseline's style library: per style the mean of ``bundle.style_embedding`` over its clips (first
    ``max_frames`` frames each; the codes are AdaIN statistics, so no normalisation)."""
    lib: dict = {"kind": "baseline_style_library", "model_uid": model_uid, "styles": {}}
    for sid, items in sorted(styles.items()):
        embs = torch.stack([bundle.style_embedding(bundle.normalize(f[:bundle.max_frames])) for f, _ in items])
        lib["styles"][sid] = {"embedding": embs.mean(0), "sources": [s for _, s in items]}
    return lib


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Build the style/content library of the trained generator.")
    p.add_argument("--model", choices=["proposed", "motion_puzzle"], default="proposed",
                   help="motion_puzzle: the Motion Puzzle-style baseline's style library (library_motion_puzzle.pt)")
    p.add_argument("--model-dir", type=Path, default=None)
    p.add_argument("--data", default=None, help="data root (default $STYLEG1_DATA or ../shared/data)")
    p.add_argument("--seed", type=int, default=0, help="split seed (must match training)")
    args = p.parse_args(argv)
    from human_motion import dataset as D

    torch.set_num_threads(1)
    d = args.model_dir or default_model_dir()
    t0 = time.time()
    bundle = GeneratorBundle.load(d)
    index = D.MotionIndex.build(args.data, seed=args.seed)
    contents, styles = from_dataset(bundle, index)
    if args.model == "motion_puzzle":
        from .baselines import MotionPuzzleBundle

        b = MotionPuzzleBundle.load(d)
        lib = build_baseline_styles(b, styles, b.info["uid"])
        out = d / "library_motion_puzzle.pt"
        save_checkpoint(out, lib)
        print(f"motion_puzzle style library: {len(lib['styles'])} styles -> {out} ({time.time() - t0:.1f} s)")
        return 0
    lib = build_library(bundle, contents, styles, *uids(d))
    save_checkpoint(d / LIBRARY_FILE, lib)
    print(f"library: {len(lib['contents'])} contents {sorted(lib['contents'])}, {len(lib['styles'])} styles "
          f"{sorted(lib['styles'])} -> {d / LIBRARY_FILE} ({time.time() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
