"""style_gen_node in its own process over DDS: untrained refusal, good and bad requests, concurrency."""

from __future__ import annotations

import time

import pytest

from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.params import ros_params
from styleg1_ros.interfaces import TOPICS
from styleg1_bringup.client import GraphClient as RosClient

pytestmark = pytest.mark.ros


class Client(RosClient):
    """The shared test node plus the generate service client and a /style_gen/motion recorder."""

    def __init__(self):
        from style_msgs.srv import GenerateMotion

        super().__init__("gen_test_client")
        self.cli = self.node.create_client(GenerateMotion, "/style_gen/generate")
        self.Req = GenerateMotion.Request
        self.motions = []

    def subscribe(self):
        from style_msgs.msg import HumanMotion

        spec = TOPICS["/style_gen/motion"]
        self.node.create_subscription(HumanMotion, spec.name, self.motions.append, spec.qos())

    def send(self, **kw):
        assert self.cli.wait_for_service(timeout_sec=20), "/style_gen/generate not available"
        return self.cli.call_async(self.Req(**kw))

    def call(self, timeout=30.0, **kw):
        fut = self.send(**kw)
        assert self.wait_until(fut.done, timeout), "/style_gen/generate did not answer"
        return fut.result()


def _node(model_dir, **extra):
    return python_module("style_gen_node", "style_gen_node.node", *ros_params(model_dir=model_dir, **extra))


def test_untrained_node_refuses_clearly(untrained_dir, tmp_path):
    with Graph(tmp_path / "logs") as g:
        g.start(_node(untrained_dir), wait_ready=60)
        c = Client()
        try:
            r = c.call(content="walk", style="proud", style_intensity=1.0, seed=0, steps=10, duration_s=2.0)
            assert not r.success
            assert r.message.startswith("generator not trained:") and "run: python -m training.generator.train_vae" in r.message
            assert r.motion.num_frames == 0
            assert g.nodes["style_gen_node"].alive
        finally:
            c.close()


def test_node_generates_refuses_bad_input_and_queues_concurrent_requests(tiny_dir, tmp_path):
    with Graph(tmp_path / "logs") as g:
        g.start(_node(tiny_dir, allowed_root=[tmp_path]), wait_ready=60)
        c = Client()
        try:
            c.subscribe()
            r = c.call(content="walk", style="proud", style_intensity=1.5, seed=1, steps=10, duration_s=3.0)
            assert r.success, r.message
            m = r.motion
            assert m.num_frames == 60 and m.fps == pytest.approx(20.0)
            assert len(m.joint_names) == 22 and len(m.positions) == 60 * 22 * 3
            assert m.feature_dim == 263 and len(m.features) == 60 * 263
            assert m.content == "walk" and m.style == "proud" and m.seed == 1
            assert m.style_intensity == pytest.approx(1.5) and r.generation_time_s > 0
            assert c.wait_until(lambda: len(c.motions) >= 1, 10), "nothing published on /style_gen/motion"

            for kw, text in ((dict(content="nope", style="proud"), "unknown content id"),
                             (dict(content="walk", style="proud", style_intensity=float("nan")), "style_intensity is nan"),
                             (dict(content="walk", style="/etc/passwd"), "outside the allowed roots"),
                             (dict(content="walk", style="proud", steps=5000), "steps 5000 out of range"),
                             # auto intensity needs the retargeter and the tracker: the trial director's service
                             (dict(content="walk", style="proud", auto_intensity=True), "/trial/generate")):
                r = c.call(**kw)
                assert not r.success and text in r.message, r.message
            assert g.nodes["style_gen_node"].alive

            # still serving: the next good request, with the content's own length (6 s)
            r = c.call(content="walk", style="proud", style_intensity=1.0, seed=2, steps=5)
            assert r.success and r.motion.num_frames == 120, r.message
            # a candidate is answered and not published (the director's auto-intensity search)
            r = c.call(content="walk", style="proud", style_intensity=1.0, seed=3, steps=5, candidate=True)
            assert r.success and r.motion.num_frames == 120, r.message

            # concurrent requests are queued, not dropped
            futs = [c.send(content="walk", style="proud", style_intensity=1.0, seed=10 + i, steps=20,
                           duration_s=1.0 + 0.5 * i) for i in range(8)]
            assert c.wait_until(lambda: all(f.done() for f in futs), 60), \
                f"{sum(f.done() for f in futs)}/8 concurrent requests answered"
            for i, f in enumerate(futs):
                res = f.result()
                assert res.success, res.message
                assert res.motion.num_frames == 20 + 10 * i and res.motion.seed == 10 + i
            assert c.wait_until(lambda: len(c.motions) >= 10, 10), len(c.motions)
            time.sleep(0.5)
            assert len(c.motions) == 10, f"{len(c.motions)} motions published for 10 requests and a candidate"
        finally:
            c.close()
