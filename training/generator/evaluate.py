"""Generation evaluation on the held-out test split: paper tables 2/4 (variants) and the lambda sweep.

    python -m training.generator.evaluate --model-dir models/generator --actions 64 \\
        --variants full no_contact no_smooth no_both mcm_ldm --sweep 0 0.25 0.5 0.75 1.0 \\
        --sim-rollouts 4 --out runs/eval_generator

An *action* is one (content clip, style exemplar, seed) triple drawn from the test split: the content clip
(>= 3 s, cropped to the generator's 10 s) and an exemplar of a different style. Every variant and every
lambda generates from the same actions and the same initial noise, so differences are the model's.

Metrics (the evaluation network is trained on real motion only, see models/MODELS.md):
  FMD  Frechet distance between eval-net embeddings of the generated set and of the real test clips
  CRA  eval-net content accuracy against the content clip's label
  SRA  eval-net style accuracy against the exemplar's style
  FSF, A_pos, J_pos  on the decoded joints J(x) at 20 fps (metres per frame, paper eqs. 10-13), each clip
       floor-aligned first (lowest foot joint at height 0); the fraction of foot-contact frames is reported
       beside them, since FSF only measures sliding while a foot is in contact
  SR   simulated success: each generated walking-type motion is retargeted to the G1 (retarget_node.core)
       and executed by the shipped tracking policy at 1 kHz PD with randomisation and pushes
       (training.tracker.evaluate), ``--sim-rollouts`` seeded rollouts each.

Resumable: every generated set and score is cached under ``<out>/cache``; a rerun only computes what is
missing. Writes ``<out>/report.json`` and ``<out>/report.md`` with plots.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from styleg1_common.paths import DEPLOYED_TRACKER_POLICY
from .protocol import SAMPLER_NAMES, WALKING, Action, generate_set, sampler_of, select_actions
from .scores import kinematic_scores, paired, recognition_scores


def simulate(joints: list[np.ndarray], actions: list[Action], policy: Path | None, rollouts: int, workdir: Path,
             workers: int = 2) -> dict:
    """Retarget the walking-type motions and run the offline tracker evaluation on them."""
    from retarget_node.core import retarget_generated
    from training.tracker.evaluate import evaluate

    workdir.mkdir(parents=True, exist_ok=True)
    files, infeasible = [], 0
    for i, (j, a) in enumerate(zip(joints, actions)):
        if a.content_label not in WALKING:
            continue
        f = workdir / f"{i:04d}.npz"
        if not f.is_file():
            ref = retarget_generated(j, f"gen-{i:04d}")
            if ref is None:
                infeasible += 1
                continue
            ref.save(f)
        files.append(f)
    if not files or rollouts <= 0:
        from training.tracker.evaluate import policy_fingerprint

        # nothing was tracked, but with this policy: a rerun need not "track again"
        return {"SR": float("nan"), "tracking_error": float("nan"), "sim_motions": len(files),
                "sim_infeasible": infeasible, "sim_policy_sha": policy_fingerprint(policy) if rollouts > 0 else None}
    r = evaluate(policy, files, rollouts, workers)
    return {"SR": r["sim_success_rate"], "tracking_error": r["tracking_error"], "sim_motions": len(files),
            "sim_rollouts": r["rollouts"], "sim_infeasible": infeasible, "sim_policy_sha": r["policy_sha"]}


def run_one(name: str, bundle_loader, index, actions, guidance: float, steps: int | None, net, ck, real_emb,
            cache: Path, policy: Path | None, rollouts: int, workers: int, sampler=None) -> dict:
    cache.mkdir(parents=True, exist_ok=True)
    score_file = cache / f"{name}.json"
    if score_file.is_file():
        res = json.loads(score_file.read_text())
        from training.tracker.evaluate import policy_fingerprint

        if rollouts <= 0 or res.get("sim_policy_sha") == policy_fingerprint(policy):
            return res
        # the generated motions and their G1 references are cached; only the tracking is redone
        z = np.load(cache / f"{name}.npz")
        print(f"[evaluate] {name}: tracked with another policy, simulating again", flush=True)
        res.update(simulate([z[f"j{i}"] for i in range(len(actions))], actions, policy, rollouts,
                            cache / f"{name}_refs", workers))
        score_file.write_text(json.dumps(res, indent=2))
        return res
    gen_file = cache / f"{name}.npz"
    t0 = time.monotonic()
    if gen_file.is_file():
        z = np.load(gen_file)
        gens = [{"features": z[f"f{i}"], "joints": z[f"j{i}"]} for i in range(len(actions))]
    else:
        gens = generate_set(bundle_loader(), index, actions, guidance, steps, sampler=sampler)
        np.savez_compressed(gen_file, **{f"f{i}": g["features"] for i, g in enumerate(gens)},
                            **{f"j{i}": g["joints"] for i, g in enumerate(gens)})
    t_gen = time.monotonic() - t0
    res = {"name": name, "guidance": guidance, "actions": len(actions), "gen_wall_s": t_gen}
    res.update(recognition_scores(net, ck, [g["features"] for g in gens], actions, real_emb))
    res.update(kinematic_scores([g["joints"] for g in gens]))
    res.update(simulate([g["joints"] for g in gens], actions, policy, rollouts, cache / f"{name}_refs", workers))
    score_file.write_text(json.dumps(res, indent=2))
    print(f"[evaluate] {name}: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                            for k, v in res.items() if k != "name"), flush=True)
    return res


COLS = ("FMD", "CRA", "SRA", "FSF", "A_pos", "J_pos", "contact_fraction", "SR")


def _fmt(v) -> str:
    if isinstance(v, float):
        if np.isnan(v):
            return "–"
        return f"{v:.4f}" if abs(v) < 10 else f"{v:.1f}"
    return str(v)


def table(rows: list[dict], first: str) -> str:
    head = f"| {first} | " + " | ".join(COLS) + " |\n|" + " --- |" * (len(COLS) + 1) + "\n"
    body = ""
    for r in rows:
        vals = [(f"{100 * r[c]:.1f} %" if c in ("CRA", "SRA", "SR", "contact_fraction") and not np.isnan(r.get(c, np.nan)) else _fmt(r.get(c, float("nan"))))
                for c in COLS]
        body += f"| {r['label']} | " + " | ".join(vals) + " |\n"
    return head + body


def plot_sweep(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lam = [r["guidance"] for r in rows]
    fig, ax = plt.subplots(1, 4, figsize=(14, 3.2))
    for a, key, lab in zip(ax, ("SRA", "FSF", "A_pos", "J_pos"), ("SRA", "FSF (m/frame)", "A_pos", "J_pos")):
        a.plot(lam, [r[key] for r in rows], "o-")
        a.set_xlabel("guidance λ")
        a.set_title(lab)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.generator.evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    ap.add_argument("--eval-net", type=Path, default=Path("models/eval/motion_eval_net.pt"))
    ap.add_argument("--variants", nargs="*", default=["full", "no_contact", "no_smooth", "no_both", "mcm_ldm"])
    ap.add_argument("--sweep", type=float, nargs="*", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    ap.add_argument("--actions", type=int, default=64)
    ap.add_argument("--steps", type=int, default=None, help="DDIM schedule length (default: the sampler's)")
    ap.add_argument("--sampler", choices=SAMPLER_NAMES, default="content",
                    help="content: the node's sampler (style_gen_node.pipeline.PRODUCT_SAMPLER: from the content at "
                         "0.75, to 0.05 below lambda 0.25, weight 2.25 lambda, smoothing, rigid skeleton, foot lock); "
                         "content-unlocked: "
                         "from 0.75 at every lambda, as decoded (no rigid skeleton, no foot lock); noise: DDIM from pure "
                         "noise, weight lambda (the paper's sampler)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None)
    ap.add_argument("--sim-rollouts", type=int, default=0, help="tracker rollouts per walking-type motion (0: no SR)")
    ap.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("runs/eval_generator"))
    a = ap.parse_args(argv)
    import torch

    from human_motion import eval_nets as E
    from style_gen_node.pipeline import GeneratorBundle

    from . import common as C
    from .configs import VARIANTS

    torch.set_num_threads(a.threads)
    sampler = sampler_of(a.sampler)
    steps = a.steps or sampler.steps
    a.out.mkdir(parents=True, exist_ok=True)
    cache = a.out / "cache" / (f"a{a.actions}_s{a.seed}_k{steps}" + ("" if a.sampler == "noise" else f"_{a.sampler}"))
    index = C.load_index(a.data, 0)
    actions = select_actions(index, a.actions, a.seed)
    (cache).mkdir(parents=True, exist_ok=True)
    (cache / "actions.json").write_text(json.dumps([asdict(x) for x in actions], indent=1))
    net, ck = E.load_eval_net(a.eval_net)
    real = index.clips("test")
    real_emb = E.score_clips(net, [index.data(c).features for c in real])["embedding"]
    policy = a.policy if a.policy.is_file() else None
    rows, sweep = [], []
    t0 = time.monotonic()
    # references: the real content clips themselves (what the style transfer starts from)
    ref_row = {"name": "real_content", "guidance": float("nan"), "actions": len(actions)}
    feats = [index.data(x.content).features[:x.frames] for x in actions]
    from human_motion import features as F

    ref_row.update(recognition_scores(net, ck, feats, actions, real_emb))
    ref_row.update(kinematic_scores([F.joints_from_features(f) for f in feats]))
    ref_row["label"] = "real content clip (no transfer)"
    for v in a.variants:
        var = VARIANTS[v]
        f = a.model_dir / var.out_file
        if not f.is_file():
            print(f"[evaluate] {v}: {f} missing, skipped", flush=True)
            continue
        r = run_one(f"{v}_g{var.eval_guidance:g}", lambda f=f: GeneratorBundle.load(a.model_dir, f.name), index,
                    actions, var.eval_guidance, steps, net, ck, real_emb, cache, policy, a.sim_rollouts, a.workers,
                    sampler=sampler)
        r["label"] = f"{v} (λ={var.eval_guidance:g})"
        rows.append(r)
    if (a.model_dir / "denoiser.pt").is_file():
        for g in a.sweep:
            r = run_one(f"full_g{g:g}", lambda: GeneratorBundle.load(a.model_dir), index, actions, g, steps, net,
                        ck, real_emb, cache, policy, a.sim_rollouts, a.workers, sampler=sampler)
            r["label"] = f"λ = {g:g}"
            sweep.append(r)
    wall = time.monotonic() - t0
    pairs = {}
    for base in ("no_both", "no_contact", "no_smooth", "mcm_ldm"):
        if "full" in a.variants and base in a.variants:
            pr = paired(cache, "full_g1", f"{base}_g{VARIANTS[base].eval_guidance:g}", len(actions))
            if pr:
                pairs[base] = pr
    meta = {"command": " ".join(["python -m training.generator.evaluate"] + (argv if argv is not None else sys.argv[1:])),
            "actions": a.actions, "steps": steps, "sampler": a.sampler, "seed": a.seed, "sim_rollouts": a.sim_rollouts,
            "policy": str(policy), "wall_s": wall, "test_clips": len(real),
            "walking_actions": sum(x.content_label in WALKING for x in actions)}
    (a.out / "report.json").write_text(json.dumps({"meta": meta, "reference": ref_row, "variants": rows,
                                                    "sweep": sweep, "paired": pairs}, indent=2, default=float))
    md = ["# Generation evaluation (held-out test split)", "",
          f"Command: `{meta['command']}`  ", f"{a.actions} actions (content clip × exemplar of another style × seed) "
          f"from the {len(real)} test clips; {steps}-step schedule, {a.sampler} sampler; SR over the {meta['walking_actions']} walking-type "
          f"actions × {a.sim_rollouts} rollouts (1 kHz PD, randomisation, pushes; policy `{policy}`); wall {wall:.0f} s.", "",
          "## Variants (paper tables 2 and 4)", "", table([ref_row] + rows, "model"), "",
          "Paired, same actions and noise: on how many actions the full model is lower than the other "
          "(FSF ties are actions where neither foot has a contact pair).", "",
          "| full vs | FSF lower | FSF where both have contact pairs (full / other, lower) | A_pos lower | J_pos lower | mean A_pos diff | mean J_pos diff |",
          "| --- | --- | --- | --- | --- | --- | --- |",
          *[f"| {b} | {p['FSF']['lower']}/{p['FSF']['of']} ({p['FSF']['equal']} ties) | "
            f"{p['FSF']['mean_a_defined']:.4f} / {p['FSF']['mean_b_defined']:.4f} on {p['FSF']['both_defined']} actions, "
            f"lower on {p['FSF']['lower_defined']} | {p['A_pos']['lower']}/{p['A_pos']['of']} | "
            f"{p['J_pos']['lower']}/{p['J_pos']['of']} | {p['A_pos']['mean_diff']:+.4f} | {p['J_pos']['mean_diff']:+.4f} |"
            for b, p in pairs.items()], "",
          "## Guidance sweep, full model (paper table 5 / fig.)", "", table(sweep, "λ"), ""]
    if len(sweep) >= 2:
        plot_sweep(sweep, a.out / "sweep.png")
        md += ["![sweep](sweep.png)", ""]
    (a.out / "report.md").write_text("\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
