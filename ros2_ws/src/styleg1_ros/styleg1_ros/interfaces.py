"""The ROS interface of StyleG1 in one table: topic names, message types and QoS.

Nodes, the recorder, the bag reader and the tests take names and QoS from here, so a renamed topic or a
changed durability cannot drift between publisher and subscriber.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

READY_LINE = "STYLEG1_READY"  # printed on stdout by every node once it serves


@dataclass(frozen=True)
class TopicSpec:
    name: str
    msgtype: str             # ROS 2 type name, e.g. "style_msgs/msg/RobotState"
    depth: int = 10
    reliable: bool = True
    transient_local: bool = False
    control: bool = False    # a control-loop stream: best effort, keep last, shallow in realtime (see below)
    record: bool = True      # recorded by default (the 500 Hz low-level streams only when asked for)

    def qos(self, mode: str = "lockstep", depth: int | None = None):
        """The QoS of this topic for a clock mode ("lockstep" or "realtime").

        A control loop on the wall clock wants the newest sample, not a complete history: a reliable
        stream that loses one sample holds every later one back until the retransmission (measured: holes of
        75-1300 ms in a 50 Hz stream on 2 loaded cores), and stale data is worse than lost data. So the
        control streams are best effort, keep last ``REALTIME_CONTROL_DEPTH`` in realtime. Lockstep advances
        one period per command and so needs every command: reliable with a deep history there. A best-effort
        reader matches both, so monitors that only watch may always ask for best effort.

        ``depth`` overrides the history depth: a recorder keeps a deep *reader* history even on a best-effort
        stream, so that its own slowness (writing a bag) does not overwrite samples it has not taken yet.
        """
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        if mode not in CLOCK_MODES:
            raise ValueError(f"unknown clock mode {mode!r}; expected one of {CLOCK_MODES}")
        if self.control and mode == "realtime":
            return QoSProfile(depth=depth or REALTIME_CONTROL_DEPTH, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        return QoSProfile(
            depth=depth or self.depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE if self.reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if self.transient_local else DurabilityPolicy.VOLATILE,
        )

    def is_best_effort(self, mode: str = "lockstep") -> bool:
        return (self.control and mode == "realtime") or not self.reliable

    def msg_class(self):
        pkg, kind, name = self.msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


# The streams have deep histories: a lockstep bridge publishes several hundred messages per wall second, and
# a reliable writer drops the oldest unacknowledged samples once a slower reader (the recorder writing
# sqlite on a loaded machine) is more than `depth` behind. 1000 samples is 20 s of 50 Hz data.
STREAM_DEPTH = 1000
CLOCK_MODES = ("lockstep", "realtime")
REALTIME_CONTROL_DEPTH = 2  # keep last 2: the newest state / command, one in reserve for a reader mid-take

TOPICS: dict[str, TopicSpec] = {t.name: t for t in (
    TopicSpec("/style_gen/motion", "style_msgs/msg/HumanMotion", depth=5),
    TopicSpec("/reference", "style_msgs/msg/RobotReference", depth=1, transient_local=True),
    TopicSpec("/tracker/status", "style_msgs/msg/TrackingStatus", depth=STREAM_DEPTH),
    # the robot's own pose estimate (leg odometry + IMU heading, tracker_node.estimator) in the trial's frame
    TopicSpec("/tracker/odometry", "nav_msgs/msg/Odometry", depth=STREAM_DEPTH),
    TopicSpec("/g1/joint_targets", "style_msgs/msg/JointTargets", depth=STREAM_DEPTH, control=True),
    TopicSpec("/g1/state", "style_msgs/msg/RobotState", depth=STREAM_DEPTH, control=True),
    TopicSpec("/g1/joint_states", "sensor_msgs/msg/JointState", depth=STREAM_DEPTH),
    TopicSpec("/g1/imu", "sensor_msgs/msg/Imu", depth=STREAM_DEPTH),
    TopicSpec("/g1/ground_truth", "nav_msgs/msg/Odometry", depth=STREAM_DEPTH),
    TopicSpec("/g1/contacts", "style_msgs/msg/FootContacts", depth=STREAM_DEPTH),
    TopicSpec("/clock", "rosgraph_msgs/msg/Clock", depth=STREAM_DEPTH),
    # the robot for RViz / Foxglove: its URDF (latched) and its links (the bridge), plus the reference as a ghost
    # on frames "reference/..." (the tracker)
    TopicSpec("/robot_description", "std_msgs/msg/String", depth=1, transient_local=True),
    TopicSpec("/reference_description", "std_msgs/msg/String", depth=1, transient_local=True),
    TopicSpec("/tf", "tf2_msgs/msg/TFMessage", depth=STREAM_DEPTH),
    # the hardware path (g1_hw_bridge <-> a G1 or the simulated robot behind Unitree's topics): 500 Hz streams
    # named as Unitree's ROS 2 interface names them (DDS rt/lowcmd, rt/lowstate)
    TopicSpec("lowcmd", "unitree_hg/msg/LowCmd", depth=STREAM_DEPTH, control=True, record=False),
    TopicSpec("lowstate", "unitree_hg/msg/LowState", depth=STREAM_DEPTH, control=True, record=False),
    TopicSpec("lowcmd/dry_run", "unitree_hg/msg/LowCmd", depth=STREAM_DEPTH, record=False),
    TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", depth=100),
)}

SERVICES = {
    "/style_gen/generate": "style_msgs/srv/GenerateMotion",
    "/style_gen/regenerate": "style_msgs/srv/RegenerateMotion",   # the rest of a served motion at another lambda
    "/trial/change_style": "style_msgs/srv/ChangeStyle",          # a live change of the running trial's style (director)
    "/trial/generate": "style_msgs/srv/GenerateMotion",           # generate, with auto intensity (director)
    "/retarget/retarget": "style_msgs/srv/RetargetMotion",
    "/tracker/update_reference": "style_msgs/srv/UpdateReference",
    "/g1/reset": "style_msgs/srv/ResetSim",
    "/g1/perturb": "style_msgs/srv/Perturb",
    "/g1/hw/phase": "style_msgs/srv/SetPhase",      # g1_hw_bridge: the safety state machine
    "/g1/sim/reset": "style_msgs/srv/ResetSim",     # the simulated robot behind lowcmd / lowstate (no real G1 has it)
}
ACTIONS = {"/tracker/track": "style_msgs/action/TrackReference"}

RECORDED_TOPICS = tuple(sorted(n for n, t in TOPICS.items() if t.record))
BRIDGE_TOPICS = ("/g1/state", "/g1/joint_states", "/g1/imu", "/g1/ground_truth", "/g1/contacts", "/clock")
