"""Run a recorded trial on the simulated G1: start the node graph, drive it, record a rosbag2, shut down.

    python -m styleg1_bringup.trial stand --mode lockstep --duration 10 --out runs/stand

`stand` holds the default pose with the pose commander (the bridge's acceptance trial). The run folder
gets `bag/` (rosbag2, MCAP), `logs/` (one log per process), `bridge_stats.json` and `summary.json`.
A node that dies mid-trial ends the trial as failed with the reason; the bag stays readable.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from styleg1_bringup.graph import Graph, python_module
from styleg1_bringup.jsonio import write_json
from styleg1_ros.interfaces import BRIDGE_TOPICS, TOPICS
from styleg1_ros.params import ros_params
from styleg1_bringup.recorder import MATCHED_LINE


@dataclass
class TrialResult:
    success: bool
    reason: str
    sim_time_s: float
    wall_s: float
    out: str
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    bridge_stats: dict = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)
    analysis: dict = field(default_factory=dict)
    command_start_sim_s: float = 0.0  # realtime: the sim runs (holding) before the commander starts


class ClockWatcher:
    """Follows /clock from inside the trial process (its own rclpy context)."""

    def __init__(self, mode: str = "lockstep") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from style_msgs.msg import RobotState

        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("trial_monitor", context=self.ctx)
        self.sim_time = 0.0
        self.received = 0
        self.first_commanded: float | None = None  # sim time of the first state that answers a command
        self.node.create_subscription(Clock, "/clock", self._on_clock, TOPICS["/clock"].qos())
        self.node.create_subscription(RobotState, "/g1/state", self._on_state, TOPICS["/g1/state"].qos(mode))
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_clock(self, msg) -> None:
        self.sim_time = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.received += 1

    def _on_state(self, msg) -> None:
        if self.first_commanded is None and msg.last_target_sequence > 0:
            self.first_commanded = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def wait_commanded(self, timeout: float) -> float | None:
        end = time.monotonic() + timeout
        while self.first_commanded is None and time.monotonic() < end:
            time.sleep(0.01)
        return self.first_commanded

    def wait_first(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while self.received == 0 and time.monotonic() < end:
            time.sleep(0.02)
        return self.received > 0

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.ex.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Stop spinning, take the node out of its executor, then destroy it (destroying a node its executor still
        held crashed the process once in rclpy's destroy_node on a loaded machine)."""
        self._stop.set()
        self._thread.join(timeout=10.0)
        if self._thread.is_alive():  # a callback still running: let the process exit take the node
            return
        self.ex.remove_node(self.node)
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.ctx)


def run_stand_trial(out: Path, mode: str = "lockstep", duration: float = 10.0, wall_timeout: float = 120.0,
                    kill_bridge_at: float | None = None, randomize_seed: int = -1) -> TrialResult:
    """Hold the default pose for `duration` simulated seconds while recording every bridge topic."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} exists and is not empty")
    out.mkdir(parents=True, exist_ok=True)
    topics = [*BRIDGE_TOPICS, "/g1/joint_targets"]
    t0 = time.monotonic()
    reason, success = "", False
    with Graph(out / "logs") as graph:
        # The monitor subscribes before the bridge exists, and the commander starts only once both the
        # recorder and the monitor have received the bridge's (re-announced) first state: a lockstep trial
        # runs faster than DDS discovery, so nothing may start before everyone listens.
        watcher = ClockWatcher(mode)
        try:
            graph.start(python_module("trial_recorder", "styleg1_bringup.recorder", "--out", out / "bag",
                                      "--topics", *topics, "--wait-publishers", *BRIDGE_TOPICS, "--mode", mode))
            graph.start(python_module("g1_sim_bridge", "g1_sim_bridge.node",
                                      *ros_params(mode=mode, stats_out=out / "bridge_stats.json",
                                                  randomize_seed=randomize_seed)))
            if not graph.nodes["trial_recorder"].wait_for(MATCHED_LINE, 30.0):
                raise RuntimeError("recorder received nothing from the bridge (DDS discovery failed?)")
            if not watcher.wait_first(30.0):
                raise RuntimeError("trial monitor received no /clock from the bridge (DDS discovery failed?)")
            graph.start(python_module("pose_commander", "g1_sim_bridge.pose_commander",
                                      *ros_params(mode=mode, max_sim_time=float(duration),
                                                  wait_subscribers=2)))  # the bridge and the recorder
            # lockstep time stands still until the first command; realtime time runs from the bridge's start
            t_cmd = 0.0
            if mode == "realtime":
                first = watcher.wait_commanded(30.0)
                if first is None:
                    raise RuntimeError("the bridge never applied a command from the pose commander")
                t_cmd = first
            end_time = t_cmd + duration
            killed = False
            while True:
                dead = {n: c for n, c in graph.dead().items() if not (killed and n == "g1_sim_bridge")}
                if dead:
                    reason = "node(s) died: " + ", ".join(f"{n} (exit code {c})" for n, c in dead.items())
                    break
                if killed:
                    reason = f"g1_sim_bridge killed at sim time {watcher.sim_time:.2f} s (fault injection)"
                    break
                if watcher.sim_time >= end_time - 1e-6:
                    success, reason = True, "completed"
                    break
                if kill_bridge_at is not None and watcher.sim_time >= t_cmd + kill_bridge_at:
                    graph.kill("g1_sim_bridge")
                    killed = True
                    continue
                if time.monotonic() - t0 > wall_timeout:
                    reason = f"wall-clock timeout after {wall_timeout:.0f} s at sim time {watcher.sim_time:.2f} s"
                    break
                time.sleep(0.02)
            sim_time = watcher.sim_time
            time.sleep(0.3)  # let the recorder drain what is in flight
        finally:
            watcher.close()
        codes = graph.stop(order=["pose_commander", "g1_sim_bridge", "trial_recorder"])
    stats_path = out / "bridge_stats.json"
    result = TrialResult(success, reason, sim_time, time.monotonic() - t0, str(out), codes,
                         json.loads(stats_path.read_text()) if stats_path.is_file() else {},
                         command_start_sim_s=t_cmd)
    from styleg1_bringup.bag import read_bag

    result.message_counts = {t: len(d) for t, d in read_bag(out / "bag").items()}
    if result.message_counts.get("/g1/ground_truth"):
        from styleg1_bringup.analysis import plot_trial, summarize

        result.analysis = summarize(out / "bag")
        plot_trial(out / "bag", out / "trial.png")
    write_json(out / "summary.json", asdict(result))
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.trial", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="kind", required=True)
    st = sub.add_parser("stand", help="hold the default pose (bridge acceptance trial)")
    st.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    st.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    st.add_argument("--out", type=Path, default=None)
    st.add_argument("--randomize-seed", type=int, default=-1)
    st.add_argument("--kill-bridge-at", type=float, default=None, help="fault injection: SIGKILL the bridge at this sim time")
    args = ap.parse_args(argv)
    out = args.out or Path("runs") / f"stand-{time.strftime('%Y%m%d-%H%M%S')}"
    print(f"[trial] domain {os.environ.get('ROS_DOMAIN_ID')}, writing {out}", flush=True)
    res = run_stand_trial(out, args.mode, args.duration, kill_bridge_at=args.kill_bridge_at,
                          randomize_seed=args.randomize_seed)
    print(json.dumps(asdict(res), indent=2))
    return 0 if res.success else 1


if __name__ == "__main__":
    sys.exit(main())
