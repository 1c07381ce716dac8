"""Launch-less process graph: start nodes as separate processes, wait for them, stop them cleanly.

There is no `ros2 launch` on PyPI. Each node prints a READY line on stdout once it serves; the graph
copies every process's output to a log file, waits for that line (or any other), and on stop sends SIGINT,
then SIGTERM, then SIGKILL. Each process leads a process group of its own so a stray signal reaches only it; on Linux
each also asks the kernel for SIGTERM when the process that started it dies (PR_SET_PDEATHSIG), so a
killed main job or test runner leaves no node running behind it.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from styleg1_ros.interfaces import READY_LINE


@dataclass
class NodeSpec:
    name: str
    argv: list[str]                        # e.g. [sys.executable, "-m", "g1_sim_bridge.node", "--ros-args", "-p", "mode:=lockstep"]
    ready_line: str = READY_LINE
    env: dict[str, str] = field(default_factory=dict)


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the parent dies (Linux only; elsewhere a no-op)."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
        except OSError:
            pass


def python_module(name: str, module: str, *args: str, **kw) -> NodeSpec:
    return NodeSpec(name, [sys.executable, "-u", "-m", module, *map(str, args)], **kw)


class NodeProcess:
    def __init__(self, spec: NodeSpec, log_dir: Path):
        self.spec = spec
        self.log_path = log_dir / f"{spec.name}.log"
        self.lines: list[str] = []
        self._cv = threading.Condition()
        env = dict(os.environ)
        env.update(spec.env)
        env["PYTHONUNBUFFERED"] = "1"
        self.log = open(self.log_path, "a", buffering=1)
        self.proc = subprocess.Popen(spec.argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=env, text=True, process_group=0,
                                     preexec_fn=_die_with_parent)
        self._reader = threading.Thread(target=self._pump, daemon=True, name=f"log-{spec.name}")
        self._reader.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.log.write(line)
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()
        with self._cv:
            self._cv.notify_all()

    def wait_for(self, prefix: str, timeout: float) -> bool:
        """Wait until a line starting with `prefix` was printed; False on timeout or exit."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                if any(line.startswith(prefix) for line in self.lines):
                    return True
                if self.proc.poll() is not None and not self._reader.is_alive():
                    return False
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(min(left, 0.2))

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.alive:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = 8.0) -> int | None:
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if not self.alive:
                break
            self.signal(sig)
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._reader.join(timeout=2.0)
        self.log.close()
        return self.proc.poll()

    def tail(self, n: int = 20) -> str:
        with self._cv:
            return "\n".join(self.lines[-n:])


class Graph:
    """A set of node processes; use as a context manager so nothing outlives the trial."""

    def __init__(self, log_dir: Path):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.nodes: dict[str, NodeProcess] = {}
        self.specs: dict[str, NodeSpec] = {}

    def start(self, spec: NodeSpec, wait_ready: float | None = 30.0) -> NodeProcess:
        if spec.name in self.nodes and self.nodes[spec.name].alive:
            raise RuntimeError(f"{spec.name} is already running")
        p = NodeProcess(spec, self.log_dir)
        self.nodes[spec.name] = p
        self.specs[spec.name] = spec
        if wait_ready is not None and not p.wait_for(spec.ready_line, wait_ready):
            state = "exited with code %s" % p.returncode if not p.alive else f"not ready after {wait_ready:.0f} s"
            raise RuntimeError(f"node {spec.name} {state}; last output:\n{p.tail()}")
        return p

    def restart(self, name: str, wait_ready: float | None = 30.0) -> NodeProcess:
        old = self.nodes.get(name)
        if old is not None:
            old.stop()
        return self.start(self.specs[name], wait_ready)

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        self.nodes[name].signal(sig)
        try:
            self.nodes[name].proc.wait(5.0)
        except subprocess.TimeoutExpired:
            pass

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.nodes.items() if not p.alive}

    def stop(self, order: list[str] | None = None) -> dict[str, int | None]:
        """Stop nodes (in `order` first, then the rest, newest first); returns exit codes."""
        names = list(order or []) + [n for n in reversed(list(self.nodes)) if n not in (order or [])]
        return {n: self.nodes[n].stop() for n in names if n in self.nodes}

    def __enter__(self) -> "Graph":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
