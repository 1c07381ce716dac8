"""Record topics to a rosbag2 in a process of its own, so a node dying mid-trial cannot take the bag with it.

Messages are stored as the serialized bytes that arrived (raw subscriptions), stamped with the receive
time as rosbag2 does. The bag is committed every half second; SIGINT/SIGTERM close it properly, and a
SIGKILLed recorder leaves a bag that `styleg1_bringup.bag.repair_bag` restores.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from styleg1_bringup.bag import BagWriter
from styleg1_ros.realtime import exit_if_shutdown_hangs
from styleg1_ros.interfaces import CLOCK_MODES, READY_LINE, STREAM_DEPTH, TOPICS

MATCHED_LINE = "STYLEG1_MATCHED"


class Recorder(Node):
    def __init__(self, out: Path, topics: list[str], flush_period: float, mode: str = "lockstep"):
        super().__init__("trial_recorder")
        self.bag = BagWriter(out, flush_period=flush_period)
        self.topics = topics
        self.lock = threading.Lock()
        self.received: set[str] = set()
        for name in topics:
            spec = TOPICS[name]
            self.bag.add_topic(name, spec.msgtype)
            # the writer's QoS for this clock mode: in realtime the control streams are best effort, which a
            # reliable reader would not even match, and a recorder must never hold a control loop back
            self.create_subscription(spec.msg_class(), name, self._make_cb(name), spec.qos(mode, depth=max(spec.depth, STREAM_DEPTH)),
                                     raw=True)

    def _make_cb(self, topic: str):
        def cb(data: bytes) -> None:
            with self.lock:
                self.bag.write(topic, time.time_ns(), data)
                self.received.add(topic)
        return cb

    def waiting_for(self, wanted: list[str]) -> list[str]:
        """Topics on which nothing has arrived yet (a matched publisher alone is not proof of delivery)."""
        return [t for t in wanted if t not in self.received]

    def close(self) -> None:
        with self.lock:
            self.bag.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="trial_recorder", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="bag folder to create")
    ap.add_argument("--topics", nargs="*", default=sorted(TOPICS), help="topics to record")
    ap.add_argument("--wait-publishers", nargs="*", default=[],
                    help=f"print '{MATCHED_LINE}' once a message arrived on each of these topics")
    ap.add_argument("--flush-period", type=float, default=0.5)
    ap.add_argument("--mode", choices=CLOCK_MODES, default="lockstep", help="the bridge's clock mode (sets the QoS)")
    args = ap.parse_args(rclpy.utilities.remove_ros_args(sys.argv[1:] if argv is None else argv))
    unknown = [t for t in args.topics + args.wait_publishers if t not in TOPICS]
    if unknown:
        print(f"unknown topics {unknown}; known: {sorted(TOPICS)}", file=sys.stderr)
        return 2
    rclpy.init()
    node = Recorder(args.out, args.topics, args.flush_period, args.mode)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"{READY_LINE} trial_recorder pid={os.getpid()} out={args.out}", flush=True)
    waiting = list(args.wait_publishers)
    while not stop.is_set() and rclpy.ok():
        ex.spin_once(timeout_sec=0.05)
        if waiting:
            waiting = node.waiting_for(waiting)
            if not waiting:
                print(MATCHED_LINE, flush=True)
    exit_if_shutdown_hangs(20.0)  # closing a long bag takes a moment; a killed recorder's bag is repairable
    node.close()
    node.get_logger().info(f"bag closed: {node.bag.count} messages in {args.out}")
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
