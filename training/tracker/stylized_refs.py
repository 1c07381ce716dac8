"""Generated stylized G1 references for tracker training (paper section 4.2: "trained with both human motion
data and generated stylized trajectories").

    python -m training.tracker.stylized_refs --out .cache/references_stylized --per-clip 1

For every clip of the training split whose content has a tracker cluster (``--contents``, default every
content of `training.tracker.clusters.CONTENT_CLUSTERS`), ``--per-clip`` times: an exemplar of another style
drawn from the training split, a style intensity lambda drawn from ``--guidance``, the shipped generator
(``models/generator``) served through the node's sampler (``--sampler content``: from the content, weight 2
lambda, foot lock), then the same retargeter as the node (``retarget_node.core``). Infeasible results are
skipped and counted. Deterministic in ``--seed``; existing files are kept, so an interrupted run continues.
Writes ``<out>/manifest.json``: the generator that made the references (a hash of its checkpoints and the
sampler) and the content clip, exemplar, style and lambda per file. References of another generator are stale: they are
deleted and made again by the shipped one (the tracker must train on what the node will serve).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from training.generator.protocol import SAMPLER_NAMES

GENERATOR_FILES = ("vae.pt", "style_encoder.pt", "denoiser.pt")


def generator_fingerprint(model_dir: Path, sampler=None) -> str:
    """Hash of the checkpoints and the sampler that decide what the generator serves (the library only indexes
    exemplars)."""
    import hashlib

    h = hashlib.sha256()
    if sampler is not None:
        h.update(repr(sampler).encode())
    for name in GENERATOR_FILES:
        f = Path(model_dir) / name
        h.update(name.encode())
        h.update(f.read_bytes() if f.is_file() else b"missing")
    return h.hexdigest()[:16]


def load_manifest(out: Path, generator: str) -> dict:
    """The manifest's references if the same generator made them; otherwise the stale files are removed."""
    path = out / "manifest.json"
    blob = json.loads(path.read_text()) if path.is_file() else {}
    refs = blob.get("references", {}) if isinstance(blob.get("references"), dict) else {}
    if blob and blob.get("generator") != generator:
        stale = sorted(out.glob("gen-*.npz"))
        for f in stale:
            f.unlink()
        print(f"[stylized_refs] {len(stale)} references of generator {blob.get('generator', 'unrecorded')} are "
              f"stale (shipped: {generator}): made again")
        refs = {}
    return refs


def save_manifest(out: Path, generator: str, model_dir: Path, refs: dict, sampler: str = "") -> None:
    (out / "manifest.json").write_text(json.dumps({"generator": generator, "model_dir": str(model_dir),
                                                   "sampler": sampler, "references": refs}, indent=1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.tracker.stylized_refs", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(".cache/references_stylized"))
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--data", default=None)
    ap.add_argument("--split", default="train")
    ap.add_argument("--per-clip", type=int, default=1)
    ap.add_argument("--contents", nargs="*", default=None,
                    help="content labels (default: every content with a tracker cluster)")
    ap.add_argument("--guidance", type=float, nargs="+", default=[0.5, 0.75, 1.0], help="request lambdas")
    ap.add_argument("--sampler", choices=SAMPLER_NAMES, default="content",
                    help="content: served as the node serves a request (training.generator.protocol.SAMPLER_NAMES)")
    ap.add_argument("--max-frames", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--max-clips", type=int, default=0, help="only the first N content clips (smoke runs)")
    a = ap.parse_args(argv)
    import torch

    from style_gen_node.pipeline import GeneratorBundle
    from training.generator import common as C
    from training.generator.protocol import sampler_of
    from retarget_node.core import retarget_generated
    from training.tracker.clusters import CONTENT_TO_CLUSTER

    torch.set_num_threads(a.threads)
    a.out.mkdir(parents=True, exist_ok=True)
    index = C.load_index(a.data, 0)
    bundle = GeneratorBundle.load(a.model_dir)
    contents = set(a.contents) if a.contents else set(CONTENT_TO_CLUSTER)
    clips = [c for c in index.clips(a.split) if c.content in contents and index.data(c).features.shape[0] >= 60]
    clips = clips[:a.max_clips] if a.max_clips else clips
    pool = [c for c in index.clips(a.split) if index.data(c).features.shape[0] >= 60]
    rng = np.random.default_rng(a.seed)
    sampler = sampler_of(a.sampler)
    generator = generator_fingerprint(a.model_dir, sampler)
    manifest = load_manifest(a.out, generator)
    made = kept = infeasible = 0
    t0 = time.monotonic()
    for ci, c in enumerate(clips):
        for k in range(a.per_clip):
            others = [e for e in pool if e.style != c.style]
            ex = others[int(rng.integers(len(others)))]
            lam = float(a.guidance[int(rng.integers(len(a.guidance)))])
            seed = int(rng.integers(2 ** 31 - 1))
            name = f"gen-{c.key}-{ex.style}-g{lam:g}-{k}"
            f = a.out / f"{name}.npz"
            if f.is_file():
                kept += 1
                continue
            x = bundle.normalize(index.data(c).features[:a.max_frames])[None]
            emb = bundle.style_embedding(bundle.normalize(index.data(ex).features))[None]
            with torch.no_grad():
                _, j = bundle.stylize(x, emb, lam, seed, sampler)
            ref = retarget_generated(j[0].numpy(), name)
            if ref is None:
                infeasible += 1
                continue
            ref.save(f)
            manifest[name] = {"content": c.key, "exemplar": ex.key, "style": ex.style, "guidance": lam, "seed": seed}
            made += 1
        if (ci + 1) % 20 == 0 or ci + 1 == len(clips):
            print(f"[stylized_refs] {ci + 1}/{len(clips)} clips: {made} new, {kept} kept, {infeasible} infeasible "
                  f"({time.monotonic() - t0:.0f} s)", flush=True)
            save_manifest(a.out, generator, a.model_dir, manifest, repr(sampler))
    save_manifest(a.out, generator, a.model_dir, manifest, repr(sampler))
    print(f"[stylized_refs] done: {made} new, {kept} kept, {infeasible} infeasible -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
