"""`ros2 run <package> <executable>` works where a ROS install exists: every node and tool is a console script of
its package, which colcon installs into ``lib/<package>/`` (where ``ros2 run`` looks), and the script runs the
module's own ``main``."""
from __future__ import annotations

import ast
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NODE_MODULES = {"style_gen_node.node", "retarget_node.node", "tracker_node.node", "g1_sim_bridge.node",
                "g1_sim_bridge.pose_commander", "g1_sim_bridge.unitree_sim", "g1_hw_bridge.node"}


def console_scripts() -> list[tuple[str, str, str]]:
    """(package, executable, module) of every console script declared in a workspace setup.py."""
    out = []
    for setup in sorted((REPO / "ros2_ws" / "src").glob("*/setup.py")):
        tree = ast.parse(setup.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword) and node.arg == "entry_points":
                for spec in ast.literal_eval(node.value).get("console_scripts", []):
                    name, target = (x.strip() for x in spec.split("="))
                    out.append((setup.parent.name, name, target.split(":")[0]))
    return out


def test_every_node_is_a_console_script_installed_where_ros2_run_looks():
    scripts = console_scripts()
    assert NODE_MODULES <= {m for _, _, m in scripts}, NODE_MODULES - {m for _, _, m in scripts}
    from importlib.metadata import distribution

    for pkg, name, module in scripts:
        exe = REPO / "ros2_ws" / "install" / pkg / "lib" / pkg / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} is not installed (make setup)"
        # the installed script loads its entry point by name: the installed distribution must map it to the module
        eps = [ep for ep in distribution(pkg).entry_points if ep.group == "console_scripts" and ep.name == name]
        assert eps and eps[0].value.split(":")[0] == module, (pkg, name, eps)
        assert callable(eps[0].load()), (pkg, name)


@pytest.mark.ros
def test_an_installed_node_runs_and_refuses_a_bad_parameter_by_name():
    exe = REPO / "ros2_ws" / "install" / "g1_sim_bridge" / "lib" / "g1_sim_bridge" / "g1_sim_bridge"
    r = subprocess.run([str(exe), "--ros-args", "-p", "mode:=warp"], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "mode" in (r.stdout + r.stderr), (r.returncode, r.stdout[-500:], r.stderr[-500:])
