"""Train the frozen evaluation network (style head -> SRA, content head -> CRA, 256-d FMD features).

    python -m training.eval_classifiers --out models/eval --card models/MODELS.md

Trains on the training split only, early-stops on the val split, then scores the held-out
test split once and writes, under ``--out``:
  motion_eval_net.pt   the frozen network (torch.load(..., weights_only=True))
  metrics.json         test accuracies (window and clip level, per data set) with chance levels
  split.json           the split it was trained on (keys per part, seed, sha1)
  curves.csv/.png      loss and val accuracy per epoch
Resumable: the training state is saved every epoch to ``--state-dir`` (default
``runs/eval_classifiers``) and picked up again by the same command. CPU, one thread by default.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as Fn

from human_motion import dataset as D
from human_motion import labels as L
from training import datasets as TD
from human_motion import eval_nets as E

CKPT_NAME = "motion_eval_net.pt"
CARD_BEGIN = "<!-- BEGIN eval_classifiers metrics (written by training/eval_classifiers.py) -->"
CARD_END = "<!-- END eval_classifiers metrics -->"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="models/eval", help="where the checkpoint, metrics and curves go")
    p.add_argument("--state-dir", default="runs/eval_classifiers", help="resumable training state")
    p.add_argument("--card", default=None, help="models card to update between its metric markers")
    p.add_argument("--data", default=None, help="data root (default $STYLEG1_DATA or ../shared/data)")
    p.add_argument("--cache", default=None, help="feature cache (default .cache/motion)")
    p.add_argument("--seed", type=int, default=0, help="split and training seed")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--patience", type=int, default=10, help="early stopping: epochs without val improvement")
    p.add_argument("--samples-per-epoch", type=int, default=4096)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument("--window", type=int, default=60, help="frames at 20 fps (60 = 3 s)")
    p.add_argument("--min-len", type=int, default=40, help="shortest random training window")
    p.add_argument("--stride", type=int, default=30, help="stride of the evaluation windows")
    p.add_argument("--arch", choices=("conv", "gru"), default="conv",
                   help="conv: the evaluation network; gru: the second, independent judge (another architecture)")
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--layers", type=int, default=4)
    p.add_argument("--dropout", type=float, default=0.2)
    p.add_argument("--noise", type=float, default=0.005, help="Gaussian joint-position noise in training (m)")
    p.add_argument("--mirror", type=float, default=0.0,
                   help="share of training windows mirrored left/right (lateral axis negated, left/right joints and "
                        "left/right content labels swapped; the style label is kept)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--limit-clips", type=int, default=0, help="use every k-th clip so each split has about this many (tests)")
    p.add_argument("--no-resume", action="store_true", help="ignore an existing training state")
    return p.parse_args(argv)


def mirror_windows(x: torch.Tensor, content: torch.Tensor, share: float,
                   contents: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirror a random ``share`` of the (B, T, 66) root-relative joint windows through the sagittal plane (x -> -x,
    left <-> right joints) and swap their left/right content labels (a mirrored walk-left is a walk-right)."""
    from human_motion.skeleton import mirror_label, mirror_permutation

    flip = torch.rand(x.shape[0]) < share
    if not flip.any():
        return x, content
    B, T, _ = x.shape
    j = x.reshape(B, T, -1, 3)
    m = j[:, :, list(mirror_permutation())].clone()
    m[..., 0] = -m[..., 0]
    x = torch.where(flip[:, None, None], m.reshape(B, T, -1), x)
    swap = torch.tensor([contents.index(mirror_label(c)) if mirror_label(c) in contents else i
                         for i, c in enumerate(contents)])
    return x, torch.where(flip, swap[content], content)


def _subset(clips: list, n: int) -> list:
    if n <= 0 or len(clips) <= n:
        return clips
    step = len(clips) / n
    return [clips[int(i * step)] for i in range(n)]


def _evaluate(model: E.MotionEvalNet, ds: TD.MotionWindowDataset) -> dict:
    feats = [ds.index.data(c).features for c in ds.clips]
    out = E.score_clips(model, feats, ds.window, stride=ds.stride)
    styles = np.array([c.style_id for c in ds.clips])
    contents = np.array([c.content_id for c in ds.clips])
    wc = out["win_clip"]
    res = {
        "style_win": E.accuracy(out["win_style_logits"], styles[wc]),
        "content_win": E.accuracy(out["win_content_logits"], contents[wc]),
        "style_clip": E.accuracy(out["style_logits"], styles),
        "content_clip": E.accuracy(out["content_logits"], contents),
        "n_clips": len(ds.clips),
        "n_windows": int(len(wc)),
    }
    return res, out


def _window_ds(index, split, args, train, clips=None) -> TD.MotionWindowDataset:
    return TD.MotionWindowDataset(index, split, window=args.window, train=train,
                                 samples_per_epoch=args.samples_per_epoch, min_len=args.min_len, stride=args.stride,
                                 seed=args.seed, clips=clips)


def _chance(labels: np.ndarray) -> dict:
    cnt = Counter(labels.tolist())
    return {"uniform": 1.0 / len(cnt), "majority": max(cnt.values()) / len(labels), "classes": len(cnt)}


def _plot_curves(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ep = [r["epoch"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(ep, [r["train_loss"] for r in rows], label="train loss (style + content)")
    ax[0].set_xlabel("epoch"); ax[0].set_ylabel("cross-entropy"); ax[0].legend(); ax[0].grid(alpha=0.3)
    for k, lab in (("val_style_win", "val style (windows)"), ("val_content_win", "val content (windows)"),
                   ("val_style_clip", "val style (clips)"), ("val_content_clip", "val content (clips)")):
        ax[1].plot(ep, [r[k] for r in rows], label=lab)
    ax[1].set_xlabel("epoch"); ax[1].set_ylabel("accuracy"); ax[1].set_ylim(0, 1.02); ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _card_block(m: dict) -> str:
    t = m["test"]
    lines = [
        CARD_BEGIN,
        f"Test split ({t['n_clips']} clips, {t['n_windows']} windows of {m['window']} frames at 20 fps; "
        f"split sha1 `{m['split_sha1'][:12]}`), best epoch {m['best_epoch']} of {m['epochs_run']}, "
        f"training wall time {m['train_wall_s']:.0f} s on {m['threads']} CPU thread(s).",
        "",
        "| head | test accuracy, windows | test accuracy, clips | chance (uniform / majority) | val accuracy, windows |",
        "| --- | --- | --- | --- | --- |",
    ]
    for head in ("style", "content"):
        ch = m["chance"][head]
        lines.append(f"| {head} ({ch['classes']} classes in test) | {100 * t[head + '_win']:.2f} % | "
                     f"{100 * t[head + '_clip']:.2f} % | {100 * ch['uniform']:.2f} % / {100 * ch['majority']:.2f} % | "
                     f"{100 * m['val'][head + '_win']:.2f} % |")
    lines += ["", "| test subset | clips | style, clips | content, clips | style, windows | content, windows |",
              "| --- | --- | --- | --- | --- | --- |"]
    for name, r in m["test_by_dataset"].items():
        lines.append(f"| {name} | {r['n_clips']} | {100 * r['style_clip']:.2f} % | {100 * r['content_clip']:.2f} % | "
                     f"{100 * r['style_win']:.2f} % | {100 * r['content_win']:.2f} % |")
    f = m["fmd"]
    lines += ["", f"FMD sanity (clip embeddings): test vs itself {f['test_vs_test']:.4f}, test vs train "
                  f"{f['test_vs_train']:.3f}, dataset-1 test vs dataset-2 test {f['d1_vs_d2_test']:.3f}.", CARD_END]
    return "\n".join(lines)


def update_card(card: Path, block: str) -> bool:
    """Replace the text between the markers of ``card``; False if the card or markers are missing."""
    if not card.is_file():
        return False
    text = card.read_text()
    if CARD_BEGIN not in text or CARD_END not in text:
        return False
    a, rest = text.split(CARD_BEGIN, 1)
    _, b = rest.split(CARD_END, 1)
    card.write_text(a + block + b)
    return True


def main(argv=None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(max(1, args.threads))
    out, state_dir = Path(args.out), Path(args.state_dir)
    out.mkdir(parents=True, exist_ok=True)
    state_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.time()

    print(f"[eval_classifiers] indexing data (seed {args.seed})", flush=True)
    index = D.MotionIndex.build(args.data, seed=args.seed, cache_dir=args.cache)
    splits = {s: _subset(index.clips(s), args.limit_clips) for s in ("train", "val", "test")}
    for s, cl in splits.items():
        for c in cl:
            index.data(c)
        print(f"  {s}: {len(cl)} clips", flush=True)
    record = index.record()
    (out / "split.json").write_text(json.dumps(record, indent=1))

    train_ds = _window_ds(index, "train", args, True, splits["train"])
    train_eval = _window_ds(index, "train", args, False, splits["train"])
    val_ds = _window_ds(index, "val", args, False, splits["val"])
    test_ds = _window_ds(index, "test", args, False, splits["test"])
    print(f"  skipped as shorter than 20 frames: {train_ds.skipped + val_ds.skipped + test_ds.skipped}", flush=True)

    torch.manual_seed(args.seed)
    model = E.ARCHS[args.arch](len(L.STYLES), len(L.CONTENTS), hidden=args.hidden, layers=args.layers,
                               dropout=args.dropout)
    # input normalisation from the training windows only
    with torch.no_grad():
        feats = [index.data(c).features for c in train_eval.clips]
        xs = []
        for f in feats:
            w, m = E.windows_of(f, args.window, args.stride)
            xs.append(E.root_relative_joints(w, m)[m])
        x = torch.cat(xs)
        model.set_input_stats(x.mean(0), x.std(0))
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    config = {k: getattr(args, k) for k in ("seed", "samples_per_epoch", "batch", "lr", "weight_decay", "window",
                                            "min_len", "stride", "hidden", "layers", "dropout", "noise", "mirror",
                                            "limit_clips", "arch")}
    state_path = state_dir / "train_state.pt"
    history: list[dict] = []
    start_epoch, best_score, best_epoch, best_state, train_s = 0, -1.0, -1, None, 0.0
    if state_path.is_file() and not args.no_resume:
        st = torch.load(state_path, map_location="cpu", weights_only=True)
        if st.get("config") == config and st.get("split_sha1") == record["sha1"]:
            model.load_state_dict(st["model"])
            opt.load_state_dict(st["opt"])
            history, start_epoch = list(st["history"]), int(st["epoch"]) + 1
            best_score, best_epoch, best_state = float(st["best_score"]), int(st["best_epoch"]), st["best_state"]
            train_s = float(st["train_s"])
            print(f"  resumed from {state_path} at epoch {start_epoch} (best {best_score:.4f} @ {best_epoch})", flush=True)
        else:
            print(f"  {state_path} is for another config or split: starting afresh", flush=True)

    n_batches = math.ceil(args.samples_per_epoch / args.batch)
    for epoch in range(start_epoch, args.epochs):
        if best_epoch >= 0 and epoch - best_epoch > args.patience:
            break
        t0 = time.time()
        torch.manual_seed(args.seed * 1000 + epoch)
        train_ds.set_epoch(epoch)
        model.train()
        tot, n = 0.0, 0
        for b in range(n_batches):
            idx = range(b * args.batch, min((b + 1) * args.batch, args.samples_per_epoch))
            batch = train_ds.batch(list(idx))
            x = E.root_relative_joints(batch["features"], batch["mask"])
            content = batch["content"]
            if args.mirror > 0:
                x, content = mirror_windows(x, content, args.mirror, list(L.CONTENTS))
            if args.noise > 0:
                x = x + args.noise * torch.randn_like(x) * batch["mask"][..., None]
            emb = model.encode_joints(x, batch["mask"])
            h = model.drop(emb)
            loss = Fn.cross_entropy(model.style_head(h), batch["style"]) + \
                Fn.cross_entropy(model.content_head(h), content)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += loss.item() * len(idx)
            n += len(idx)
        model.eval()
        val, _ = _evaluate(model, val_ds)
        train_s += time.time() - t0
        score = 0.5 * (val["style_win"] + val["content_win"])
        row = {"epoch": epoch, "train_loss": tot / n, **{f"val_{k}": v for k, v in val.items() if "_" in k and k[0] in "sc"},
               "epoch_s": time.time() - t0}
        history.append(row)
        improved = score > best_score
        if improved:
            best_score, best_epoch = score, epoch
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        print(f"  epoch {epoch:3d}  loss {row['train_loss']:.4f}  val style {val['style_win']:.3f}/{val['style_clip']:.3f}"
              f"  content {val['content_win']:.3f}/{val['content_clip']:.3f} (win/clip)  {row['epoch_s']:.1f} s"
              f"{'  *' if improved else ''}", flush=True)
        tmp = state_path.with_suffix(".tmp")
        torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "epoch": epoch, "history": history,
                    "best_score": best_score, "best_epoch": best_epoch, "best_state": best_state, "config": config,
                    "split_sha1": record["sha1"], "train_s": train_s}, tmp)
        os.replace(tmp, state_path)
        with open(out / "curves.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(history[0]))
            w.writeheader()
            w.writerows(history)
    if best_state is None:
        raise RuntimeError("no epoch was trained (epochs must be >= 1)")
    _plot_curves(history, out / "curves.png")

    model.load_state_dict(best_state)
    model.eval()
    val, _ = _evaluate(model, val_ds)
    test, test_out = _evaluate(model, test_ds)
    by_ds = {}
    for name in L.DATASETS:
        cl = [c for c in test_ds.clips if c.dataset == name]
        if cl:
            by_ds[name] = _evaluate(model, _window_ds(index, "test", args, False, cl))[0]
    styles = np.array([c.style_id for c in test_ds.clips])
    contents = np.array([c.content_id for c in test_ds.clips])
    wc = test_out["win_clip"]
    train_emb = E.score_clips(model, [index.data(c).features for c in train_eval.clips], args.window, args.stride)["embedding"]
    emb = test_out["embedding"]
    d1 = np.array([c.dataset == "dataset-1" for c in test_ds.clips])
    metrics = {
        "checkpoint": CKPT_NAME,
        "test": test, "val": val, "test_by_dataset": by_ds,
        "chance": {"style": _chance(styles[wc]), "content": _chance(contents[wc]),
                   "style_clips": _chance(styles), "content_clips": _chance(contents)},
        "fmd": {"test_vs_test": E.fmd(emb, emb), "test_vs_train": E.fmd(emb, train_emb),
                "d1_vs_d2_test": E.fmd(emb[d1], emb[~d1]) if 2 <= d1.sum() <= len(d1) - 2 else float("nan")},
        "best_epoch": best_epoch, "epochs_run": len(history), "train_wall_s": train_s,
        "total_wall_s": time.time() - t_start, "threads": args.threads, "window": args.window,
        "stride": args.stride, "split_sha1": record["sha1"], "split_counts": record["counts"], "config": config,
        "skipped_short_clips": train_ds.skipped + val_ds.skipped + test_ds.skipped,
    }
    meta = {"split_sha1": record["sha1"], "seed": args.seed, "window": args.window, "stride": args.stride,
            "fps": D.FPS, "pipeline": D.PIPELINE_VERSION, "best_epoch": best_epoch,
            "test_style_clip": test["style_clip"], "test_content_clip": test["content_clip"],
            "test_style_win": test["style_win"], "test_content_win": test["content_win"]}
    E.save_eval_net(out / CKPT_NAME, model, L.STYLES, L.CONTENTS, meta)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    block = _card_block(metrics)
    if args.card and not update_card(Path(args.card), block):
        print(f"  {args.card}: no metric markers found; block not written", file=sys.stderr)
    print(block, flush=True)
    print(f"[eval_classifiers] wrote {out / CKPT_NAME} ({(out / CKPT_NAME).stat().st_size / 1e6:.2f} MB) in "
          f"{time.time() - t_start:.0f} s", flush=True)
    return metrics


if __name__ == "__main__":
    main()
