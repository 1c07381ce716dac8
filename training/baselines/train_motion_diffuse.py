"""Train the MotionDiffuse-style baseline (style_gen_node/models/motion_diffuse.py).

    python -m training.baselines.train_motion_diffuse --out models/generator --steps 4000 --threads 1

Data: whole training-split clips (random 200-frame crops of longer ones; ``training.datasets.StyleTransferDataset``
with the content's own style), normalised with the statistics of ``<out>/vae.pt``, padded to the longest item of
the batch with a mask. Conditions: the clip's content label and style label (vocabularies of the training
split, stored in the checkpoint's config), each dropped with probability ``--p-drop`` (classifier-free
guidance). Loss: masked MSE of the network's prediction (x0 by default, see the model's docstring) at a uniform
timestep. Validation: the same MSE on a fixed val batch at fixed timesteps without dropping (val labels outside the training vocabulary count as 'no label'). Resumable from
``--state-dir`` (runs/baselines/motion_diffuse); writes ``<state-dir>/curves.csv`` and ``<out>/motion_diffuse.pt``
every ``--export-every`` steps and at the end.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from human_motion.labels import CONTENTS, STYLES
from style_gen_node.baselines import MOTION_DIFFUSE_FILE
from style_gen_node.models.common import count_parameters
from style_gen_node.models.motion_diffuse import NULL, SIZES, MotionDiffuse, diffusion_loss
from training import datasets as TD
from training.generator import common as C

from . import data_summary, export, frozen_stats, resume, run_parser, vocabularies

NAME = "motion_diffuse"


def parse_args(argv=None):
    p = run_parser(__doc__, NAME, steps=4000, batch=16, lr=2e-4, val_every=250, export_every=1000)
    p.add_argument("--p-drop", type=float, default=None, help="label drop probability (config default 0.1)")
    p.add_argument("--guidance", type=float, default=None, help="CFG weight at lambda = 1 (config default 2.5)")
    p.add_argument("--prediction", choices=["x0", "eps"], default=None, help="network target (config default x0)")
    return p.parse_args(argv)


def token_tables(contents: list[str], styles: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """Global label ids (human_motion.labels) -> the model's tokens (0 for a label outside the vocabulary)."""
    ct = torch.tensor([contents.index(c) + 1 if c in contents else NULL for c in CONTENTS])
    st = torch.tensor([styles.index(s) + 1 if s in styles else NULL for s in STYLES])
    return ct, st


def labelled_batch(items: list[dict], ct: torch.Tensor, st: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(x (B, T, 263), mask (B, T), cond (B, 2)) with T the longest item."""
    b = C.collate(items)
    T = int(b["mask"].sum(1).max())
    cond = torch.stack([ct[b["content_label"]], st[b["style"]]], dim=1)
    return b["content"][:, :T], b["mask"][:, :T], cond


def main(argv=None, index=None) -> int:
    """``index``: an already loaded MotionIndex (tests); default: the one of ``--data``/``--seed``."""
    a = parse_args(argv)
    device, t_start = C.start_run(a)
    stats, vck = frozen_stats(a.out)
    index = index or C.load_index(a.data, a.seed, a.cache)
    contents, styles = vocabularies(index)
    over = {k: v for k, v in (("p_drop", a.p_drop), ("guidance", a.guidance), ("prediction", a.prediction)) if v is not None}
    cfg = replace(SIZES[a.size], contents=contents, styles=styles, **over)
    train_ds = TD.StyleTransferDataset(index, "train", window=cfg.max_frames, stats=stats, target="same", seed=a.seed)
    val_ds = TD.StyleTransferDataset(index, "val", window=cfg.max_frames, stats=stats, target="same",
                                    exemplar_split="val", random_crop=False, seed=a.seed)
    ct, st = token_tables(contents, styles)
    model = MotionDiffuse(cfg).to(device)
    sched = cfg.schedule()
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    state = a.state_dir / "last.pt"
    step, extra = resume(state, model, opt, device, vck["uid"], NAME)
    if step and extra.get("vocab") not in (None, [contents, styles]):
        raise SystemExit(f"{state} was trained with other label vocabularies: pass a new --state-dir")
    wall0 = float(extra.get("wall_s", 0.0))
    print(f"[{NAME}] {count_parameters(model) / 1e6:.2f} M parameters, {len(train_ds)} training clips, "
          f"{len(contents)} contents x {len(styles)} styles, device {device}", flush=True)
    log = C.CurveLog(a.state_dir / "curves.csv", ["loss", "val_mse"], step)
    prog = C.Progress(NAME, a.steps, step, a.log_every)
    vx, vm, vc = labelled_batch([val_ds[i] for i in range(min(len(val_ds), 48))], ct, st)
    vt = torch.linspace(0, sched.num_train_timesteps - 1, vx.shape[0]).long()
    gen = torch.Generator().manual_seed(a.seed * 1000 + step)

    def validate() -> dict:
        model.eval()
        with torch.no_grad():
            v = diffusion_loss(model, sched, vx.to(device), vm.to(device), vc.to(device),
                               torch.Generator().manual_seed(123), t=vt, drop=False)
        model.train()
        return {"val_mse": v.item()}

    def write(step: int, vals: dict, wall: float) -> Path:
        meta = {"batch": a.batch, "lr": a.lr, "size": a.size, "seed": a.seed,
                "train_wall_s": wall, "data": data_summary(index, len(train_ds)),
                "stats_from": "vae.pt", **vals}
        return export(a.out / MOTION_DIFFUSE_FILE, NAME, model, cfg, vck, step, meta)

    def batch_loss(step: int) -> tuple[torch.Tensor, dict]:
        train_ds.set_epoch(step)
        rng = np.random.default_rng([a.seed, step])
        x, m, c = labelled_batch([train_ds[int(i)] for i in rng.integers(0, len(train_ds), a.batch)], ct, st)
        loss = diffusion_loss(model, sched, x.to(device), m.to(device), c.to(device), gen)
        return loss, {"loss": loss.item()}

    out, vals = C.train_loop(a, model, opt, step, state, wall0, batch_loss, validate, log, prog, write,
                           {"vae_uid": vck["uid"], "vocab": [contents, styles]})
    print(f"[{NAME}] wrote {out} at step {step}: {vals} ({time.time() - t_start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
