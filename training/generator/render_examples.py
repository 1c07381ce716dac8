"""Side-by-side renders (content | exemplar | result) of the shipped generator on held-out test clips.

    python -m training.generator.render_examples --styles proud exhausted --out docs/media

For each style: the content is a test-split walk in the ``normal`` style, the exemplar a test-split clip of
the target style (a walk where the test split has one) (neither was seen in training), another real clip of the
content's action in the target style where the data has one (the test split's, else validation's, else training's: what the
result should look like), and the result as the node serves it at lambda = 1 (seed 0). Writes ``gen_<style>.mp4`` and
a still ``gen_<style>.png`` (frames 0, 1/3, 2/3 of the clip stacked).

``--baselines``: ``compare_<style>.{mp4,png}`` instead, the same content and exemplar with the results of the full
model, the Motion Puzzle-style baseline (the exemplar's part codes) and the MotionDiffuse-style baseline (the labels
walk + the exemplar's style; seed 0) side by side (paper table 2's systems; issue 20).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.generator.render_examples", description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--styles", nargs="+", default=["proud", "exhausted"])
    ap.add_argument("--content", default=None, help="content clip key (default: the first normal test walk)")
    ap.add_argument("--guidance", type=float, default=1.0)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--out", type=Path, default=Path("docs/media"))
    ap.add_argument("--baselines", action="store_true", help="render the full model beside the table-2 baselines")
    a = ap.parse_args(argv)
    import imageio.v3 as iio
    import torch

    from human_motion import features as F
    from human_motion.render import render_animation, render_frames
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C

    torch.set_num_threads(2)
    bundle = GeneratorBundle.load(a.model_dir)
    index = C.load_index(None, 0)
    test = index.clips("test")
    content = index.clip(a.content) if a.content else next(c for c in test if c.content == "walk" and c.style == "normal")
    xc = index.data(content).features[:a.frames]
    for style in a.styles:
        ex = sorted((c for c in test if c.style == style), key=lambda c: (c.content != "walk", c.key))[0]
        xe = index.data(ex).features[:a.frames]
        from style_gen_node.pipeline import PRODUCT_SAMPLER

        # as the node serves it (its sampler: from the content at 0.75, weight 2.25 lambda)
        _, j = bundle.stylize(bundle.normalize(xc)[None], bundle.style_embedding(bundle.normalize(xe))[None],
                              a.guidance, 0, PRODUCT_SAMPLER)
        clips = [F.joints_from_features(xc), F.joints_from_features(xe),
                 j[0].numpy()]
        short = lambda k: k.replace("dataset-1_", "d1 ").replace("dataset-2_", "d2 ")  # noqa: E731
        titles = [f"content {short(content.key)}", f"exemplar {short(ex.key)}", f"result: {style}, λ={a.guidance:g}"]
        oracle = next((c for split in ("test", "val", "train") for c in index.clips(split)
                       if c.dataset == content.dataset and c.content == content.content and c.style == style
                       and c.key != ex.key), None)
        if oracle is not None and not a.baselines:
            clips.insert(2, F.joints_from_features(index.data(oracle).features[:a.frames]))
            split = next(sp for sp in ("test", "val", "train") if oracle in index.clips(sp))
            titles.insert(2, f"real {content.content}, {style} ({split})")
        name = "gen"
        if a.baselines:
            from style_gen_node.baselines import MotionDiffuseBundle, MotionPuzzleBundle

            mp, md = MotionPuzzleBundle.load(a.model_dir), MotionDiffuseBundle.load(a.model_dir)
            _, jp = mp.stylize(mp.normalize(xc)[None], mp.style_embedding(mp.normalize(xe))[None], a.guidance)
            _, jd = md.stylize(md.normalize(xc)[None], md.label_condition(content.content, style), a.guidance, 0)
            clips += [jp[0].numpy(), jd[0].numpy()]
            titles = titles[:2] + [f"proposed: {style}", "Motion Puzzle-style", f"MotionDiffuse-style ({style})"]
            name = "compare"
        mp4 = render_animation(clips, a.out / f"{name}_{style}.mp4", titles=titles, fps=20.0, panel_px=220)
        frames = render_frames(clips, titles, panel_px=220)
        still = np.concatenate([frames[int(k * (len(frames) - 1) / 3)] for k in range(3)], axis=0)
        iio.imwrite(a.out / f"{name}_{style}.png", still)
        print(f"{style}: {mp4} ({mp4.stat().st_size / 1e3:.0f} kB), {a.out / f'{name}_{style}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
