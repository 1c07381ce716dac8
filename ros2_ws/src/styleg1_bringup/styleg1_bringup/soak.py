"""A day of abuse in minutes: many consecutive trials on one live graph, with random faults.

    python -m styleg1_bringup.soak --trials 120 [--kill-every 3] [--seed 0] [--out runs/soak-...]   (make soak)

Each trial is the main job's (generate -> retarget -> track, a short library walk in lockstep). In about one trial
of ``kill_every`` a random node (any of the five, the recorder included) is SIGKILLed at a random moment of the
trial and restarted alone afterwards; every ``malformed_every``-th trial first sends malformed requests (NaN
guidance, an empty motion, a reference with no frames), which must be refused with a message. Between trials the
shared-memory segments the killed processes left are removed (``styleg1_ros.shm``). The result says: trials run,
faults injected, how many of the trials without a fault succeeded (the target: all), whether every bag reads,
whether a process outlived the graph, and the wall time of the first and last ten trials (no slowdown).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from styleg1_bringup.demo import MainJob

TRIAL = dict(content="walk", style="proud", guidance=0.5, seed=0, duration_s=1.5)


@dataclass
class SoakResult:
    trials: int = 0
    faults: int = 0
    fault_log: list[str] = field(default_factory=list)
    clean_trials: int = 0            # trials without a fault
    clean_succeeded: int = 0
    faulted_succeeded: int = 0       # faulted trials that still succeeded (the node's stage was over)
    malformed_requests: int = 0
    malformed_refused: int = 0
    failures: list[str] = field(default_factory=list)  # clean trials that failed, with why
    bags: int = 0
    bags_readable: int = 0
    processes_left: list[str] = field(default_factory=list)
    shm_segments_removed: int = 0
    wall_first10_s: float = 0.0      # mean wall time of the first ten clean trials
    wall_last10_s: float = 0.0
    slow_trials: list[str] = field(default_factory=list)  # clean trials over 3x the median, with their stage times
    trial_walls_s: list[float] = field(default_factory=list)
    stage_times: list[dict] = field(default_factory=list)
    total_s: float = 0.0
    stopped_early: str = ""

    @property
    def slowdown(self) -> float:
        return self.wall_last10_s / self.wall_first10_s - 1.0 if self.wall_first10_s > 0 else float("nan")


def _malformed(job: MainJob) -> tuple[int, int]:
    """Requests a client can get wrong; each must come back refused with a message (sent, refused)."""
    from style_msgs.msg import HumanMotion, RobotReference
    from style_msgs.srv import GenerateMotion, RetargetMotion

    refused = 0
    reqs = [(GenerateMotion, "/style_gen/generate", GenerateMotion.Request(content="walk", style="proud",
                                                                            style_intensity=float("nan"))),
            (GenerateMotion, "/style_gen/generate", GenerateMotion.Request(content="no-such-clip", style="proud")),
            (RetargetMotion, "/retarget/retarget", RetargetMotion.Request(motion=HumanMotion()))]
    for srv, name, req in reqs:
        res = job.client.call(srv, name, req, timeout=60, resend_after=10.0)
        refused += int(not res.success and bool(res.message))
    from style_msgs.action import TrackReference

    res = job.client.run_action(TrackReference, "/tracker/track", TrackReference.Goal(reference=RobotReference(),
                                                                                     reset_to_start=False),
                                timeout=60)
    refused += int(not res.success and bool(res.reason))
    return len(reqs) + 1, refused


def _processes_named(names: tuple[str, ...]) -> list[str]:
    """StyleG1 node processes still running (by their command lines)."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if any(f"-m {m}" in cmd for m in names):
            out.append(f"{pid}: {cmd.strip()[:120]}")
    return out


def run_soak(out: Path, trials: int = 120, kill_every: int = 3, malformed_every: int = 10, seed: int = 0,
             time_limit_s: float = 3600.0, log=print) -> SoakResult:
    from styleg1_bringup.bag import read_bag
    from styleg1_ros.shm import clean_stale_segments

    rng = random.Random(seed)
    r = SoakResult()
    t_all = time.monotonic()
    out = Path(out)
    with MainJob(out) as job:
        job.start()
        names = list(job.nodes)
        for i in range(trials):
            if time.monotonic() - t_all > time_limit_s:
                r.stopped_early = f"time limit {time_limit_s:.0f} s reached after {i} trials"
                break
            if malformed_every and i % malformed_every == malformed_every - 1:
                sent, refused = _malformed(job)
                r.malformed_requests += sent
                r.malformed_refused += refused
            victim = rng.choice(names) if rng.random() < 1.0 / kill_every else None
            killer = None
            if victim is not None:
                delay = rng.uniform(0.0, 1.2)  # within a trial (about 1 s of wall time here)

                def kill(victim=victim, delay=delay) -> None:
                    time.sleep(delay)
                    job.graph.kill(victim)
                killer = threading.Thread(target=kill, daemon=True)
                r.faults += 1
                r.fault_log.append(f"trial {i}: {victim} SIGKILLed {delay:.2f} s into the trial")
            t = time.monotonic()
            if killer is not None:
                killer.start()
            o = job.trial(TRIAL["content"], TRIAL["style"], TRIAL["guidance"], TRIAL["seed"],
                          duration_s=TRIAL["duration_s"], track_timeout=120.0)
            if killer is not None:
                killer.join()
            wall = time.monotonic() - t
            r.trials += 1
            if victim is None:
                r.clean_trials += 1
                r.trial_walls_s.append(wall)
                r.stage_times.append(dict(o.timings))
                if o.success:
                    r.clean_succeeded += 1
                else:
                    r.failures.append(f"trial {i}: {o.reason}")
            elif o.success:
                r.faulted_succeeded += 1
            # restart what died (the victim, or anything a fault took with it), alone
            for name, code in job.graph.dead().items():
                job.restart(name)
            r.shm_segments_removed += clean_stale_segments()[0]
            if i % 10 == 9 or i == trials - 1:
                log(f"[soak] {r.trials} trials, {r.faults} faults, clean {r.clean_succeeded}/{r.clean_trials} "
                    f"succeeded, {time.monotonic() - t_all:.0f} s")
        r.bags = len(job.bags)
    for bag in job.bags:
        try:
            read_bag(bag, ["/g1/state"])
            r.bags_readable += 1
        except Exception as e:  # noqa: BLE001 - counted and named
            r.failures.append(f"bag {bag.name} unreadable: {type(e).__name__}: {e}")
    time.sleep(1.0)
    r.processes_left = _processes_named(("style_gen_node.node", "retarget_node.node", "tracker_node.node",
                                         "g1_sim_bridge.node", "styleg1_bringup.recorder"))
    r.shm_segments_removed += clean_stale_segments()[0]
    walls = r.trial_walls_s
    if walls:
        med = sorted(walls)[len(walls) // 2]
        r.slow_trials = [f"clean trial {k}: {w:.1f} s ({r.stage_times[k]})" for k, w in enumerate(walls) if w > 3 * med]
    n = min(10, len(walls) // 2)
    if n:
        r.wall_first10_s = sum(walls[:n]) / n
        r.wall_last10_s = sum(walls[-n:]) / n
    r.total_s = time.monotonic() - t_all
    return r


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.soak", description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=120)
    ap.add_argument("--kill-every", type=int, default=3, help="a fault in about one trial of this many")
    ap.add_argument("--malformed-every", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=3600.0, help="s: stop starting trials after this")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out or Path("runs") / f"soak-{time.strftime('%Y%m%d-%H%M%S')}"
    r = run_soak(out, a.trials, a.kill_every, a.malformed_every, a.seed, a.time_limit)
    summary = {**asdict(r), "slowdown_last10_vs_first10": r.slowdown}
    (out / "soak.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("trial_walls_s", "fault_log")}, indent=2))
    ok = r.clean_succeeded == r.clean_trials and r.bags_readable == r.bags and not r.processes_left
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
