"""How far the style judge can be trusted: its accuracy on REAL clips, per data set and per split.

    python -m training.generator.judges [--eval-net models/eval/motion_eval_net.pt models/eval/judge_gru/motion_eval_net.pt]
        [--out reports/evaluation/judges.json]

SRA of generated motion is only as meaningful as the judge's accuracy on real motion of the same kind: a judge
that recognises real dataset-1 clips' style 2 times in 3 caps dataset-1 SRA there. This prints, for each data
set and split, the share of real clips (>= 3 s) whose style and content the network recognises (clip level:
mean of its window logits, as SRA is scored), so every SRA is read beside its ceiling. The network is the frozen
evaluation network of ``models/eval/``; nothing here trains or selects anything.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def judge_table(net, index, splits=("train", "val", "test"), min_frames: int = 60) -> list[dict]:
    """One row per (data set, split): clips, style accuracy, content accuracy (clip level)."""
    import numpy as np

    from human_motion import eval_nets as E
    from human_motion.labels import CONTENT_INDEX, DATASETS, STYLE_INDEX

    rows = []
    for ds in DATASETS:
        for split in splits:
            clips = [c for c in index.clips(split) if c.dataset == ds and index.data(c).features.shape[0] >= min_frames]
            if not clips:
                continue
            out = E.score_clips(net, [index.data(c).features for c in clips])
            style = np.array([STYLE_INDEX[c.style] for c in clips])
            content = np.array([CONTENT_INDEX[c.content] for c in clips])
            rows.append({"dataset": ds, "split": split, "clips": len(clips),
                         "style_accuracy": float((out["style_logits"].argmax(-1) == style).mean()),
                         "content_accuracy": float((out["content_logits"].argmax(-1) == content).mean())})
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| data set | split | real clips | style recognised | content recognised |", "| --- | --- | --- | --- | --- |"]
    lines += [f"| {r['dataset']} | {r['split']} | {r['clips']} | {100 * r['style_accuracy']:.1f} % | "
              f"{100 * r['content_accuracy']:.1f} % |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    from human_motion import eval_nets as E

    from . import common as C

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--eval-net", type=Path, nargs="+", default=[Path("models/eval/motion_eval_net.pt")],
                    help="one or more judges (checkpoints of training.eval_classifiers)")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    t0 = time.time()
    index = C.load_index(None, 0, None)
    out = {}
    for path in a.eval_net:
        net, ck = E.load_eval_net(path)
        rows = judge_table(net, index)
        out[str(path)] = {"arch": ck["config"].get("arch", "conv"), "rows": rows}
        print(f"{path} ({out[str(path)]['arch']}):\n{markdown(rows)}\n")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"judges": out, "wall_s": time.time() - t0}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
