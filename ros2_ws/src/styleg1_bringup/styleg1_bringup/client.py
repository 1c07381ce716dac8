"""A blocking client for the StyleG1 graph (services and the tracking action), in its own rclpy context.

Used by the main job, the evaluation harness and the tests (the one client helper: tests create their own
publishers and subscriptions on ``client.node`` and wait with ``wait_until``), so that none grows its own
copy of "wait for the server, send, spin until done". Its executor spins in a thread of its own.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

Abort = Callable[[], "str | None"]


class StageAborted(RuntimeError):
    """The wait for a service or action was abandoned because ``abort()`` gave a reason (e.g. a node died)."""


class _AnyDone:
    def __init__(self, futs) -> None:
        self.futs = futs

    def done(self) -> bool:
        return any(f.done() for f in self.futs)


class _Flag:
    def __init__(self, fn) -> None:
        self.fn = fn

    def done(self) -> bool:
        return bool(self.fn())


class GraphClient:
    def __init__(self, name: str = "styleg1_client"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._stop = threading.Event()
        self._spin = threading.Thread(target=self._run, daemon=True)
        self._spin.start()
        self._clients: dict = {}

    def _run(self) -> None:
        while not self._stop.is_set():
            self.ex.spin_once(timeout_sec=0.02)

    @staticmethod
    def wait_until(pred: Callable[[], bool], timeout: float = 10.0) -> bool:
        """True as soon as ``pred()`` holds (callbacks run in the client's own thread), False on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(0.01)
        return bool(pred())

    @staticmethod
    def _wait(fut, timeout: float, abort: Abort | None = None) -> bool:
        """True once ``fut`` is done, False on timeout; :class:`StageAborted` as soon as ``abort()`` says why.

        A SIGKILLed server leaves the future pending until DDS liveliness notices (tens of seconds), so the
        orchestrator, which knows its processes, passes ``abort`` to end the wait at once."""
        end = time.monotonic() + timeout
        k = 0
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
            k += 1
            if abort is not None and k % 10 == 0:
                why = abort()
                if why:
                    raise StageAborted(why)
        return fut.done()

    def call(self, srv_type, name: str, request, timeout: float = 60.0, abort: Abort | None = None,
             resend_after: float | None = None):
        """Call a service; raises TimeoutError with the service name when it is absent or silent.

        ``resend_after``: for idempotent requests, send again when no answer came in that many seconds (the
        first answer wins). A server that has just (re)started can match the request before its reply
        writer matches us, and then the reply to the first call is lost."""
        cli = self._clients.get(name) or self.node.create_client(srv_type, name)
        self._clients[name] = cli
        if not cli.wait_for_service(timeout_sec=min(timeout, 30.0)):
            raise TimeoutError(f"service {name} is not available")
        end = time.monotonic() + timeout
        futs = [cli.call_async(request)]
        while True:
            left = end - time.monotonic()
            slice_ = left if resend_after is None else min(left, resend_after)
            for f in futs:
                if f.done():
                    return f.result()
            if slice_ <= 0:
                raise TimeoutError(f"service {name} did not answer within {timeout:.0f} s")
            if self._wait(_AnyDone(futs), slice_, abort):
                return next(f for f in futs if f.done()).result()
            if resend_after is not None and time.monotonic() < end:
                futs.append(cli.call_async(request))

    def run_action(self, action_type, name: str, goal, timeout: float = 600.0, feedback=None,
                   abort: Abort | None = None, resend_after: float = 10.0):
        """Send a goal and wait for its result; resends a goal that discovery lost (no answer in
        ``resend_after`` s)."""
        import uuid

        from rclpy.action import ActionClient
        from rclpy.action.client import ClientGoalHandle
        from unique_identifier_msgs.msg import UUID

        GoalResponse = action_type.Impl.SendGoalService.Response

        cli = self._clients.get(name) or ActionClient(self.node, action_type, name)
        self._clients[name] = cli
        if not cli.wait_for_server(timeout_sec=30.0):
            raise TimeoutError(f"action server {name} is not available")
        handle = None
        # The goal id is ours, so a goal whose *response* was lost (a server that matched our request writer
        # before our response reader) is still recognised by its feedback: then we ask for its result
        # instead of sending a second goal, which would run the whole trial again once the first ends.
        seen: set[bytes] = set()

        def on_feedback(fb_msg) -> None:
            seen.add(bytes(fb_msg.goal_id.uuid))
            if feedback is not None:
                feedback(fb_msg)

        for _ in range(3):
            goal_id = UUID(uuid=list(uuid.uuid4().bytes))
            fut = cli.send_goal_async(goal, feedback_callback=on_feedback, goal_uuid=goal_id)
            if self._wait(_AnyDone([fut, _Flag(lambda: bytes(goal_id.uuid) in seen)]), resend_after, abort):
                if fut.done():
                    handle = fut.result()
                else:  # running (its feedback arrives) although its acceptance never reached us
                    handle = ClientGoalHandle(cli, goal_id, GoalResponse(accepted=True))
                break
        if handle is None:
            raise TimeoutError(f"action server {name} never answered the goal")
        if not handle.accepted:
            raise RuntimeError(f"goal rejected by {name}")
        rfut = handle.get_result_async()
        try:
            done = self._wait(rfut, timeout, abort)
        except StageAborted:
            handle.cancel_goal_async()  # a live server stops the trial; a dead one cannot answer anyway
            raise
        if not done:
            raise TimeoutError(f"action {name} gave no result within {timeout:.0f} s")
        return rfut.result().result

    def close(self) -> None:
        """Stop spinning, take the node out of its executor, then destroy it (as ``trial.ClockWatcher.close``)."""
        self._stop.set()
        self._spin.join(timeout=10.0)
        if self._spin.is_alive():  # a callback still running: let the process exit take the node
            return
        self.ex.remove_node(self.node)
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)

    def __enter__(self) -> "GraphClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
