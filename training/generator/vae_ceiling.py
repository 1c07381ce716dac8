"""How much style and content the VAE keeps: the ceiling of any denoiser's SRA / CRA.

    python -m training.generator.vae_ceiling --model-dir models/generator --split test

The evaluation network's style and content accuracy on the split's clips (>= 3 s, first 10 s) and on their
VAE reconstructions (posterior mean, decoded to the same length). A generated motion is a decoded latent, so
it cannot be more recognisable than the reconstruction of a real clip in the target style.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.generator.vae_ceiling", description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--split", default="test")
    ap.add_argument("--data", default=None)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    import torch

    from style_gen_node.motion import eval_nets as E
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C

    torch.set_num_threads(a.threads)
    index = C.load_index(a.data, 0)
    bundle = GeneratorBundle.load(a.model_dir)
    net, ck = E.load_eval_net(a.eval_net)
    styles, contents = list(ck["styles"]), list(ck["contents"])
    clips = [c for c in index.clips(a.split) if index.data(c).features.shape[0] >= 60]
    real, rec = [], []
    for c in clips:
        f = index.data(c).features[:bundle.max_frames]
        x = bundle.normalize(f)[None]
        with torch.no_grad():
            r = bundle.stats.denormalize(bundle.vae.decode(bundle.vae.encode_mean(x), x.shape[1]))[0].numpy()
        real.append(f)
        rec.append(r)
    sl = [styles.index(c.style) for c in clips]
    cl = [contents.index(c.content) for c in clips]
    out = {"clips": len(clips), "split": a.split}
    for name, feats in (("real", real), ("vae_reconstruction", rec)):
        o = E.score_clips(net, feats)
        out[name] = {"style_accuracy": E.accuracy(o["style_logits"], sl),
                     "content_accuracy": E.accuracy(o["content_logits"], cl)}
        print(f"{name}: style accuracy {out[name]['style_accuracy']:.3f}, content accuracy "
              f"{out[name]['content_accuracy']:.3f} ({len(clips)} {a.split} clips)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
