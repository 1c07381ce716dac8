"""Style judged on the robot's motion: how much style and content the judges still see after the embodiment changes.

Round trip (the ceiling of every robot-side style figure): a real mocap clip -> the retargeting's G1 reference
(``make references``: every data-set clip retargeted, ``.cache/references``) -> back to the judges' skeleton
(``retarget_node.to_skeleton``: forward kinematics of the G1's links, re-posed on the canonical proportions) -> the
judges. Compared with the same clips read directly from the mocap, per judge (``training.generator.scores.JUDGES``):

- **style accuracy**: share of clips whose style the judge names as the clip's label (clip level, mean of window
  logits; the same rule as SRA);
- **content accuracy**: the same for the content label (as CRA);
- **FMD to real**: Fréchet distance, in the judge's embedding, between the clips' embeddings and those of the real
  training-split dataset-2 clips (lower = more like mocap; the generator's FMD figures use the same reference set).

``python -m training.style_on_robot --split test --out reports/evaluation/style_on_robot.json``
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def round_trip_clips(index, refs: Path, split: str, dataset: str = "dataset-2", min_frames: int = 60):
    """(clip, real features, round-trip features) of every clip of ``split`` with a stored G1 reference."""
    from g1_robot.reference import G1Reference
    from retarget_node.to_skeleton import reference_features

    files = {f.stem: f for f in refs.rglob("*.npz")}
    out = []
    for c in index.clips(split):
        if c.dataset != dataset or c.key not in files:
            continue
        real = index.data(c).features
        if real.shape[0] < min_frames:
            continue
        out.append((c, real, reference_features(G1Reference.load(files[c.key]))))
    return out


def judge_figures(net, ck: dict, feats: list[np.ndarray], clips, real_emb: np.ndarray) -> dict:
    from human_motion import eval_nets as E

    styles, contents = list(ck["styles"]), list(ck["contents"])
    sc = E.score_clips(net, [np.asarray(f, dtype=np.float32) for f in feats])
    return {"style_accuracy": E.accuracy(sc["style_logits"], [styles.index(c.style) for c in clips]),
            "content_accuracy": E.accuracy(sc["content_logits"], [contents.index(c.content) for c in clips]),
            "fmd_to_real": E.fmd(sc["embedding"], real_emb)}


def table(res: dict) -> str:
    lines = [f"Round trip on {res['clips']} {res['dataset']} {res['split']}-split clips (mocap -> G1 reference -> "
             "skeleton), per judge:", "",
             "| judge | motion | style accuracy | content accuracy | FMD to real train clips |", "| --- | --- | --- | --- | --- |"]
    for j in res["judges"]:
        for k, name in (("mocap", "mocap clip"), ("round_trip", "its G1 reference, back on the skeleton")):
            f = j[k]
            lines.append(f"| {j['judge']} | {name} | {100 * f['style_accuracy']:.1f} % | "
                         f"{100 * f['content_accuracy']:.1f} % | {f['fmd_to_real']:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.style_on_robot", description=__doc__.splitlines()[0])
    ap.add_argument("--refs", type=Path, default=Path(".cache/references"), help="retargeted clips (make references)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--dataset", default="dataset-2")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    import torch

    from human_motion import eval_nets as E

    from .generator.common import load_index
    from .generator.scores import JUDGES, load_judges

    torch.set_num_threads(1)
    if not a.refs.is_dir():
        print(f"[style_on_robot] {a.refs}: no retargeted references (run `make references`)")
        return 2
    t0 = time.monotonic()
    index = load_index(None, 0)
    rows = round_trip_clips(index, a.refs, a.split, a.dataset)
    if not rows:
        print(f"[style_on_robot] no {a.dataset} {a.split} clip has a reference in {a.refs}")
        return 2
    clips = [r[0] for r in rows]
    print(f"[style_on_robot] {len(rows)} clips round-tripped ({time.monotonic() - t0:.0f} s)", flush=True)
    real_train = [index.data(c).features for c in index.clips("train") if c.dataset == a.dataset
                  and index.data(c).features.shape[0] >= 60]
    judges = []
    for path, (net, ck) in zip(JUDGES, load_judges(JUDGES)):
        real_emb = E.score_clips(net, real_train)["embedding"]
        judges.append({"judge": str(path), "mocap": judge_figures(net, ck, [r[1] for r in rows], clips, real_emb),
                       "round_trip": judge_figures(net, ck, [r[2] for r in rows], clips, real_emb)})
    res = {"split": a.split, "dataset": a.dataset, "clips": len(rows), "judges": judges,
           "seconds": time.monotonic() - t0}
    print(table(res))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
