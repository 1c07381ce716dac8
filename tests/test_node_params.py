"""Node options are declared ROS parameters: set by -p and by a params file, described, range-checked."""
from __future__ import annotations

import pytest

from styleg1_bringup.client import GraphClient
from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.params import ros_params

pytestmark = pytest.mark.ros


def test_tracker_options_from_a_params_file_and_the_command_line(tmp_path):
    from rcl_interfaces.srv import DescribeParameters, GetParameters

    yaml = tmp_path / "params.yaml"
    yaml.write_text("tracker_node:\n  ros__parameters:\n    stale_periods: 7\n    controller: pd\n"
                    "    estimator: kinematic\n")
    with Graph(tmp_path / "logs") as g:
        g.start(python_module("tracker_node", "tracker_node.node", "--ros-args", "--params-file", str(yaml),
                              *ros_params(max_wall_factor=33.0)))
        c = GraphClient("param_probe")
        try:
            got = c.call(GetParameters, "/tracker_node/get_parameters",
                         GetParameters.Request(names=["stale_periods", "controller", "max_wall_factor", "mode"]))
            desc = c.call(DescribeParameters, "/tracker_node/describe_parameters",
                          DescribeParameters.Request(names=["stale_periods"]))
        finally:
            c.close()
        log = g.nodes["tracker_node"]
        assert log.wait_for("[INFO]", 5)
    v = got.values
    assert (v[0].integer_value, v[1].string_value, v[2].double_value, v[3].string_value) == (7, "pd", 33.0, "lockstep")
    d = desc.descriptors[0]
    assert d.read_only and "control periods" in d.description
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 1000)
    assert "controller 'pd-playback', pose estimate leg odometry + IMU (estimator:=kinematic)" in "\n".join(log.lines)
    # the node acted on the file's values


@pytest.mark.parametrize("params,needle", [
    ({"stale_periods": 0}, "stale_periods"),          # below its range
    ({"controller": "mpc"}, "'controller' is 'mpc'"),  # not one of the choices
    ({"estimator": "nowhere.pt"}, "estimator:=nowhere.pt: velocity model nowhere.pt not found"),
])
def test_a_bad_option_stops_the_node_naming_it(tmp_path, params, needle):
    with Graph(tmp_path / "logs") as g:
        with pytest.raises(RuntimeError) as e:
            g.start(python_module("tracker_node", "tracker_node.node", *ros_params(**params)), wait_ready=60.0)
    assert needle in str(e.value), str(e.value)
    assert "Traceback" not in str(e.value)  # a user's mistake is said in one line, not as a crash


def test_an_old_style_flag_is_refused_with_the_way_to_set_options(tmp_path):
    """Node options moved to ROS parameters: a command-line flag is refused, not ignored."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "tracker_node.node", "--mode", "realtime"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "unexpected arguments ['--mode', 'realtime']" in r.stderr
    assert "--ros-args -p name:=value" in r.stderr
