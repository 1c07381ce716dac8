"""The one entry point of every StyleG1 node: init, signals, ready line, spin, bounded shutdown.

Every node process behaves the same to the launcher and the tests: it prints ``STYLEG1_READY <name>
pid=<pid>`` once it serves, stops cleanly on SIGTERM / SIGINT, and never lingers past a deadline once
stopping (``realtime.exit_if_shutdown_hangs``): a node that outlived its graph answered the next graph's
requests in a shared ROS domain. The executors spin in threads of their own and the main thread only
waits for a signal, so a node with a control path on its own executor (the tracker) and a node with one
executor run through the same code.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from dataclasses import dataclass, field
from typing import Callable, Sequence

from .interfaces import READY_LINE
from .realtime import exit_if_shutdown_hangs


@dataclass
class Spin:
    """What a built node process spins: (node, executor) pairs, plus hooks around the spin.

    ``alive`` is polled by the main thread (a bridge whose physics thread crashed returns False and the
    process exits 1); ``on_stop`` runs once stopping, before the nodes are destroyed, and returns the exit
    code (e.g. after writing statistics)."""

    nodes: Sequence[tuple[object, object]]
    alive: Callable[[], bool] = lambda: True
    on_stop: Callable[[], int] | None = None
    notes: list[str] = field(default_factory=list)
    tick: Callable[[], None] | None = None   # called every 50 ms by the main thread (e.g. a recorder's matching)
    ready_note: str = ""                     # appended to the ready line
    stop_deadline_s: float = 5.0             # the process exits at most this long after stopping began
    # spin the (single) executor in the main thread: for callbacks that must run on the thread that built
    # their resources (the recorder's sqlite bag writer refuses any other thread)
    spin_in_main: bool = False
    # per (node, executor) pair: called on its executor thread before it spins (e.g. that thread's priority), and
    # what it returns (a note) is logged with the placement notes
    thread_setup: Sequence[Callable[[], str] | None] = ()


def run_node(name: str, build: Callable[[list[str]], Spin], argv: list[str] | None = None,
             takes_args: bool = False) -> int:
    """Run one node process. ``build(args)`` gets the non-ROS command-line arguments, creates its nodes
    (after ``rclpy.init``, so ROS parameters from ``--ros-args`` / ``--params-file`` apply) and returns
    what to spin. A node that ``takes_args`` False refuses any other argument (an old ``--flag`` would
    otherwise be ignored silently) and says how its options are set."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    argv = list(sys.argv[1:] if argv is None else argv)
    rest = rclpy.utilities.remove_ros_args([sys.argv[0], *argv])[1:]
    if rest and not takes_args:
        print(f"{name}: unexpected arguments {rest}: node options are ROS parameters, e.g. "
              f"`--ros-args -p name:=value` or `--ros-args --params-file FILE` (docs/params.example.yaml)",
              file=sys.stderr, flush=True)
        return 2
    from .params import ParameterError

    rclpy.init(args=[sys.argv[0], *argv])
    try:
        spin = build(rest)
    except ParameterError as e:  # a user's mistake, not a bug: the message, no traceback
        print(f"{e}", file=sys.stderr, flush=True)
        if rclpy.ok():
            rclpy.shutdown()
        return 2
    except BaseException:
        if rclpy.ok():
            rclpy.shutdown()
        raise
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    if spin.notes and spin.nodes:
        spin.nodes[0][0].get_logger().info("process placement: " + "; ".join(spin.notes))
    for node, ex in spin.nodes:
        ex.add_node(node)
    if spin.spin_in_main and len(spin.nodes) != 1:
        raise ValueError("spin_in_main needs exactly one (node, executor) pair")
    threads = []
    setups = list(spin.thread_setup) + [None] * len(spin.nodes)
    for i, (node, ex) in enumerate([] if spin.spin_in_main else spin.nodes):
        def _spin(ex=ex, node=node, setup=setups[i]):
            if setup is not None:
                node.get_logger().info(f"executor thread {threading.current_thread().name}: {setup()}")
            try:
                ex.spin()
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
        t = threading.Thread(target=_spin, daemon=True, name=f"executor-{i}")
        t.start()
        threads.append(t)
    print(f"{READY_LINE} {name} pid={os.getpid()}" + (f" {spin.ready_note}" if spin.ready_note else ""), flush=True)
    try:
        while not stop.is_set() and rclpy.ok() and spin.alive():
            if spin.spin_in_main:
                spin.nodes[0][1].spin_once(timeout_sec=0.05)
            else:
                stop.wait(0.05)
            if spin.tick is not None:
                spin.tick()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    exit_if_shutdown_hangs(spin.stop_deadline_s)  # stopping from here on: never linger past the deadline
    code = spin.on_stop() if spin.on_stop is not None else 0
    for node, ex in spin.nodes:
        ex.shutdown(timeout_sec=2.0)
    for t in threads:  # an executor thread still inside its wait set when the process exits aborts it (SIGABRT)
        t.join(timeout=2.0)
    for node, _ in spin.nodes:
        node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return int(code or 0)
