"""Record topics to a rosbag2 in a process of its own, so a node dying mid-trial cannot take the bag with it.

Messages are stored as the serialized bytes that arrived (raw subscriptions), stamped with the receive
time as rosbag2 does. The bag is committed every half second; SIGINT/SIGTERM close it properly, and a
SIGKILLed recorder leaves a bag that `styleg1_bringup.bag.repair_bag` restores.
"""
from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from styleg1_bringup.bag import DEFAULT_STORAGE, STORAGES, BagWriter
from styleg1_ros.interfaces import CLOCK_MODES, RECORDED_TOPICS, STREAM_DEPTH, TOPICS
from styleg1_ros.run import Spin, run_node

MATCHED_LINE = "STYLEG1_MATCHED"
LINKED_LINE = "STYLEG1_LINKED"  # every --wait-linked topic has a matched publisher (DDS discovery done)


class Recorder(Node):
    def __init__(self, out: Path, topics: list[str], flush_period: float, mode: str = "lockstep",
                 storage: str = DEFAULT_STORAGE):
        super().__init__("trial_recorder")
        self.bag = BagWriter(out, flush_period=flush_period, storage=storage)
        self.topics = topics
        self.lock = threading.Lock()
        self.closed = False  # the executor may still deliver a message while the process stops
        self.received: set[str] = set()
        self.linked: dict[str, int] = {}  # topic -> publishers currently matched with our reader
        from rclpy.event_handler import SubscriptionEventCallbacks

        for name in topics:
            spec = TOPICS[name]
            self.bag.add_topic(name, spec.msgtype)
            # the writer's QoS for this clock mode: in realtime the control streams are best effort, which a
            # reliable reader would not even match, and a recorder must never hold a control loop back
            events = SubscriptionEventCallbacks(matched=self._make_matched(name))
            self.create_subscription(spec.msg_class(), name, self._make_cb(name), spec.qos(mode, depth=max(spec.depth, STREAM_DEPTH)),
                                     raw=True, event_callbacks=events)

    def _make_cb(self, topic: str):
        def cb(data: bytes) -> None:
            with self.lock:
                if self.closed:
                    return
                self.bag.write(topic, time.time_ns(), data)
                self.received.add(topic)
        return cb

    def _make_matched(self, topic: str):
        def cb(status) -> None:
            self.linked[topic] = int(status.current_count)
        return cb

    def unlinked(self, wanted: list[str]) -> list[str]:
        """Topics whose publishers our reader has not matched yet: a message sent before the match is lost."""
        return [t for t in wanted if self.linked.get(t, 0) < 1]

    def waiting_for(self, wanted: list[str]) -> list[str]:
        """Topics on which nothing has arrived yet (a matched publisher alone is not proof of delivery)."""
        return [t for t in wanted if t not in self.received]

    def close(self) -> None:
        with self.lock:
            self.closed = True
            self.bag.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="trial_recorder", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="bag folder to create")
    ap.add_argument("--topics", nargs="*", default=list(RECORDED_TOPICS),
                    help="topics to record (default: every topic of the interface table but the 500 Hz low-level "
                         "streams)")
    ap.add_argument("--wait-publishers", nargs="*", default=[],
                    help=f"print '{MATCHED_LINE}' once a message arrived on each of these topics")
    ap.add_argument("--wait-linked", nargs="*", default=[],
                    help=f"print '{LINKED_LINE}' once the reader of each of these topics has matched a publisher")
    ap.add_argument("--flush-period", type=float, default=0.5)
    ap.add_argument("--storage", choices=STORAGES, default=DEFAULT_STORAGE,
                    help="rosbag2 storage: mcap (Jazzy's default) or sqlite3")
    ap.add_argument("--mode", choices=CLOCK_MODES, default="lockstep", help="the bridge's clock mode (sets the QoS)")

    def build(argv_rest: list[str]) -> Spin:
        args = ap.parse_args(argv_rest)
        unknown = [t for t in args.topics + args.wait_publishers + args.wait_linked if t not in TOPICS]
        if unknown:
            ap.error(f"unknown topics {unknown}; known: {sorted(TOPICS)}")
        node = Recorder(args.out, args.topics, args.flush_period, args.mode, args.storage)
        waiting = list(args.wait_publishers)
        unlinked = list(args.wait_linked)

        def tick() -> None:
            nonlocal waiting, unlinked
            if waiting:
                waiting = node.waiting_for(waiting)
                if not waiting:
                    print(MATCHED_LINE, flush=True)
            if unlinked:
                unlinked = node.unlinked(unlinked)
                if not unlinked:
                    print(LINKED_LINE, flush=True)

        def on_stop() -> int:
            node.close()
            node.get_logger().info(f"bag closed: {node.bag.count} messages in {args.out}")
            return 0
        # closing a long bag takes a moment; a killed recorder's bag is repairable
        return Spin([(node, SingleThreadedExecutor())], on_stop=on_stop, tick=tick, ready_note=f"out={args.out}",
                    stop_deadline_s=20.0, spin_in_main=True)
    return run_node("trial_recorder", build, argv, takes_args=True)


if __name__ == "__main__":
    raise SystemExit(main())
