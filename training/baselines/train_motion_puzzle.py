"""Train the Motion Puzzle-style baseline (style_gen_node/models/motion_puzzle.py).

    python -m training.baselines.train_motion_puzzle --out models/generator --steps 5000 --threads 1

Data: pairs of equally long windows (40-120 frames, one length per batch) of the training split, A and B of
different styles (``training.baselines.PairWindows``), normalised with the statistics of ``<out>/vae.pt``.
Loss (the paper's reconstruction + cycle consistency, simplified):
  rec      SmoothL1(D(C(A), S(A)), A) on features + w_joint x on joints J(.) (metres)
  swap     Y = D(C(A), S(B)): its style codes S(Y) match S(B) (L1; the style encoder's weights held fixed for
           this term, so it cannot be met by shrinking the codes) and its content code C(Y) matches C(A)
  cycle    D(C(Y), S(A)) reconstructs A (features + joints)
  foot     the contact loss of training/generator/physics.py on J(Y) against A's stance frames (Y keeps A's
           path, so A's planted feet should stay planted)
  supcon   a supervised contrastive term on the flattened part codes of A and B with their style labels
           (weight 0.1; 0 turns it off: Motion Puzzle itself is trained without style labels)
Validation: the same losses on a fixed batch of the val split. Resumable from ``--state-dir``
(runs/baselines/motion_puzzle); writes ``<state-dir>/curves.csv`` and ``<out>/motion_puzzle.pt`` every
``--export-every`` steps and at the end.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as Fn
from torch.func import functional_call

from human_motion import features as F
from style_gen_node.baselines import MOTION_PUZZLE_FILE
from style_gen_node.models.common import count_parameters
from style_gen_node.models.motion_puzzle import SIZES, MotionPuzzle
from style_gen_node.models.style_encoder import supcon_loss
from training.generator import common as C
from training.generator import physics as P

from . import PairWindows, data_summary, export, frozen_stats, resume, run_parser

NAME = "motion_puzzle"


def parse_args(argv=None):
    p = run_parser(__doc__, NAME, steps=5000, batch=16, lr=2e-4, val_every=250, export_every=1000)
    p.add_argument("--min-len", type=int, default=40)
    p.add_argument("--max-len", type=int, default=120)
    p.add_argument("--w-joint", type=float, default=1.0)
    p.add_argument("--w-style", type=float, default=1.0, help="swap: S(Y) vs S(B)")
    p.add_argument("--w-content", type=float, default=1.0, help="swap: C(Y) vs C(A)")
    p.add_argument("--w-cycle", type=float, default=1.0)
    p.add_argument("--w-foot", type=float, default=10.0)
    p.add_argument("--w-supcon", type=float, default=0.1)
    return p.parse_args(argv)


def fixed_style_codes(model: MotionPuzzle, x: torch.Tensor) -> torch.Tensor:
    """``model.style_codes`` with the style encoder's weights detached (gradients reach only ``x``)."""
    h = x.transpose(1, 2)
    out = []
    for br, c in zip(model.s_branches, model.columns()):
        params = {k: v.detach() for k, v in br.named_parameters()}
        out.append(functional_call(br, params, (h[:, c],)))
    return torch.stack(out, dim=1)


def _feat_joint(pred, ref, mean, std, w_joint):
    l_f = Fn.smooth_l1_loss(pred, ref)
    l_j = Fn.smooth_l1_loss(F.recover_from_ric(pred * std + mean), F.recover_from_ric(ref * std + mean))
    return l_f, l_j, l_f + w_joint * l_j


def puzzle_loss(model: MotionPuzzle, a: torch.Tensor, b: torch.Tensor, mean: torch.Tensor, std: torch.Tensor,
                style_a: torch.Tensor | None = None, style_b: torch.Tensor | None = None, w_joint: float = 1.0,
                w_style: float = 1.0, w_content: float = 1.0, w_cycle: float = 1.0, w_foot: float = 10.0,
                w_supcon: float = 0.1) -> tuple[torch.Tensor, dict]:
    """a, b (B, L, 263) normalised windows of different styles (same L)."""
    T = a.shape[1]
    traj = a[..., 0:model.cfg.traj_dim]
    ca, sa, sb = model.content_code(a), model.style_codes(a), model.style_codes(b)
    rec = model.decode(ca, traj, sa, T)
    l_rf, l_rj, l_rec = _feat_joint(rec, a, mean, std, w_joint)
    y = model.decode(ca, traj, sb, T)
    l_sty = (fixed_style_codes(model, y) - sb.detach()).abs().mean()
    cy = model.content_code(y)
    l_cnt = (cy - ca.detach()).abs().mean()
    cyc = model.decode(cy, traj, sa, T)
    _, l_cj, l_cyc = _feat_joint(cyc, a, mean, std, w_joint)
    total = l_rec + w_style * l_sty + w_content * l_cnt + w_cycle * l_cyc
    parts = {"rec": l_rf.item(), "rec_joint": l_rj.item(), "style": l_sty.item(), "content": l_cnt.item(),
             "cycle": l_cyc.item()}
    if w_foot > 0:
        l_foot = P.contact_loss(F.recover_from_ric(y * std + mean), F.recover_from_ric(a * std + mean)).mean()
        total = total + w_foot * l_foot
        parts["foot"] = l_foot.item()
    if w_supcon > 0 and style_a is not None and style_b is not None:
        codes = Fn.normalize(torch.cat([sa, sb]).flatten(1), dim=-1)
        l_sup = supcon_loss(codes, torch.cat([style_a, style_b]).to(codes.device))
        total = total + w_supcon * l_sup
        parts["supcon"] = l_sup.item()
    parts["loss"] = total.item()
    return total, parts


def _weights(a) -> dict:
    return {"w_joint": a.w_joint, "w_style": a.w_style, "w_content": a.w_content, "w_cycle": a.w_cycle,
            "w_foot": a.w_foot, "w_supcon": a.w_supcon}


def main(argv=None, index=None) -> int:
    """``index``: an already loaded MotionIndex (tests); default: the one of ``--data``/``--seed``."""
    a = parse_args(argv)
    device, t_start = C.start_run(a)
    stats, vck = frozen_stats(a.out)
    index = index or C.load_index(a.data, a.seed, a.cache)
    train = PairWindows(index, "train", stats, a.min_len, a.max_len, a.seed)
    val = PairWindows(index, "val", stats, a.min_len, a.max_len, a.seed + 1)
    cfg = SIZES[a.size]
    mean = torch.as_tensor(stats.mean, dtype=torch.float32, device=device)
    std = torch.as_tensor(stats.std, dtype=torch.float32, device=device)
    model = MotionPuzzle(cfg).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    state = a.state_dir / "last.pt"
    step, extra = resume(state, model, opt, device, vck["uid"], NAME)
    wall0 = float(extra.get("wall_s", 0.0))
    print(f"[{NAME}] {count_parameters(model) / 1e6:.2f} M parameters, {len(train.clips)} training clips, "
          f"device {device}", flush=True)
    fields = ["loss", "rec", "rec_joint", "style", "content", "cycle", "foot", "supcon",
              "val_loss", "val_rec", "val_rec_joint", "val_style", "val_cycle"]
    log = C.CurveLog(a.state_dir / "curves.csv", fields, step)
    prog = C.Progress(NAME, a.steps, step, a.log_every)
    vb = val.batch(0, 32, length=(a.min_len + a.max_len) // 2)
    w = _weights(a)

    def validate() -> dict:
        model.eval()
        with torch.no_grad():
            _, vp = puzzle_loss(model, vb["a"].to(device), vb["b"].to(device), mean, std, vb["style_a"],
                                vb["style_b"], **w)
        model.train()
        return {f"val_{k}": vp[k] for k in ("loss", "rec", "rec_joint", "style", "cycle")}

    def write(step: int, vals: dict, wall: float) -> Path:
        meta = {"batch": a.batch, "lr": a.lr, "size": a.size, "seed": a.seed, "window": [a.min_len, a.max_len],
                "train_wall_s": wall, "data": data_summary(index, len(train.clips)),
                "stats_from": "vae.pt", **w, **vals}
        return export(a.out / MOTION_PUZZLE_FILE, NAME, model, cfg, vck, step, meta)

    def batch_loss(step: int) -> tuple[torch.Tensor, dict]:
        b = train.batch(step, a.batch)
        return puzzle_loss(model, b["a"].to(device), b["b"].to(device), mean, std, b["style_a"], b["style_b"], **w)

    out, vals = C.train_loop(a, model, opt, step, state, wall0, batch_loss, validate, log, prog, write,
                           {"vae_uid": vck["uid"]}, shown=("loss", "rec", "style", "cycle", "foot"))
    print(f"[{NAME}] wrote {out} at step {step}: {vals} ({time.time() - t_start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
