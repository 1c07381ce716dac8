"""Train the style encoder on style labels (supervised contrastive on ~3 s windows), then freeze it.

    python -m training.generator.train_style_encoder --out models/generator --steps 6000

Windows of 40-60 frames from the training split, styles drawn uniformly (MotionWindowDataset), normalised
with the training statistics; loss = SupCon (temperature 0.1) + 0.1 * CE of a linear probe (monitoring
only; the denoiser sees the unit embedding). Validation: nearest-prototype style accuracy of val windows
against train-window prototypes. Independent of the evaluation network (models/eval), which is never
used here. Writes ``<out>/style_encoder.pt``; resumable like the other scripts.
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from dataclasses import replace
from pathlib import Path

import torch
import torch.nn.functional as Fn

from style_gen_node.models.common import checkpoint_payload, count_parameters
from style_gen_node.models.style_encoder import StyleEncoder, supcon_loss
from human_motion import labels as L
from training import datasets as TD
from style_gen_node.pipeline import STYLE_FILE

from . import common as C
from .configs import SIZES


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    C.add_run_args(p, state_dir=Path("runs/generator/style_encoder"), steps=6000, batch=64, lr=1e-3, val_every=500)
    p.add_argument("--temperature", type=float, default=0.1)
    p.add_argument("--w-probe", type=float, default=0.1)
    p.add_argument("--noise", type=float, default=0.02, help="Gaussian noise on normalised features")
    return p.parse_args(argv)


def normalise_batch(b: dict, mean: torch.Tensor, std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    m = b["mask"]
    return ((b["features"] - mean) / std) * m[..., None], m


def style_loss(enc: StyleEncoder, x, mask, labels, temperature: float = 0.1, w_probe: float = 0.1):
    emb = enc.embed(x, mask)
    l_con = supcon_loss(emb, labels, temperature)
    l_probe = Fn.cross_entropy(enc.probe(emb), labels)
    total = l_con + w_probe * l_probe
    acc = (enc.probe(emb).argmax(-1) == labels).float().mean()
    return total, {"loss": total.item(), "supcon": l_con.item(), "probe_ce": l_probe.item(), "probe_acc": acc.item()}


@torch.no_grad()
def evaluate(enc, train_ds, val_ds, mean, std, device, n_train: int = 1024) -> dict:
    enc.eval()

    def embed(ds, idx):
        out, labels = [], []
        for s in range(0, len(idx), 128):
            b = ds.batch(idx[s:s + 128])
            x, m = normalise_batch(b, mean, std)
            out.append(enc.embed(x.to(device), m.to(device)).cpu())
            labels.append(b["style"])
        return torch.cat(out), torch.cat(labels)

    te, tl = embed(train_ds, list(range(min(n_train, len(train_ds)))))
    ve, vl = embed(val_ds, list(range(len(val_ds))))
    classes = sorted(set(tl.tolist()))
    protos = Fn.normalize(torch.stack([te[tl == k].mean(0) for k in classes]), dim=-1)
    pred = torch.as_tensor(classes)[(ve @ protos.t()).argmax(-1)]
    enc.train()
    return {"val_proto_acc": (pred == vl).float().mean().item()}


def main(argv=None) -> int:
    a = parse_args(argv)
    device, t_start = C.start_run(a)
    index = C.load_index(a.data, a.seed, a.cache)
    stats = index.feature_stats("train")
    cfg = replace(SIZES[a.size]["style_encoder"], num_styles=len(L.STYLES))
    mean = torch.as_tensor(stats.mean, dtype=torch.float32)
    std = torch.as_tensor(stats.std, dtype=torch.float32)
    train_ds = TD.MotionWindowDataset(index, "train", window=cfg.window, train=True, samples_per_epoch=a.batch * 100,
                                     seed=a.seed)
    probe_ds = TD.MotionWindowDataset(index, "train", window=cfg.window, train=False, seed=a.seed)
    val_ds = TD.MotionWindowDataset(index, "val", window=cfg.window, train=False, seed=a.seed)
    enc = StyleEncoder(cfg).to(device)
    opt = torch.optim.AdamW(enc.parameters(), lr=a.lr, weight_decay=1e-4)
    state = a.state_dir / "last.pt"
    step, extra = C.load_state(state, enc, opt, device)
    wall0 = float(extra.get("wall_s", 0.0))
    if step:
        print(f"[style] resuming from {state} at step {step}", flush=True)
    print(f"[style] {count_parameters(enc) / 1e6:.2f} M parameters, {len(train_ds.clips)} clips, device {device}", flush=True)
    log = C.CurveLog(a.state_dir / "curves.csv", ["loss", "supcon", "probe_ce", "probe_acc", "val_proto_acc"], step)
    prog = C.Progress("style", a.steps, step, a.log_every)
    per_epoch = len(train_ds) // a.batch
    g = torch.Generator().manual_seed(a.seed)

    def batch_loss(step: int):
        train_ds.set_epoch(step // per_epoch)
        i0 = (step % per_epoch) * a.batch
        b = train_ds.batch(list(range(i0, i0 + a.batch)))
        x, m = normalise_batch(b, mean, std)
        x = x + a.noise * torch.randn(x.shape, generator=g) * m[..., None]
        return style_loss(enc, x.to(device), m.to(device), b["style"].to(device), a.temperature, a.w_probe)

    def write(step: int, vals: dict, wall_s: float):
        meta = {"steps": step, "batch": a.batch, "lr": a.lr, "size": a.size, "seed": a.seed,
                "train_wall_s": wall_s, "split_sha1": index.record()["sha1"],
                "params": count_parameters(enc), "styles": list(L.STYLES), **vals}
        payload = checkpoint_payload("style_encoder", enc.cpu(), cfg, trained=step > 0, uid=uuid.uuid4().hex,
                                     meta=meta)
        enc.to(device)
        C.atomic_save(payload, a.out / STYLE_FILE)
        return a.out / STYLE_FILE

    _, vals = C.train_loop(a, enc, opt, step, state, wall0, batch_loss,
                           lambda: evaluate(enc, probe_ds, val_ds, mean, std, device), log, prog, write)
    print(f"[style] wrote {a.out / STYLE_FILE}: {vals} ({time.time() - t_start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
