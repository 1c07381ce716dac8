"""The paper's evaluation in one command: judges, the dataset-2 protocol, generation tables, the lambda sweep and
the tracker table.

    python -m training.evaluate_all --actions 64 --rollouts 4 --out reports/evaluation

0. Judges: each judge's accuracy on real clips per data set and split (``training.generator.judges``), the ceiling
   every SRA is read beside; the dataset-2 protocol (issue 14's primary figure: dataset-2 test contents x an
   exemplar of another dataset-2 style, ``training.generator.lever_eval --split test``) for the full model, "w/o
   both" and the modulation-only baseline, by both judges (``--d2-actions``, 0 to skip).
   The comparison table (paper table 2, ``training.generator.compare_eval``): the full model beside the MCM-LDM-,
   Motion Puzzle- and MotionDiffuse-style baselines on the same dataset-2 walking actions and seeds, generate ->
   G1 reference -> ``--compare-rollouts`` tracked rollouts each (``--compare-actions``, 0 to skip).
1. Generation (paper tables 2 and 4, and the lambda sweep): ``training.generator.evaluate`` on the
   held-out test split: full model, regularisation ablations and the modulation-only baseline, FMD / CRA /
   SRA / FSF / A_pos / J_pos, and the simulated success rate of the generated walking-type motions
   retargeted to the G1 and tracked by the shipped policy (``--rollouts`` per motion).
2. Tracker (paper table 3): every tracking policy that exists among the table's variants (over every content), on the held-out real references of every content (retargeted test split) and on the stylized
   references the full generator made in step 1, the same references and seeds for each policy; PD playback of
   the reference as the floor. ``make evaluate-tracker-table3`` is the table on generated references of every
   test content at lambda 0.5 and 1.

Both cores (``--workers``); resumable (each step caches under ``<out>/cache``); writes ``<out>/report.md``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from styleg1_common.paths import DEPLOYED_TRACKER_POLICY
from training.generator.scores import JUDGES

TRACKER_VARIANTS = {  # paper table 3 name -> checkpoint over every content (the walking-only variants stay in
    # models/tracker/{walk_generalist,sp_stylized,experts,cd_generalist} as their record)
    "SP-original": Path("models/tracker/content_sp_original/policy.pt"),
    "SP-stylized": Path("models/tracker/content_sp_stylized/policy.pt"),
    "SE-only": Path("models/tracker/content_experts"),  # <cluster>/policy.pt, each reference by its cluster's expert
    "CD-generalist": Path(DEPLOYED_TRACKER_POLICY),
}


def is_trained(ckpt: Path) -> bool:
    """A policy file, or a folder of cluster experts with at least one ``<cluster>/policy.pt``."""
    return ckpt.is_file() or (ckpt.is_dir() and any(ckpt.glob("*/policy.pt")))


def real_test_refs(refs: Path, split: Path, max_refs: int) -> list[Path]:
    from g1_robot.reference import G1Reference
    from training.tracker.clusters import CONTENT_TO_CLUSTER
    from training.tracker.train import clip_content

    allowed = set(json.loads(split.read_text())["splits"]["test"])
    files = [f for f in sorted(refs.rglob("*.npz")) if f.stem in allowed and clip_content(f.stem) in CONTENT_TO_CLUSTER]
    files = [f for f in files if G1Reference.stored_feasibility(f)[0]]
    return files[:max_refs] if max_refs else files


def tracker_table(out: Path, real: list[Path], stylized: list[Path], rollouts: int, workers: int) -> list[dict]:
    from training.tracker.evaluate import evaluate, policy_fingerprint

    rows = []
    cache = out / "cache" / f"tracker_r{rollouts}"
    cache.mkdir(parents=True, exist_ok=True)
    for name, ckpt in [("PD playback", None), *TRACKER_VARIANTS.items()]:
        if ckpt is not None and not is_trained(ckpt):
            rows.append({"variant": name, "note": f"not trained ({ckpt} missing)"})
            continue
        row = {"variant": name, "checkpoint": str(ckpt) if ckpt else "-"}
        for label, files in (("real", real), ("stylized", stylized)):
            f = cache / f"{name.replace(' ', '_')}_{label}.json"
            r = json.loads(f.read_text()) if f.is_file() else None
            if r is not None and r.get("policy_sha") != policy_fingerprint(ckpt):
                print(f"[evaluate_all] {f.name}: computed with another policy, evaluating again", flush=True)
                r = None
            if r is None and files:
                r = evaluate(ckpt, files, rollouts, workers)
                r.pop("results", None)
                f.write_text(json.dumps(r, indent=2))
            elif r is None:
                r = {"sim_success_rate": float("nan"), "tracking_error": float("nan"), "rollouts": 0}
            row[label] = r
            print(f"[evaluate_all] tracker {name} on {label}: SR {r['sim_success_rate']:.3f}, "
                  f"error {r['tracking_error']:.4f} ({r['rollouts']} rollouts)", flush=True)
        rows.append(row)
    return rows


D2_RUNS = (("full", "denoiser.pt", (0.0, 0.5, 1.0, 2.5)), ("no_both", "denoiser_no_both.pt", (0.0, 1.0)),
           ("mcm_ldm", "denoiser_mcm_ldm.pt", (1.0, 2.5)))


def _sha(path: Path) -> str:
    import hashlib

    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:12]


def judges_section(out: Path, judges=JUDGES) -> list[str]:
    """The judges' real-clip accuracies (markdown lines); writes ``<out>/judges.json``."""
    from human_motion import eval_nets as E
    from training.generator import common as C
    from training.generator.judges import judge_table

    index = C.load_index(None, 0, None)
    res = {}
    for j in judges:
        if Path(j).is_file():
            net, ck = E.load_eval_net(j)
            res[str(j)] = {"arch": ck["config"].get("arch", "conv"), "rows": judge_table(net, index)}
    (out / "judges.json").write_text(json.dumps({"judges": res}, indent=2))
    names = list(res)
    md = ["## The judges' ceilings (real clips, clip level)", "",
          "| data set | split | real clips | " + " | ".join(f"style, {res[n]['arch']} judge" for n in names) + " | "
          + " | ".join(f"content, {res[n]['arch']} judge" for n in names) + " |",
          "| --- | --- | --- | " + " | ".join("---" for _ in range(2 * len(names))) + " |"]
    for k, r in enumerate(res[names[0]]["rows"]) if names else []:
        st = " | ".join(f"{100 * res[n]['rows'][k]['style_accuracy']:.1f} %" for n in names)
        ct = " | ".join(f"{100 * res[n]['rows'][k]['content_accuracy']:.1f} %" for n in names)
        md.append(f"| {r['dataset']} | {r['split']} | {r['clips']} | {st} | {ct} |")
    return md


def dataset2_section(out: Path, actions: int, model_dir: Path = Path("models/generator"), judges=JUDGES,
                     runs=D2_RUNS) -> list[str]:
    """The dataset-2 protocol for each shipped denoiser (markdown lines); cached per checkpoint under
    ``<out>/dataset2/`` (a replaced checkpoint is evaluated again)."""
    from training.generator import lever_eval

    d = out / "dataset2"
    d.mkdir(parents=True, exist_ok=True)
    md = ["## Dataset-2 protocol (issue 14's primary figure)", "",
          f"{actions} actions: dataset-2 test content clips (>= 3 s, first 10 s) x an exemplar of another dataset-2 style "
          "from the test split x seed, 50 DDIM steps. SRA = the exemplar's style recognised, leakage = the content's own "
          "style recognised, by judge 1 and judge 2 (another architecture, trained independently); CRA and FMD by "
          "judge 1, FMD against the train split's dataset-2 clips.", "",
          "| model | λ | SRA judge 1 | SRA judge 2 | leakage judge 1 | leakage judge 2 | CRA | FMD | FSF |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    real = None
    for name, file, lams in runs:
        ck = model_dir / file
        if not ck.is_file():
            md.append(f"| {name} | – | not trained ({ck} missing) | | | | | | |")
            continue
        f = d / f"{name}_a{actions}.json"
        r = json.loads(f.read_text()) if f.is_file() else None
        if r is None or r.get("denoiser_sha") != _sha(ck):
            argv = ["--model-dir", str(model_dir), "--denoiser", str(ck), "--split", "test", "--actions", str(actions),
                    "--guidance", *map(str, lams), "--out", str(f)]
            if len(judges) > 1 and Path(judges[1]).is_file():
                argv += ["--judge2", str(judges[1])]
            lever_eval.main(argv)
            r = json.loads(f.read_text())
            r["denoiser_sha"] = _sha(ck)
            f.write_text(json.dumps(r, indent=2))
        real = r.get("real_content_fmd", real)
        for row in r["rows"]:
            j2 = lambda k: f"{100 * row[k]:.1f} %" if k in row else "–"  # noqa: E731
            md.append(f"| {name} | {row['guidance']:g} | {100 * row['SRA']:.1f} % | {j2('SRA_judge2')} | "
                      f"{100 * row['leakage']:.1f} % | {j2('leakage_judge2')} | {100 * row['CRA']:.1f} % | "
                      f"{row['FMD']:.0f} | {row['FSF']:.4f} |")
    if real is not None:
        md += ["", f"The real content clips themselves: FMD {real:.0f} (issue 14's target: generated FMD <= 2x this)."]
    return md


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="training.evaluate_all", description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=64, help="generated motions per variant / lambda (paper: 16-64)")
    ap.add_argument("--rollouts", type=int, default=4, help="simulated rollouts per motion (paper: 64-256)")
    ap.add_argument("--refs", type=Path, default=Path(".cache/references"))
    ap.add_argument("--split", type=Path, default=Path("models/eval/split.json"))
    ap.add_argument("--max-real-refs", type=int, default=0)
    ap.add_argument("--tracker-rollouts", type=int, default=None, help="rollouts per reference for the tracker "
                    "table (default: --rollouts)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--d2-actions", type=int, default=64, help="actions of the dataset-2 protocol (0: skip it)")
    ap.add_argument("--compare-actions", type=int, default=16, help="actions of the comparison table (paper table 2: "
                    "the full model beside the MCM-LDM-, Motion Puzzle- and MotionDiffuse-style baselines; 0: skip)")
    ap.add_argument("--compare-rollouts", type=int, default=64, help="tracker rollouts per action in that table")
    ap.add_argument("--out", type=Path, default=Path("reports/evaluation"))
    a = ap.parse_args(argv)
    from training.generator import evaluate as GE

    t0 = time.monotonic()
    a.out.mkdir(parents=True, exist_ok=True)
    pre = judges_section(a.out) + [""]
    if a.d2_actions:
        pre += dataset2_section(a.out, a.d2_actions) + [""]
    if a.compare_actions:
        from training.generator import compare_eval

        compare_eval.main(["--actions", str(a.compare_actions), "--rollouts", str(a.compare_rollouts), "--workers",
                           str(a.workers), "--cache", str(a.out / "cache" / "comparison"),
                           "--out", str(a.out / "comparison.json")])
        pre += ["#" + (a.out / "comparison.md").read_text(), ""]
    gen_args = ["--actions", str(a.actions), "--sim-rollouts", str(a.rollouts), "--workers", str(a.workers),
                "--out", str(a.out / "generation")]
    GE.main(gen_args)
    gen = json.loads((a.out / "generation" / "report.json").read_text())
    full = [v for v in gen["variants"] if v["name"].startswith("full_")]
    stylized = sorted((a.out / "generation" / "cache").rglob(f"{full[0]['name']}_refs/*.npz")) if full else []
    real = real_test_refs(a.refs, a.split, a.max_real_refs) if a.refs.is_dir() else []
    tr_rollouts = a.tracker_rollouts or a.rollouts
    rows = tracker_table(a.out, real, stylized, tr_rollouts, a.workers)
    cmd = " ".join(["python -m training.evaluate_all"] + (argv if argv is not None else sys.argv[1:]))
    md = ["# StyleG1 evaluation report", "", f"Command: `{cmd}` (wall {time.monotonic() - t0:.0f} s on this machine).",
          "", *pre, "## Generation, all test contents (both data sets)", "", (a.out / "generation" / "report.md").read_text().split("\n", 2)[2].replace("](sweep.png)", "](generation/sweep.png)").replace("Command:", "Generation step:", 1), "",
          "## Tracker (paper table 3)", "",
          f"Real: {len(real)} held-out retargeted references of every content with a tracker cluster (test split); "
          f"stylized: the {len(stylized)} walking-type references the full generator made above. {tr_rollouts} seeded "
          "rollouts per reference at 1 kHz PD with domain randomisation and velocity pushes; the same seeds for "
          "every policy.", "",
          "| variant | SR real | tracking error real | SR stylized | tracking error stylized | rollouts |",
          "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if "note" in r:
            md.append(f"| {r['variant']} | {r['note']} | | | | |")
            continue
        re_, st = r["real"], r["stylized"]
        md.append(f"| {r['variant']} | {100 * re_['sim_success_rate']:.1f} % | {re_['tracking_error']:.4f} | "
                  f"{100 * st['sim_success_rate']:.1f} % | {st['tracking_error']:.4f} | "
                  f"{re_['rollouts']} + {st['rollouts']} |")
    (a.out / "report.md").write_text("\n".join(md) + "\n")
    (a.out / "tracker.json").write_text(json.dumps(rows, indent=2, default=float))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
