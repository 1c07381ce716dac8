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

Stages (``stages``): the protocol's actions (``training.generator.protocol``: a dataset-2 test content clip, an exemplar
of another style, a seed) generated at each lambda as the node serves them, then judged (a) as the generated human
motion, (b) as its G1 reference (``retarget_node.core.retarget_generated_why``; a refused motion has no reference and
no execution, counted in ``refused``), (c) as what the simulated G1 executed tracking it (the deployed policy, one
offline rollout with the bridge's randomisation and pushes, ``tracker_node.offline``; a fall keeps the motion up to
the fall and is counted in ``falls``). Per stage and judge: SRA (the target style named), leakage (the content's own
style named), CRA, and FMD to the real training-split clips both as mocap and as their own round trip (so that the
embodiment alone does not count against the robot stages).

Parts (``parts``): where the executed motion loses what the judges read. Each real clip's reference is executed once,
then judged with one part of the executed motion replaced by the reference's at the same instants: the legs (joints
0-11), the waist and arms (12-28), the horizontal path (pelvis x, y and heading). The part whose replacement brings the
figures back is the part the tracker does not reproduce.

``python -m training.style_on_robot round-trip --split test --out reports/evaluation/style_on_robot.json``
``python -m training.style_on_robot parts --split test --out reports/evaluation/style_parts.json``
``python -m training.style_on_robot stages --actions 48 --out reports/evaluation/style_stages.json``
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


def execute(policy: Path, ref, seed: int) -> dict:
    """One offline rollout of ``ref`` (the evaluation's: the bridge's randomisation and pushes) by ``policy`` (a
    policy.pt, or a folder of cluster experts routed as ``training.tracker.evaluate`` routes them), recording what the
    robot executed."""
    from tracker_node.offline import run_rollout

    from .tracker import evaluate as TE

    if TE._WORKER.get("policy") != str(policy):
        TE._init_worker(str(policy))
        TE._WORKER["policy"] = str(policy)
    return run_rollout(TE._WORKER["sim"], TE.controller_for(ref), ref, seed, TE.EvalConfig(), record=True)


def table(res: dict) -> str:
    lines = [f"Round trip on {res['clips']} {res['dataset']} {res['split']}-split clips (mocap -> G1 reference -> "
             "skeleton" + (f"; executed by `{res['policy']}`, one offline rollout each, {res['falls']} falls" if
                           res.get("policy") else "") + "), per judge:", "",
             "| judge | motion | style accuracy | content accuracy | FMD to real train clips |", "| --- | --- | --- | --- | --- |"]
    for j in res["judges"]:
        for k, name in (("mocap", "mocap clip"), ("round_trip", "its G1 reference, back on the skeleton"),
                        ("executed", "the simulated G1 tracking that reference")):
            if k not in j:
                continue
            f = j[k]
            lines.append(f"| {j['judge']} | {name} | {100 * f['style_accuracy']:.1f} % | "
                         f"{100 * f['content_accuracy']:.1f} % | {f['fmd_to_real']:.0f} |")
    return "\n".join(lines)


def stage_table(res: dict) -> str:
    lines = [f"Stage by stage on {res['actions']} dataset-2 test actions (the served motion at each lambda; the G1 "
             f"reference; the executed motion, policy `{res['policy']}`), per judge:", "",
             "| lambda | stage | n | judge | SRA | leakage | CRA | FMD to real | FMD to real round trip |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in res["rows"]:
        for k, j in enumerate(row["judges"]):
            lines.append(f"| {row['lambda']:g} | {row['stage']} | {row['n']} | {k + 1} | {100 * j['SRA']:.1f} % | "
                         f"{100 * j['leakage']:.1f} % | {100 * j['CRA']:.1f} % | {j['fmd_to_real']:.0f} | "
                         f"{j['fmd_to_round_trip']:.0f} |")
    return "\n".join(lines)


def _stage_scores(judges, feats: list[np.ndarray], acts, real_embs) -> list[dict]:
    from human_motion import eval_nets as E

    out = []
    for (net, ck), (emb_real, emb_rt) in zip(judges, real_embs):
        styles, contents = list(ck["styles"]), list(ck["contents"])
        sc = E.score_clips(net, [np.asarray(f, dtype=np.float32) for f in feats])
        out.append({"SRA": E.accuracy(sc["style_logits"], [styles.index(a.target_style) for a in acts]),
                    "leakage": E.accuracy(sc["style_logits"], [styles.index(a.content_style) for a in acts]),
                    "CRA": E.accuracy(sc["content_logits"], [contents.index(a.content_label) for a in acts]),
                    "fmd_to_real": E.fmd(sc["embedding"], emb_real), "fmd_to_round_trip": E.fmd(sc["embedding"], emb_rt)})
    return out


def stages(a) -> int:
    import hashlib

    import torch

    from g1_robot.reference import G1Reference
    from human_motion import eval_nets as E
    from retarget_node.core import retarget_generated_why
    from retarget_node.to_skeleton import reference_features, skeleton_features
    from style_gen_node.pipeline import PRODUCT_SAMPLER, GeneratorBundle

    from .generator.common import load_index
    from .generator.protocol import generate_set, select_actions
    from .generator.scores import JUDGES, load_judges
    from .tracker.evaluate import policy_fingerprint

    t0 = time.monotonic()
    index = load_index(None, 0)
    acts = select_actions(index, a.actions, a.seed, split="test", dataset="dataset-2")
    bundle = GeneratorBundle.load(a.model_dir)
    gen_sha = hashlib.sha256((a.model_dir / "denoiser.pt").read_bytes()).hexdigest()[:8]
    pol_sha = policy_fingerprint(a.policy)
    cache = a.cache / f"a{a.actions}_s{a.seed}_g{gen_sha}"
    cache.mkdir(parents=True, exist_ok=True)
    judges = load_judges(JUDGES)
    # the real reference sets: training-split dataset-2 clips, as mocap and as their own round trip
    rt = round_trip_clips(index, a.refs, "train")
    real_embs = [(E.score_clips(n, [r[1] for r in rt])["embedding"], E.score_clips(n, [r[2] for r in rt])["embedding"])
                 for n, _ in judges]
    rows = []
    for lam in a.lambdas:
        gens = generate_set(bundle, index, acts, lam, None, sampler=PRODUCT_SAMPLER)
        human, robot, executed = [], [], []
        refused, falls = {}, 0
        for i, (act, g) in enumerate(zip(acts, gens)):
            human.append((act, g["features"]))
            rfile = cache / f"l{lam:g}-{i:03d}.npz"
            if rfile.is_file():
                ref = G1Reference.load(rfile)
            else:
                ref, why = retarget_generated_why(g["joints"], f"l{lam:g}-{i:03d}")
                if ref is None:
                    refused[i] = why
                    continue
                ref.save(rfile)
            robot.append((act, reference_features(ref)))
            efile = cache / f"l{lam:g}-{i:03d}-exec-{pol_sha}.npz"
            if efile.is_file():
                z = np.load(efile)
                ex, ok = {k: z[k] for k in ("root_pos", "root_quat_xyzw", "joint_pos")}, bool(z["success"])
                fps = float(z["fps"])
            else:
                r = execute(a.policy, ref, seed=9000 + i)
                ex, ok, fps = r["executed"], r["success"], r["executed"]["fps"]
                np.savez_compressed(efile, success=ok, fps=fps, **{k: ex[k] for k in ("root_pos", "root_quat_xyzw", "joint_pos")})
            falls += int(not ok)
            if len(ex["root_pos"]) >= 2 * fps:  # at least 2 s executed: the judges' windows need the frames
                executed.append((act, skeleton_features(ex["root_pos"], ex["root_quat_xyzw"], ex["joint_pos"], fps)))
        for stage, items in (("generated", human), ("G1 reference", robot), ("executed", executed)):
            if not items:
                continue
            row = {"lambda": lam, "stage": stage, "n": len(items),
                   "judges": _stage_scores(judges, [f for _, f in items], [x for x, _ in items], real_embs)}
            if stage == "G1 reference":
                row["refused"] = {str(k): v for k, v in refused.items()}
            if stage == "executed":
                row["falls"] = falls
            rows.append(row)
            j1 = row["judges"][0]
            print(f"[style_on_robot] lambda {lam:g} {stage}: n {len(items)} SRA {100 * j1['SRA']:.1f} % "
                  f"CRA {100 * j1['CRA']:.1f} % FMD {j1['fmd_to_real']:.0f} ({time.monotonic() - t0:.0f} s)", flush=True)
    res = {"command": "python -m training.style_on_robot " + " ".join(a.argv), "actions": len(acts),
           "policy": str(a.policy), "policy_sha": pol_sha, "generator_sha": gen_sha, "judges": [str(p) for p in JUDGES],
           "rows": rows, "seconds": time.monotonic() - t0}
    print(stage_table(res))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


LEGS = slice(0, 12)       # robot table order: left leg 0-5, right leg 6-11, waist 12-14, arms 15-28


def _at_instants(ref, n: int, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference's pelvis position, orientation (x y z w) and joints at ``n`` instants ``k / fps``."""
    k = np.clip(np.arange(n) / fps * ref.fps, 0, ref.num_frames - 1)
    lo = np.floor(k).astype(int)
    hi = np.minimum(lo + 1, ref.num_frames - 1)
    w = (k - lo)[:, None]

    def at(x):
        return x[lo] * (1 - w) + x[hi] * w
    q = at(ref.root_orientation)
    return at(ref.root_position), q / np.linalg.norm(q, axis=1, keepdims=True), at(ref.joint_positions)


def swapped_parts(ref, ex: dict) -> dict[str, np.ndarray]:
    """The executed motion's features, whole and with one part replaced by the reference's (see the docstring)."""
    from retarget_node.to_skeleton import skeleton_features
    from styleg1_common.geometry import quat_mul, yaw_from_wxyz

    fps, pos, quat, q = ex["fps"], ex["root_pos"], ex["root_quat_xyzw"], ex["joint_pos"]
    rp, rq, rj = _at_instants(ref, len(pos), fps)
    legs_ref, upper_ref = q.copy(), q.copy()
    legs_ref[:, LEGS], upper_ref[:, LEGS.stop:] = rj[:, LEGS], rj[:, LEGS.stop:]
    # the reference's horizontal path: its x, y, and the executed orientation turned to the reference's heading
    wxyz = quat[:, [3, 0, 1, 2]]
    dyaw = np.unwrap(yaw_from_wxyz(rq[:, [3, 0, 1, 2]])) - np.unwrap(yaw_from_wxyz(wxyz))
    turn = np.stack([np.cos(dyaw / 2), 0 * dyaw, 0 * dyaw, np.sin(dyaw / 2)], -1)
    path_quat = quat_mul(turn, wxyz)[:, [1, 2, 3, 0]]
    path_pos = pos.copy()
    path_pos[:, :2] = rp[:, :2]
    return {"executed": skeleton_features(pos, quat, q, fps),
            "executed, the reference's legs": skeleton_features(pos, quat, legs_ref, fps),
            "executed, the reference's waist and arms": skeleton_features(pos, quat, upper_ref, fps),
            "executed, the reference's path (x, y, heading)": skeleton_features(path_pos, path_quat, q, fps),
            "the reference's legs and pelvis pose, the executed waist and arms": skeleton_features(
                rp, rq, np.concatenate([rj[:, LEGS], q[:, LEGS.stop:]], 1), fps),
            "the reference (at the executed instants)": skeleton_features(rp, rq, rj, fps)}


def parts(a) -> int:
    from g1_robot.reference import G1Reference

    from .generator.common import load_index
    from .generator.scores import JUDGES, load_judges

    t0 = time.monotonic()
    index = load_index(None, 0)
    files = {f.stem: f for f in a.refs.rglob("*.npz")}
    clips = [c for c in index.clips(a.split) if c.dataset == a.dataset and c.key in files
             and index.data(c).features.shape[0] >= 60]
    variants: dict[str, list] = {}
    falls = 0
    for i, c in enumerate(clips):
        ref = G1Reference.load(files[c.key])
        r = execute(a.policy, ref, seed=9000 + i)
        falls += int(not r["success"])
        for k, f in swapped_parts(ref, r["executed"]).items():
            variants.setdefault(k, []).append(f)
    print(f"[style_on_robot] {len(clips)} references executed, {falls} falls ({time.monotonic() - t0:.0f} s)")
    rows = []
    from human_motion import eval_nets as E
    for path, (net, ck) in zip(JUDGES, load_judges(JUDGES)):
        styles, contents = list(ck["styles"]), list(ck["contents"])
        for k, feats in variants.items():
            sc = E.score_clips(net, feats)
            rows.append({"judge": str(path), "motion": k,
                         "style_accuracy": E.accuracy(sc["style_logits"], [styles.index(c.style) for c in clips]),
                         "content_accuracy": E.accuracy(sc["content_logits"], [contents.index(c.content) for c in clips])})
    lines = [f"Which part of the executed motion the judges miss ({len(clips)} {a.dataset} {a.split}-split clips, "
             f"their references executed by `{a.policy}`, {falls} falls):", "",
             "| judge | motion | style accuracy | content accuracy |", "| --- | --- | --- | --- |"]
    lines += [f"| {r['judge']} | {r['motion']} | {100 * r['style_accuracy']:.1f} % | {100 * r['content_accuracy']:.1f} % |"
              for r in rows]
    print("\n".join(lines))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"split": a.split, "dataset": a.dataset, "clips": len(clips), "falls": falls,
                                     "policy": str(a.policy), "rows": rows, "seconds": time.monotonic() - t0}, indent=2))
    return 0


def round_trip(a) -> int:
    import torch

    from human_motion import eval_nets as E

    from .generator.common import load_index
    from .generator.scores import JUDGES, load_judges

    t0 = time.monotonic()
    index = load_index(None, 0)
    rows = round_trip_clips(index, a.refs, a.split, a.dataset)
    if not rows:
        print(f"[style_on_robot] no {a.dataset} {a.split} clip has a reference in {a.refs}")
        return 2
    clips = [r[0] for r in rows]
    print(f"[style_on_robot] {len(rows)} clips round-tripped ({time.monotonic() - t0:.0f} s)", flush=True)
    executed, falls = None, 0
    if a.policy is not None:
        from g1_robot.reference import G1Reference
        from retarget_node.to_skeleton import skeleton_features

        files = {f.stem: f for f in a.refs.rglob("*.npz")}
        executed = []
        for i, c in enumerate(clips):
            r = execute(a.policy, G1Reference.load(files[c.key]), seed=9000 + i)
            ex = r["executed"]
            falls += int(not r["success"])
            executed.append(skeleton_features(ex["root_pos"], ex["root_quat_xyzw"], ex["joint_pos"], ex["fps"]))
        print(f"[style_on_robot] {len(clips)} references executed, {falls} falls ({time.monotonic() - t0:.0f} s)",
              flush=True)
    real_train = [index.data(c).features for c in index.clips("train") if c.dataset == a.dataset
                  and index.data(c).features.shape[0] >= 60]
    judges = []
    for path, (net, ck) in zip(JUDGES, load_judges(JUDGES)):
        real_emb = E.score_clips(net, real_train)["embedding"]
        judges.append({"judge": str(path), "mocap": judge_figures(net, ck, [r[1] for r in rows], clips, real_emb),
                       "round_trip": judge_figures(net, ck, [r[2] for r in rows], clips, real_emb)})
        if executed is not None:
            judges[-1]["executed"] = judge_figures(net, ck, executed, clips, real_emb)
    res = {"split": a.split, "dataset": a.dataset, "clips": len(rows), "judges": judges,
           "policy": None if a.policy is None else str(a.policy), "falls": falls, "seconds": time.monotonic() - t0}
    print(table(res))
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(res, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    import sys

    import torch

    from styleg1_common.paths import DEPLOYED_TRACKER_POLICY

    ap = argparse.ArgumentParser(prog="training.style_on_robot", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("round-trip", help="the judges on real clips and on their G1 references mapped back")
    r.add_argument("--split", default="test")
    r.add_argument("--dataset", default="dataset-2")
    r.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY),
                   help="also execute each reference with this tracker (one offline rollout); 'none' to skip")
    pt = sub.add_parser("parts", help="which part of the executed motion (legs, waist and arms, path) the judges miss")
    pt.add_argument("--split", default="test")
    pt.add_argument("--dataset", default="dataset-2")
    pt.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    st = sub.add_parser("stages", help="SRA / leakage / CRA / FMD of the generated, retargeted and executed motion")
    st.add_argument("--actions", type=int, default=48)
    st.add_argument("--seed", type=int, default=0)
    st.add_argument("--lambdas", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    st.add_argument("--model-dir", type=Path, default=Path("models/generator"))
    st.add_argument("--policy", type=Path, default=Path(DEPLOYED_TRACKER_POLICY))
    st.add_argument("--cache", type=Path, default=Path("runs/style_on_robot"),
                    help="references and executed motions, reused while the generator and the policy are the same")
    for q in (r, pt, st):
        q.add_argument("--refs", type=Path, default=Path(".cache/references"),
                       help="the retargeted data-set clips (make references)")
        q.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    a.argv = list(argv if argv is not None else sys.argv[1:])
    if a.cmd == "round-trip" and str(a.policy).lower() == "none":
        a.policy = None
    torch.set_num_threads(1)
    if not a.refs.is_dir():
        print(f"[style_on_robot] {a.refs}: no retargeted references (run `make references`)")
        return 2
    return {"round-trip": round_trip, "parts": parts, "stages": stages}[a.cmd](a)


if __name__ == "__main__":
    raise SystemExit(main())
