"""retarget_node over real DDS in its own process: topic path (when asked for), service path, bad input, late-joining
subscriber."""
from __future__ import annotations

import time

import numpy as np
import pytest

from g1_robot import JOINT_NAMES
from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.interfaces import TOPICS
from styleg1_bringup.client import GraphClient as Client

pytestmark = pytest.mark.ros

WALK = "dataset-2_walk_normal_001"


@pytest.fixture()
def node_graph(tmp_path):
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("retarget_node", "retarget_node.node", "--ros-args", "-p", "retarget_topic:=true"),
                wait_ready=60.0)
        yield g


def _motion(clip, frames=75, motion_id="dds-walk"):
    from style_msgs.msg import HumanMotion

    from retarget_node.convert import joints_to_human_motion

    j, fps = clip(WALK)
    return joints_to_human_motion(j[:frames], fps, HumanMotion, motion_id=motion_id, content="walk", style="normal")


def test_motion_over_dds_is_retargeted_and_a_late_subscriber_gets_the_reference(node_graph, clip):
    from style_msgs.msg import HumanMotion, RobotReference

    pub_client = Client("motion_source")
    try:
        spec = TOPICS["/style_gen/motion"]
        pub = pub_client.node.create_publisher(HumanMotion, spec.name, spec.qos())
        assert pub_client.wait_until(lambda: pub.get_subscription_count() > 0, 20.0), "retarget_node not subscribed"
        pub.publish(_motion(clip))
        # the reference is published before anybody listens on /reference (the node logs it)
        proc = node_graph.nodes["retarget_node"]
        published = lambda: any("published on /reference" in ln for ln in proc.lines)  # noqa: E731
        assert pub_client.wait_until(published, 30.0), proc.tail()
    finally:
        pub_client.close()

    late = Client("late_tracker")  # joins after the reference was published
    try:
        got: list = []
        late.node.create_subscription(RobotReference, "/reference", got.append, TOPICS["/reference"].qos())
        assert late.wait_until(lambda: bool(got), 20.0), "late subscriber did not receive the latched reference"
        ref = got[-1]
        assert ref.source_motion_id == "dds-walk"
        assert list(ref.joint_names) == list(JOINT_NAMES)
        assert ref.fps == pytest.approx(30.0) and ref.num_frames == 75
        q = np.asarray(ref.joint_positions).reshape(ref.num_frames, 29)
        assert np.isfinite(q).all()
        assert ref.feasibility.joint_limit_violations == 0
    finally:
        late.close()
    assert node_graph.nodes["retarget_node"].alive


def test_service_answers_bad_input_and_keeps_serving(node_graph, clip):
    from style_msgs.srv import RetargetMotion

    c = Client()
    try:
        bad = RetargetMotion.Request()
        bad.motion = _motion(clip, frames=60, motion_id="bad-names")
        bad.motion.joint_names = ["Hips"] + list(bad.motion.joint_names[1:])
        res = c.call(RetargetMotion, "/retarget/retarget", bad)
        assert not res.success and "wrong skeleton" in res.message

        nan = RetargetMotion.Request()
        nan.motion = _motion(clip, frames=60, motion_id="nan")
        pos = list(nan.motion.positions)
        pos[100] = float("nan")
        nan.motion.positions = pos
        res = c.call(RetargetMotion, "/retarget/retarget", nan)
        assert not res.success and "NaN" in res.message

        short = RetargetMotion.Request()
        short.motion = _motion(clip, frames=3, motion_id="short")
        res = c.call(RetargetMotion, "/retarget/retarget", short)
        assert not res.success and "too few frames" in res.message

        sizes = RetargetMotion.Request()
        sizes.motion = _motion(clip, frames=60, motion_id="sizes")
        sizes.motion.num_frames = 61
        res = c.call(RetargetMotion, "/retarget/retarget", sizes)
        assert not res.success and "positions has" in res.message

        good = RetargetMotion.Request()
        good.motion = _motion(clip, frames=60, motion_id="good")
        good.publish = False
        res = c.call(RetargetMotion, "/retarget/retarget", good)
        assert res.success, res.message
        assert res.reference.num_frames == 60 and res.retarget_time_s > 0
        assert len(res.reference.joint_positions) == 60 * 29
    finally:
        c.close()
    assert node_graph.nodes["retarget_node"].alive
