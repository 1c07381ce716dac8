"""The test-side ROS node (own rclpy context, spin-until helpers) shared by the DDS integration tests."""
from __future__ import annotations

import time


class Client:
    """A test-side ROS node in its own context."""

    def __init__(self, name: str = "test_client"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def spin_until(self, pred, timeout=10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)
            if pred():
                return True
        return False

    def call(self, srv_type, name, req, timeout=30.0):
        cli = self.node.create_client(srv_type, name)
        assert cli.wait_for_service(timeout_sec=timeout), f"{name} not available"
        fut = cli.call_async(req)
        assert self.spin_until(fut.done, timeout), f"{name} did not answer"
        return fut.result()

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)
