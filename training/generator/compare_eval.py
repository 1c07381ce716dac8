"""The paper's comparison table (table 2): the full model against the MCM-LDM-, Motion Puzzle- and MotionDiffuse-style
baselines under one protocol: generate -> convert to G1 references -> closed-loop tracking.

    python -m training.generator.compare_eval --actions 16 --rollouts 64 --out reports/evaluation/comparison.json

Actions: walking content clips of the dataset-2 test split, each with a dataset-2 exemplar of another style and a seed
(``protocol.select_actions``), cropped to ``--frames`` (default 80 = 4 s, so that 4 rows x 16 actions x 64 rollouts fit
these 2 cores); every row generates from the same actions and seeds. Per row: FMD (judge 1's embedding against the real
dataset-2 training clips), CRA, SRA and leakage (the content's own style recognised) by both judges, FSF / A_pos /
J_pos on the decoded joints, and the simulated success of the shipped walk tracker (1 kHz PD, the bridge's
randomisation and pushes; ``training.tracker.evaluate``), a reference the retargeter or its feasibility filter refuses
counted as ``--rollouts`` failures. MotionDiffuse-style has no exemplar input: it is conditioned on the content label
and the exemplar's style label (the data's labels standing in for the paper's text prompt), so its style figures
measure label conditioning, not exemplar transfer (the paper reports only its robot metrics). Also writes a paired
account (per action: SR, SRA hit, FSF of the full model against each baseline). Resumable: generated sets, references
and rollouts are cached under ``--cache``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from styleg1_common.paths import DEPLOYED_TRACKER_POLICY
from .protocol import WALKING, select_actions

# paper table 2 (16 actions x 256 rollouts; Sim. SR on the robot-oriented protocol)
PAPER = {
    "motion_diffuse": {"label": "MotionDiffuse", "SR": 0.2793},
    "motion_puzzle": {"label": "Motion Puzzle", "FMD": 113.31, "CRA": 0.2631, "SRA": 0.4633, "SR": 0.6714},
    "mcm_ldm": {"label": "MCM-LDM", "SRA": 0.5866, "SR": 0.5981},
    "full": {"label": "proposed", "SRA": 0.5555, "SR": 0.9602},
}
ROWS = ("full", "mcm_ldm", "motion_puzzle", "motion_diffuse")
ROW_FILES = {"full": "denoiser.pt", "mcm_ldm": "denoiser_mcm_ldm.pt", "motion_puzzle": "motion_puzzle.pt",
             "motion_diffuse": "motion_diffuse.pt"}


def row_tag(name: str, model_dir: Path) -> str:
    """``<row>-<first 8 hex of its checkpoint's sha256>``: a replaced checkpoint is generated and tracked again."""
    import hashlib

    f = Path(model_dir) / ROW_FILES[name]
    return f"{name}-{hashlib.sha256(f.read_bytes()).hexdigest()[:8]}" if f.is_file() else name


def comparison_actions(index, n: int, seed: int, frames: int):
    out, draw = [], 4 * n
    while len(out) < n:
        acts = [a for a in select_actions(index, draw, seed, split="test", dataset="dataset-2")
                if a.content_label in WALKING]
        out = acts[:n]
        if len(out) < n and draw > 64 * n:
            raise ValueError(f"only {len(out)} walking actions in the dataset-2 test split")
        draw *= 2
    return [replace(a, frames=int(min(a.frames, frames))) for a in out]


def load_row(name: str, model_dir: Path):
    """(bundle, lambda, embed override or None) for a row."""
    from style_gen_node.pipeline import GeneratorBundle

    from .configs import VARIANTS

    if name == "full":
        return GeneratorBundle.load(model_dir), 1.0, None
    if name == "mcm_ldm":
        return GeneratorBundle.load(model_dir, VARIANTS["mcm_ldm"].out_file), VARIANTS["mcm_ldm"].eval_guidance, None
    from style_gen_node.baselines import MotionDiffuseBundle, MotionPuzzleBundle

    if name == "motion_puzzle":
        return MotionPuzzleBundle.load(model_dir), 1.0, None
    if name == "motion_diffuse":
        b = MotionDiffuseBundle.load(model_dir)
        return b, 1.0, lambda a: b.label_condition(a.content_label, a.target_style)[0]
    raise ValueError(f"unknown row {name!r}; rows: {ROWS}")


def simulate(joints: list[np.ndarray], tag: str, policy: Path, rollouts: int, workers: int, work: Path) -> dict:
    """Per action: success over ``rollouts`` seeded rollouts (a refused reference: all failures)."""
    from retarget_node.core import retarget_generated_why
    from training.tracker.evaluate import evaluate

    work.mkdir(parents=True, exist_ok=True)
    files, why = {}, {}
    for i, j in enumerate(joints):
        f = work / f"{tag}-{i:03d}.npz"
        if not f.is_file():
            ref, reason = retarget_generated_why(j, f"{tag}-{i:03d}")
            if ref is None:
                why[i] = reason
                continue
            ref.save(f)
        files[i] = f
    per = np.zeros(len(joints))
    err = np.full(len(joints), np.nan)
    if files:
        ev = evaluate(policy, [files[i] for i in sorted(files)], rollouts, workers, seed=9000)
        by: dict[str, list] = {}
        for r in ev["results"]:
            by.setdefault(r["reference"], []).append(r)
        for i in files:
            rs = by.get(f"{tag}-{i:03d}", [])
            per[i] = np.mean([r["success"] for r in rs]) if rs else 0.0
            err[i] = np.mean([r["tracking_error"] for r in rs]) if rs else np.nan
    return {"per_action_sr": per.tolist(), "per_action_error": err.tolist(), "refused": {str(k): v for k, v in why.items()},
            "SR": float(per.mean()), "tracking_error": float(np.nanmean(err)) if np.isfinite(err).any() else float("nan")}


def main(argv: list[str] | None = None) -> int:
    import torch

    from human_motion import eval_nets as E
    from training.tracker.evaluate import policy_fingerprint

    from . import common as C
    from .protocol import generate_set
    from .scores import JUDGES, load_judges, per_action_kinematics, recognition_scores

    ap = argparse.ArgumentParser(prog="training.generator.compare_eval", description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--rows", nargs="*", default=list(ROWS), choices=ROWS)
    ap.add_argument("--actions", type=int, default=16)
    ap.add_argument("--rollouts", type=int, default=64)
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cache", type=Path, default=Path("runs/compare_eval"))
    ap.add_argument("--out", type=Path, default=Path("reports/evaluation/comparison.json"))
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.monotonic()
    index = C.load_index(None, 0)
    actions = comparison_actions(index, a.actions, a.seed, a.frames)
    cache = a.cache / f"a{a.actions}_s{a.seed}_f{a.frames}"
    cache.mkdir(parents=True, exist_ok=True)
    (cache / "actions.json").write_text(json.dumps([asdict(x) for x in actions], indent=1))
    judges = load_judges(JUDGES)
    net, ck = judges[0]
    real = [index.data(c).features for c in index.clips("train") if c.dataset == "dataset-2"
            and index.data(c).features.shape[0] >= 60]
    real_emb = E.score_clips(net, real)["embedding"]
    content = [index.data(x.content).features[:x.frames] for x in actions]
    ref_row = {"name": "real content clips", **recognition_scores(net, ck, content, actions, real_emb)}
    from human_motion import features as F

    kin_real = per_action_kinematics([F.joints_from_features(f) for f in content])
    ref_row.update({k: float(np.mean(v)) for k, v in kin_real.items() if k != "contact_pairs"})
    sha = policy_fingerprint(a.policy)
    rows = []
    for name in a.rows:
        tag = row_tag(name, a.model_dir)
        gen_file, sim_file = cache / f"{tag}.npz", cache / f"{tag}_sim_r{a.rollouts}.json"
        try:
            bundle, lam, embed = load_row(name, a.model_dir)
        except Exception as e:  # noqa: BLE001 - a missing baseline is reported, the others still run
            print(f"[compare_eval] {name}: not available ({e})", flush=True)
            continue
        if gen_file.is_file():
            z = np.load(gen_file)
            gens = [{"features": z[f"f{i}"], "joints": z[f"j{i}"]} for i in range(len(actions))]
            gen_s = float(z["gen_s"])
        else:
            from style_gen_node.pipeline import PRODUCT_SAMPLER

            t = time.monotonic()
            gens = generate_set(bundle, index, actions, lam, None, embed=embed, sampler=PRODUCT_SAMPLER)
            gen_s = (time.monotonic() - t) / len(actions)
            np.savez_compressed(gen_file, gen_s=gen_s, **{f"f{i}": g["features"] for i, g in enumerate(gens)},
                                **{f"j{i}": g["joints"] for i, g in enumerate(gens)})
        feats, joints = [g["features"] for g in gens], [g["joints"] for g in gens]
        row = {"name": name, "checkpoint": tag, "lambda": lam, "gen_s_per_motion": gen_s}
        for k, (jn, jck) in enumerate(judges):
            r = recognition_scores(jn, jck, feats, actions, real_emb if k == 0 else None)
            sfx = "" if k == 0 else f"_judge{k + 1}"
            row.update({f"CRA{sfx}": r["CRA"], f"SRA{sfx}": r["SRA"], f"leakage{sfx}": r["SRA_content_style"]})
            if k == 0:
                row["FMD"] = r["FMD"]
        styles = list(ck["styles"])
        pred = E.score_clips(net, [np.asarray(f, dtype=np.float32) for f in feats])["style_logits"].argmax(-1)
        row["per_action_sra"] = [int(p == styles.index(x.target_style)) for p, x in zip(pred, actions)]
        kin = per_action_kinematics(joints)
        row.update({k: float(np.mean(v)) for k, v in kin.items() if k != "contact_pairs"})
        row["per_action_fsf"] = kin["FSF"].tolist()
        sim = json.loads(sim_file.read_text()) if sim_file.is_file() else {}
        if sim.get("policy_sha") != sha:
            sim = simulate(joints, tag, a.policy, a.rollouts, a.workers, cache / "refs")
            sim["policy_sha"] = sha
            sim_file.write_text(json.dumps(sim, indent=1))
        row.update(sim)
        rows.append(row)
        print(f"[compare_eval] {name}: FMD {row['FMD']:.0f} CRA {100 * row['CRA']:.1f} % SRA {100 * row['SRA']:.1f} % "
              f"(judge 2 {100 * row.get('SRA_judge2', float('nan')):.1f} %) FSF {row['FSF']:.4f} SR "
              f"{100 * row['SR']:.1f} % ({len(row['refused'])} refused)", flush=True)
    wall = time.monotonic() - t0
    command = " ".join(["python -m training.generator.compare_eval"] + (argv if argv is not None else sys.argv[1:]))
    out = {"command": command, "actions": len(actions), "rollouts": a.rollouts, "frames": a.frames,
           "policy": str(a.policy), "policy_sha": sha, "wall_s": wall, "reference": ref_row, "rows": rows,
           "paper": PAPER}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1, default=float))
    a.out.with_suffix(".md").write_text(report_md(out))
    print(report_md(out))
    return 0


def _pct(v) -> str:
    return "–" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{100 * v:.1f} %"


def report_md(out: dict) -> str:
    rows, paper = out["rows"], out["paper"]
    lines = ["# Comparison table (paper table 2), one protocol for every row", "",
             f"Command: `{out['command']}`; {out['actions']} dataset-2 test walking actions (content clip x exemplar of "
             f"another style x seed, {out['frames'] / 20:g} s each) x {out['rollouts']} rollouts of the shipped walk "
             f"tracker per row (policy `{out['policy']}`); a refused reference counts as failed rollouts; wall "
             f"{out['wall_s']:.0f} s. Paper figures (16 actions x 256 rollouts, its own data and robot) in brackets.", "",
             "| model | FMD | CRA | SRA | SRA judge 2 | leakage | FSF | A_pos | J_pos | Sim. SR | refused | tracking error |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    r0 = out["reference"]
    lines.append(f"| real content clips | {r0['FMD']:.0f} | {_pct(r0['CRA'])} | {_pct(r0['SRA'])} | | "
                 f"{_pct(r0['SRA_content_style'])} | {r0['FSF']:.4f} | {r0['A_pos']:.3f} | {r0['J_pos']:.3f} | | | |")
    for r in rows:
        p = paper.get(r["name"], {})

        def br(key, fmt):
            return f" [{fmt(p[key])}]" if key in p else ""
        lines.append(
            f"| {r['name']} (λ {r['lambda']:g}){' — ' + p['label'] if p else ''} | {r['FMD']:.0f}{br('FMD', lambda v: f'{v:.0f}')} | "
            f"{_pct(r['CRA'])}{br('CRA', _pct)} | {_pct(r['SRA'])}{br('SRA', _pct)} | {_pct(r.get('SRA_judge2'))} | "
            f"{_pct(r['leakage'])} | {r['FSF']:.4f} | {r['A_pos']:.3f} | {r['J_pos']:.3f} | {_pct(r['SR'])}{br('SR', _pct)} | "
            f"{len(r['refused'])} | {r['tracking_error']:.4f} |")
    full = next((r for r in rows if r["name"] == "full"), None)
    if full is not None:
        lines += ["", "## Paired, per action (same actions and seeds): where the full model beats each baseline", "",
                  "| full vs | SR higher / equal / lower | SRA hit: full only / both / baseline only | FSF lower |",
                  "| --- | --- | --- | --- |"]
        fa, fs, ff = (np.array(full[k]) for k in ("per_action_sr", "per_action_sra", "per_action_fsf"))
        for r in rows:
            if r is full:
                continue
            ba, bs, bf = (np.array(r[k]) for k in ("per_action_sr", "per_action_sra", "per_action_fsf"))
            lines.append(f"| {r['name']} | {(fa > ba + 1e-9).sum()} / {(np.abs(fa - ba) <= 1e-9).sum()} / "
                         f"{(fa < ba - 1e-9).sum()} | {((fs == 1) & (bs == 0)).sum()} / {((fs == 1) & (bs == 1)).sum()} / "
                         f"{((fs == 0) & (bs == 1)).sum()} | {(ff < bf).sum()} / {len(ff)} |")
    for r in rows:
        if r["refused"]:
            lines += ["", f"{r['name']}: refused references — " + "; ".join(f"action {k}: {v}" for k, v in
                                                                        sorted(r["refused"].items()))]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
