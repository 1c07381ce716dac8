"""The hardware bridge as a real process over DDS, with this test as the robot behind ``lowstate`` / ``lowcmd``.

The test publishes signed ``LowState`` from a thread (a perfect robot: every joint is where the newest
command put it, the IMU says what the test decides) and records every ``lowcmd``. That is a robot the test can
make stale, tilt or lie about its CRC, which the simulated robot never does.

The bridge runs with its shipped rules: a ``lowcmd`` for every policy target and a 50 Hz stream otherwise (the
control period), ``lowstate`` stale after 60 ms (3 control periods); the test's robot publishes ``lowstate`` at the
G1's 500 Hz. The gap distribution of the link is a figure of ``make bench`` (benchmarks/bench_hw_bridge.py).
"""
from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest

from g1_robot import CONTROL_PERIOD_S, JOINT_NAMES, NUM_JOINTS, robot_table
from styleg1_bringup.client import GraphClient
from styleg1_bringup.graph import Graph, python_module
from styleg1_ros.interfaces import TOPICS
from styleg1_ros.params import ros_params

pytestmark = pytest.mark.ros

UP = np.array([1.0, 0.0, 0.0, 0.0])
DAMPING, STAND_UP, HOLD, POLICY = 1, 2, 3, 4
RATE = 500.0                        # Hz of the test robot's lowstate: the G1's
PERIOD_MS = 1e3 * CONTROL_PERIOD_S  # the bridge's command period (its default rate) and stale unit


class FakeG1:
    """The robot side of the link: signed lowstate at ``rate`` Hz, every lowcmd kept with its receive time."""

    def __init__(self, client: GraphClient, rate: float = RATE):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from unitree_hg.msg import LowCmd, LowState

        from unitree_lowlevel.lowlevel import read_lowcmd

        self.read_lowcmd = read_lowcmd
        self.c, self.rate = client, rate
        self.table = robot_table()
        self.q = self.table.default_pose.copy() * 0.5  # slumped in the gantry
        self.quat = UP.copy()
        self.tick = 0
        self.corrupt_next = 0
        self.publishing = threading.Event()
        self.publishing.set()
        self.cmds: list[tuple[float, object]] = []  # (receive time, MotorCommand in table order)
        self.diag: list[tuple[float, dict]] = []
        self.lock = threading.Lock()
        self.msg = LowState()
        n = client.node
        self.pub = n.create_publisher(LowState, "lowstate", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        n.create_subscription(LowCmd, "lowcmd", self._on_cmd, QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, TOPICS["/diagnostics"].qos())
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _on_cmd(self, msg) -> None:
        from unitree_lowlevel.crc import lowcmd_crc

        assert int(msg.crc) == lowcmd_crc(msg), "the bridge sent a lowcmd with a wrong CRC"
        cmd = self.read_lowcmd(msg)
        with self.lock:
            self.cmds.append((time.monotonic(), cmd))
            if cmd.enable and (cmd.kp > 0).any():
                self.q = cmd.q.copy()  # a perfect robot: where it was told to be

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            if st.name.startswith("g1_hw_bridge"):
                self.diag.append((time.monotonic(), {kv.key: kv.value for kv in st.values}))

    def _run(self) -> None:
        from unitree_lowlevel.lowlevel import fill_lowstate

        period, due = 1.0 / self.rate, time.perf_counter()
        while not self._stop.is_set():
            due += period
            d = due - time.perf_counter()
            if d > 0:
                time.sleep(d)
            if not self.publishing.is_set():
                continue
            with self.lock:
                self.tick += int(round(1e3 * period))
                # every other state corrupted while asked (the valid ones between keep the link fresh): upside
                # down, with one bit of the CRC flipped
                corrupt = self.corrupt_next > 0 and (self.tick // int(round(1e3 * period))) % 2 == 0
                fill_lowstate(self.msg, self.tick, self.q, np.zeros(NUM_JOINTS), np.zeros(NUM_JOINTS),
                              np.array([0.0, 1.0, 0.0, 0.0]) if corrupt else self.quat, np.zeros(3),
                              np.array([0.0, 0.0, 9.81]))
                if corrupt:
                    self.corrupt_next -= 1
                    self.msg.crc ^= 0x1
            self.pub.publish(self.msg)

    def phase(self) -> str | None:
        return self.diag[-1][1]["phase"] if self.diag else None

    def latest(self, key: str) -> str | None:
        return self.diag[-1][1].get(key) if self.diag else None

    def commands_since(self, t: float):
        with self.lock:
            return [c for tc, c in self.cmds if tc >= t]

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)


def request(client: GraphClient, phase: int):
    from style_msgs.srv import SetPhase

    return client.call(SetPhase, "/g1/hw/phase", SetPhase.Request(phase=phase), timeout=20)


def is_damping(cmd, kd: float = 8.0) -> bool:
    return bool(cmd.enable and np.all(cmd.kp == 0.0) and np.allclose(cmd.kd, kd))


@pytest.fixture
def hw(tmp_path):
    graph = Graph(tmp_path / "logs")
    client = GraphClient("fake_g1")
    robot = FakeG1(client)
    spec = python_module("g1_hw_bridge", "g1_hw_bridge.node",
                         *ros_params(mode="realtime", stand_up_s=0.5, stats_out=tmp_path / "hw_stats.json"))
    try:
        graph.start(spec)
        assert client.wait_until(lambda: robot.phase() is not None and len(robot.cmds) > 20, 20), \
            "no lowcmd / diagnostics from the bridge"
        yield graph, client, robot
    finally:
        robot.stop()
        graph.stop()
        client.close()


def targets_publisher(client: GraphClient):
    """A /g1/joint_targets publisher the bridge has matched (a message sent before that is lost)."""
    from style_msgs.msg import JointTargets

    pub = client.node.create_publisher(JointTargets, "/g1/joint_targets", TOPICS["/g1/joint_targets"].qos("realtime"))
    assert client.wait_until(lambda: pub.get_subscription_count() > 0, 10), "the bridge never matched the targets"
    return pub


def to_policy(client, robot) -> None:
    assert request(client, STAND_UP).success
    assert client.wait_until(lambda: robot.phase() == "HOLD", 10), (robot.phase(), robot.latest("last_fault"))
    assert request(client, POLICY).success


def test_starts_in_damping_and_refuses_a_jump_to_policy(hw):
    graph, client, robot = hw
    assert robot.phase() == "DAMPING"
    cmds = robot.commands_since(0.0)
    assert all(is_damping(c) for c in cmds[:20]), "the first commands of a bridge are damping"
    res = request(client, POLICY)
    assert not res.success and res.phase == DAMPING and "not allowed" in res.message
    # the real-robot path has no reset: a trial must not be able to teleport it
    from style_msgs.srv import ResetSim

    r = client.call(ResetSim, "/g1/reset", ResetSim.Request(), timeout=20)
    assert not r.success and "real G1" in r.message


def test_stand_up_interpolates_then_policy_targets_reach_the_motors_clamped(hw):
    from style_msgs.msg import JointTargets

    graph, client, robot = hw
    table = robot.table
    t0 = time.monotonic()
    to_policy(client, robot)
    stand = [c for c in robot.commands_since(t0) if (c.kp > 0).any()]
    # the stand-up goes from the slumped pose to the default pose without a jump
    steps = np.abs(np.diff(np.stack([c.q for c in stand]), axis=0)).max()
    assert np.allclose(stand[-1].q, table.default_pose, atol=1e-3) and steps < 0.05, steps
    pub = targets_publisher(client)
    target = table.default_pose.copy()
    target[JOINT_NAMES.index("left_knee_joint")] += 0.2
    t1 = time.monotonic()
    for _ in range(10):
        pub.publish(JointTargets(joint_names=list(JOINT_NAMES), positions=target.tolist(),
                                 kp=(table.gains("stiff")[0] * 10).tolist(), kd=[1.0] * NUM_JOINTS))
        time.sleep(PERIOD_MS * 1e-3)
    sent = [c for c in robot.commands_since(t1) if np.allclose(c.q, target, atol=1e-5)]
    assert sent, "the policy's targets never reached lowcmd"
    assert all((c.kp <= 500.0).all() for c in sent) and (sent[-1].kp == 500.0).any(), "kp is clamped to 500"
    # the policy goes silent: HOLD at its last target, not a jump back
    assert client.wait_until(lambda: robot.phase() == "HOLD", 5), robot.phase()
    last = robot.commands_since(time.monotonic() - 0.05)[-1]
    assert np.allclose(last.q, target, atol=1e-5) and (last.kp > 0).all()


def test_nan_and_out_of_limit_targets_are_never_sent(hw):
    from style_msgs.msg import JointTargets

    graph, client, robot = hw
    table = robot.table
    pub = targets_publisher(client)
    for bad_value in (float("nan"), float(table.upper[0]) + 0.5):
        to_policy(client, robot)
        bad = table.default_pose.copy()
        bad[0] = bad_value
        t = time.monotonic()
        pub.publish(JointTargets(joint_names=list(JOINT_NAMES), positions=bad.tolist()))
        assert client.wait_until(lambda: robot.phase() == "DAMPING", 5), robot.phase()
        # the diagnostics and the lowcmd stream are two topics: the first damping command may arrive just after
        assert client.wait_until(lambda: bool(c := robot.commands_since(t)) and is_damping(c[-1]), 2)
        after = robot.commands_since(t)
        assert after and all(np.isfinite(c.q).all() for c in after)
        assert all(((c.q >= table.lower - 1e-6) & (c.q <= table.upper + 1e-6)).all() for c in after)
        assert not any(np.isclose(c.q[0], bad_value) for c in after)
        assert "policy target" in robot.latest("last_fault")
        assert request(client, DAMPING).success  # (already there: always accepted)


def test_stale_lowstate_damps_within_three_periods(hw):
    graph, client, robot = hw
    to_policy(client, robot)
    robot.publishing.clear()  # the robot goes quiet
    t_quiet = time.monotonic()
    assert client.wait_until(lambda: robot.phase() == "DAMPING", 5), robot.phase()
    fault = robot.latest("last_fault")
    assert fault.startswith("lowstate stale for")
    stale_ms = float(fault.split("for ")[1].split(" ms")[0])
    # detected at the first command after 3 periods without a state: within one more period of it, plus the
    # scheduling of a Python thread on a shared machine
    print(f"\nstale lowstate detected after {stale_ms:.1f} ms (3 periods = {3 * PERIOD_MS:.0f} ms)")
    assert 3 * PERIOD_MS < stale_ms < 4 * PERIOD_MS + 15.0, fault
    after = [c for c in robot.commands_since(t_quiet)]
    assert after and is_damping(after[-1])
    robot.publishing.set()
    time.sleep(0.2)
    assert robot.phase() == "DAMPING", "a robot that comes back stays damped until asked"


def test_tilt_past_the_bound_damps(hw):
    graph, client, robot = hw
    to_policy(client, robot)
    with robot.lock:
        a = 0.9  # rad about x: beyond the 0.8 rad bound
        robot.quat = np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])
    assert client.wait_until(lambda: robot.phase() == "DAMPING", 5), robot.phase()
    assert robot.latest("last_fault").startswith("tilt 52 deg")


def test_a_corrupted_lowstate_is_refused(hw):
    graph, client, robot = hw
    to_policy(client, robot)
    with robot.lock:
        robot.corrupt_next = 25
    assert client.wait_until(lambda: robot.corrupt_next == 0, 5)
    # the count arrives with the bridge's next diagnostics (every 0.5 s): wait for one published after the last
    # corrupted state went out
    t_done = time.monotonic()
    assert client.wait_until(lambda: robot.diag[-1][0] > t_done + 0.6, 5), "no diagnostics after the corruption"
    counted = int(robot.latest("crc_errors"))
    # lowstate is best effort, keep last 2 in realtime (a control loop wants the newest state, not every one): a
    # stall of the bridge's executor longer than 2 states overwrites samples it never sees, corrupted or valid
    # (on a loaded machine 24 of the 25 arrived). Each one that arrived is counted; none was used: every corrupted
    # state says the robot is upside down, so one used is a tilt fault and DAMPING.
    print(f"\n{counted} of 25 corrupted lowstates counted")
    assert 15 <= counted <= 25, robot.diag[-1]
    assert robot.phase() in ("POLICY", "HOLD") and not robot.latest("last_fault").startswith("tilt"), \
        f"a state with a wrong CRC was used: {robot.latest('last_fault')}"


def test_a_restarted_bridge_comes_up_in_damping(hw):
    graph, client, robot = hw
    to_policy(client, robot)
    assert robot.phase() in ("POLICY", "HOLD")
    graph.kill("g1_hw_bridge", signal.SIGKILL)
    t = time.monotonic()
    graph.restart("g1_hw_bridge")
    assert client.wait_until(lambda: len(robot.commands_since(t)) > 20, 20)
    assert all(is_damping(c) for c in robot.commands_since(t)), "a restarted bridge resumed something else"
    assert client.wait_until(lambda: robot.diag[-1][0] > t and robot.phase() == "DAMPING", 5)


def test_dry_run_commands_nothing(tmp_path):
    from unitree_hg.msg import LowCmd

    graph = Graph(tmp_path / "logs")
    client = GraphClient("fake_g1_dry")
    robot = FakeG1(client)
    dry: list = []
    client.node.create_subscription(LowCmd, "lowcmd/dry_run", dry.append, TOPICS["lowcmd/dry_run"].qos())
    try:
        graph.start(python_module("g1_hw_bridge", "g1_hw_bridge.node",
                                  *ros_params(mode="realtime", stand_up_s=0.5, dry_run=True)))
        assert client.wait_until(lambda: len(dry) > 20 and robot.phase() == "DAMPING", 20)
        assert request(client, STAND_UP).success
        assert client.wait_until(lambda: robot.phase() == "HOLD", 10), robot.phase()
        # every command was computed (the stand-up ran on the robot's measured pose) and none reached lowcmd
        assert robot.cmds == [] and len(dry) > 30 and robot.latest("dry_run") == "true"
    finally:
        robot.stop()
        graph.stop()
        client.close()
