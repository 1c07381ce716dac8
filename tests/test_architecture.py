"""The layering contract (tests/architecture.py) holds for the tree, and catches a back edge when one is added."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from architecture import check

REPO = Path(__file__).resolve().parents[1]


def test_the_tree_is_layered():
    problems = check(REPO)
    assert not problems, "\n".join(problems)


def _copy_sources(dst: Path) -> None:
    """The python sources and package.xml files of the workspace and training (what the check reads)."""
    for src in [*(REPO / "ros2_ws" / "src").rglob("*.py"), *(REPO / "ros2_ws" / "src").glob("*/package.xml"),
                *(REPO / "training").rglob("*.py")]:
        if "__pycache__" in src.parts:
            continue
        out = dst / src.relative_to(REPO)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, out)


@pytest.mark.parametrize("file,line,expect", [
    # a core module that reaches for rclpy
    ("ros2_ws/src/tracker_node/tracker_node/controller.py", "import rclpy", "core module tracker_node.controller imports rclpy"),
    # a node that imports the launcher (the old topic table home)
    ("ros2_ws/src/retarget_node/retarget_node/node.py", "from styleg1_bringup import demo",
     "retarget_node.node imports the launcher"),
    # training that imports a node module
    ("training/tracker/evaluate.py", "from tracker_node.node import TrackerNode", "training imports node module"),
    # the robot table that depends on a core above it (inside a function: still an edge)
    ("ros2_ws/src/g1_robot/g1_robot/reference.py", "def f():\n    from retarget_node.core import retarget",
     "(layer 1) imports retarget_node.core"),
    # the launcher used by bag analysis' lower layer
    ("ros2_ws/src/styleg1_ros/styleg1_ros/messages.py", "from styleg1_bringup.bag import read_bag", "imports the launcher"),
    # the simulated robot that reaches into the hardware bridge (both stand on unitree_lowlevel)
    ("ros2_ws/src/g1_sim_bridge/g1_sim_bridge/unitree_sim.py", "from g1_hw_bridge.safety import Phase",
     "the simulated robot imports the hardware bridge"),
    # a bridge that knows the tracker
    ("ros2_ws/src/g1_sim_bridge/g1_sim_bridge/sim.py", "from tracker_node.controller import TrackingController",
     "a bridge imports the tracker"),
    ("ros2_ws/src/g1_hw_bridge/g1_hw_bridge/safety.py", "from tracker_node.policy import load_policy",
     "a bridge imports the tracker"),
    # a generator that runs the tracker, a bridge or the retargeter (auto intensity is the trial director's)
    ("ros2_ws/src/style_gen_node/style_gen_node/service.py", "def f():\n    from tracker_node.offline import run_rollout",
     "the generator imports the tracker"),
    ("ros2_ws/src/style_gen_node/style_gen_node/pipeline.py", "from g1_sim_bridge.sim import G1Sim",
     "the generator imports a bridge"),
    ("ros2_ws/src/style_gen_node/style_gen_node/node.py", "from retarget_node.core import retarget",
     "the generator imports the retargeter"),
    # the low-level codec that reaches for rclpy
    ("ros2_ws/src/unitree_lowlevel/unitree_lowlevel/cdr.py", "import rclpy", "unitree_lowlevel.cdr imports rclpy"),
])
def test_a_back_edge_is_caught(tmp_path, file, line, expect):
    _copy_sources(tmp_path)
    assert check(tmp_path) == []
    f = tmp_path / file
    f.write_text(f.read_text() + "\n\n" + line + "\n")
    problems = check(tmp_path)
    assert any(expect in p and file in p for p in problems), problems


def test_an_undeclared_dependency_is_caught(tmp_path):
    _copy_sources(tmp_path)
    xml = tmp_path / "ros2_ws/src/tracker_node/package.xml"
    xml.write_text(xml.read_text().replace("<exec_depend>g1_robot</exec_depend>", ""))
    assert any("tracker_node/package.xml: imports g1_robot but does not declare it" in p for p in check(tmp_path))
