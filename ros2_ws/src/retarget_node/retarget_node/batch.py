"""Retarget a whole data set into a cache of G1 references (.npz), resumable, with a filter summary.

    python -m retarget_node.batch --data $STYLEG1_DATA --out .cache/references [--workers 2] [--generated DIR]

Inputs: every BVH clip under --data (the Bandai-Namco clips), and generated motions as .npz files under
--generated (arrays ``joints`` or ``positions`` (T,22,3) in REP-103 metres plus ``fps``). Each input gets
``<out>/<relative path>.npz``; existing outputs are skipped, so an interrupted run resumes. Rejected motions are
kept in the cache with their reasons (feasible=False); nothing is dropped. ``summary.csv`` lists every clip
with its decision and figures, and the filter's decision table and the walking-clip figures are printed.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from multiprocessing import get_context  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

WALKING_CONTENTS = ("walk", "run", "dash")  # plus every "walk-*" content (walk-back/left/right, walk-turn-*)

_STATE: dict = {}


def is_walking(content: str) -> bool:
    return content in WALKING_CONTENTS or content.startswith("walk-")


def clip_labels(path: Path) -> dict:
    """Bandai-Namco names: dataset-{1|2}_{content}_{style}_{take}.bvh; anything else: content = stem."""
    parts = path.stem.split("_")
    if len(parts) == 4 and parts[0].startswith("dataset-"):
        return {"dataset": parts[0], "content": parts[1], "style": parts[2], "take": parts[3]}
    return {"dataset": "", "content": path.stem, "style": "", "take": ""}


def find_inputs(data: Path | None, generated: Path | None) -> list[tuple[Path, Path]]:
    """(input file, path relative to its root for the output) pairs, sorted."""
    items = []
    if data is not None:
        items += [(p, p.relative_to(data)) for p in sorted(data.rglob("*.bvh"))]
    if generated is not None:
        items += [(p, Path("generated") / p.relative_to(generated)) for p in sorted(generated.rglob("*.npz"))]
    return items


def _worker_init() -> None:
    from .feasibility import FeasibilityChecker
    from .robot_model import g1_kinematics

    _STATE["kin"] = g1_kinematics()
    _STATE["checker"] = FeasibilityChecker()


def load_input(path: Path) -> tuple[np.ndarray, float]:
    from .human_input import load_bvh_rep103

    if path.suffix.lower() == ".bvh":
        return load_bvh_rep103(path)
    with np.load(path, allow_pickle=False) as z:
        key = "joints" if "joints" in z else "positions"
        return np.asarray(z[key], dtype=np.float64).reshape(-1, 22, 3), float(z["fps"])


def process(job: tuple[str, str]) -> dict:
    """Retarget one file into `out`; returns its summary row. Never raises (errors become rows)."""
    from .core import retarget
    from .quality import human_metrics

    src, out = Path(job[0]), Path(job[1])
    row = {"file": str(src), "out": str(out), **clip_labels(src)}
    t0 = time.perf_counter()
    try:
        if "kin" not in _STATE:
            _worker_init()
        joints, fps = load_input(src)
        ref = retarget(joints, fps, kin=_STATE["kin"], feasibility_checker=_STATE["checker"],
                       reference_id=f"ref-{src.stem}", source_motion_id=src.stem)
        metrics = human_metrics(ref)
        ref.info["metrics"] = metrics
        ref.info["labels"] = clip_labels(src)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp.npz")
        ref.save(tmp)
        os.replace(tmp, out)
        row.update(_row_from(ref))
    except Exception as e:  # noqa: BLE001 - a bad clip is reported, the batch goes on
        row.update({"status": "error", "reasons": f"{type(e).__name__}: {e}"})
    row["seconds"] = time.perf_counter() - t0
    return row


def _row_from(ref) -> dict:
    f = ref.feasibility
    row = {"status": "kept" if f.feasible else "rejected", "reasons": "; ".join(f.reasons), "codes": " ".join(f.codes),
           "frames": ref.num_frames, "max_joint_speed_ratio": f.max_joint_speed_ratio,
           "self_collision_frames": f.self_collision_frames, "max_unbalanced_s": f.max_unbalanced_duration_s,
           "max_ik_residual_m": f.max_ik_residual_m, "max_foot_penetration_m": f.max_foot_penetration_m}
    row.update(ref.info.get("metrics", {}))
    row["ik_time_s"] = ref.info.get("ik_time_s", float("nan"))
    return row


def row_from_cache(src: Path, out: Path) -> dict:
    from g1_robot.reference import G1Reference

    from .quality import human_metrics

    ref = G1Reference.load(out)
    if "metrics" not in ref.info:
        ref.info["metrics"] = human_metrics(ref)
    return {"file": str(src), "out": str(out), **clip_labels(src), **_row_from(ref), "seconds": 0.0, "cached": True}


class Progress:
    def __init__(self, total: int, stream=sys.stderr, width: int = 30):
        self.total, self.stream, self.width, self.n, self.t0 = total, stream, width, 0, time.monotonic()

    def update(self, note: str = "") -> None:
        self.n += 1
        frac = self.n / max(self.total, 1)
        el = time.monotonic() - self.t0
        eta = el / frac - el if frac > 0 else 0.0
        bar = "#" * int(frac * self.width) + "." * (self.width - int(frac * self.width))
        self.stream.write(f"\r[{bar}] {self.n}/{self.total} {el:5.0f}s eta {eta:4.0f}s {note[:40]:<40}")
        if self.n == self.total:
            self.stream.write("\n")
        self.stream.flush()


def decision_table(rows: list[dict]) -> list[tuple[str, int]]:
    from .feasibility import REASON_CODES

    out = [("clips", len(rows)), ("kept", sum(r["status"] == "kept" for r in rows)),
           ("rejected", sum(r["status"] == "rejected" for r in rows)), ("errors", sum(r["status"] == "error" for r in rows))]
    for code in REASON_CODES:
        n = sum(code in str(r.get("codes", "")).split() for r in rows)
        only = sum(str(r.get("codes", "")).split() == [code] for r in rows)
        out.append((f"rejected: {code}", n))
        out.append((f"  of which only {code}", only))
    return out


def walking_figures(rows: list[dict]) -> dict:
    w = [r for r in rows if is_walking(r.get("content", "")) and r["status"] != "error"]
    if not w:
        return {}
    a = lambda k: np.array([float(r[k]) for r in w])  # noqa: E731
    return {
        "walking_clips": len(w),
        "joint_limit_violations_total": int(a("joint_limit_violations").sum()),
        "fsf_g1_le_human_clips": int((a("fsf_g1") <= a("fsf_human")).sum()),
        "fsf_g1_mean": float(a("fsf_g1").mean()), "fsf_g1_max": float(a("fsf_g1").max()),
        "fsf_human_mean": float(a("fsf_human").mean()),
        "max_foot_penetration_m": float(a("max_foot_penetration_m").max()),
        "a_pos_mean": float(a("a_pos").mean()), "a_pos_max": float(a("a_pos").max()),
        "j_pos_mean": float(a("j_pos").mean()), "j_pos_max": float(a("j_pos").max()),
        "mean_keypoint_error_m": float(a("mean_keypoint_error_m").mean()),
        "mean_foot_error_m": float(a("mean_foot_error_m").mean()),
        "kept": int(sum(r["status"] == "kept" for r in w)),
    }


def per_content(rows: list[dict]) -> list[dict]:
    out = []
    for c in sorted({r.get("content", "") for r in rows if is_walking(r.get("content", "")) and r["status"] != "error"}):
        f = walking_figures([r for r in rows if r.get("content") == c])
        out.append({"content": c, **f})
    return out


def run_batch(data: Path | None, out: Path, workers: int = 2, generated: Path | None = None, limit: int | None = None,
              quiet: bool = False) -> list[dict]:
    items = find_inputs(data, generated)
    if limit:
        items = items[:limit]
    out.mkdir(parents=True, exist_ok=True)
    rows, todo = [], []
    for src, rel in items:
        dst = out / rel.with_suffix(".npz")
        if dst.is_file():
            try:
                rows.append(row_from_cache(src, dst))
                continue
            except Exception:  # noqa: BLE001 - unreadable cache entry: redo it
                dst.unlink(missing_ok=True)
        todo.append((str(src), str(dst)))
    bar = Progress(len(todo), stream=open(os.devnull, "w") if quiet else sys.stderr)
    if not quiet:
        print(f"{len(items)} inputs, {len(rows)} already in {out}, {len(todo)} to retarget with {workers} worker(s)",
              file=sys.stderr)
    if todo:
        if workers <= 1:
            for job in todo:
                rows.append(process(job))
                bar.update(Path(job[0]).name)
        else:
            with get_context("fork").Pool(workers, initializer=_worker_init) as pool:
                for row in pool.imap_unordered(process, todo, chunksize=1):
                    rows.append(row)
                    bar.update(Path(row["file"]).name)
    rows.sort(key=lambda r: r["file"])
    write_summary(rows, out)
    return rows


def write_summary(rows: list[dict], out: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    summary = {"decisions": decision_table(rows), "walking": walking_figures(rows), "walking_by_content": per_content(rows)}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))


def print_report(rows: list[dict], stream=sys.stdout) -> None:
    print("\nfilter decisions (a clip can fail several checks)", file=stream)
    for name, n in decision_table(rows):
        print(f"  {name:<36} {n:>5}", file=stream)
    errors = [r for r in rows if r["status"] == "error"]
    for r in errors[:10]:
        print(f"  error: {Path(r['file']).name}: {r['reasons']}", file=stream)
    wf = walking_figures(rows)
    if wf:
        print("\nwalking-type clips (walk, walk-*, run, dash)", file=stream)
        for k, v in wf.items():
            print(f"  {k:<32} {v:.6g}" if isinstance(v, float) else f"  {k:<32} {v}", file=stream)
        print(f"\n  {'content':<16}{'clips':>6}{'kept':>6}{'limViol':>8}{'FSF g1':>10}{'FSF hum':>10}{'pen mm':>8}"
              f"{'A_pos':>8}{'J_pos':>8}{'kp err':>8}", file=stream)
        for c in per_content(rows):
            print(f"  {c['content']:<16}{c['walking_clips']:>6}{c['kept']:>6}{c['joint_limit_violations_total']:>8}"
                  f"{c['fsf_g1_mean']:>10.5f}{c['fsf_human_mean']:>10.5f}{c['max_foot_penetration_m'] * 1e3:>8.2f}"
                  f"{c['a_pos_mean']:>8.3f}{c['j_pos_mean']:>8.3f}{c['mean_keypoint_error_m']:>8.4f}", file=stream)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path(os.environ.get("STYLEG1_DATA", "../shared/data")),
                    help="root searched recursively for .bvh clips")
    ap.add_argument("--generated", type=Path, default=None, help="folder of generated motions (.npz: joints, fps)")
    ap.add_argument("--out", type=Path, default=Path(".cache/references"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="only the first N inputs (smoke runs)")
    a = ap.parse_args(argv)
    if not a.data.is_dir() and a.generated is None:
        print(f"data folder {a.data} not found", file=sys.stderr)
        return 2
    t = time.perf_counter()
    rows = run_batch(a.data if a.data.is_dir() else None, a.out, a.workers, a.generated, a.limit)
    print_report(rows)
    done = [r for r in rows if not r.get("cached") and r["status"] != "error"]
    if done:
        frames = sum(int(r["frames"]) for r in done)
        wall = time.perf_counter() - t
        print(f"\n{len(done)} clips, {frames} frames retargeted in {wall:.1f} s wall: {frames / wall:.0f} frames/s "
              f"({a.workers} worker(s)); summary in {a.out / 'summary.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
