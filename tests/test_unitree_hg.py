"""Unitree hg low-level messages field for field, their C-struct packing, and the CRC the robot checks —
against vectors computed here, independently, from the written algorithm."""
from __future__ import annotations

import struct

import numpy as np
import pytest

from unitree_lowlevel import crc as C


def reference_crc(words) -> int:
    """The algorithm as written: CRC-32, poly 0x04C11DB7, init 0xFFFFFFFF, MSB first, no reflection, no final
    xor, over 32-bit words (Unitree's loop: shift, xor the polynomial on a carry, xor it again on a data bit)."""
    crc = 0xFFFFFFFF
    for w in words:
        for bit in range(31, -1, -1):
            carry = crc & 0x80000000
            crc = (crc << 1) & 0xFFFFFFFF
            if carry:
                crc ^= 0x04C11DB7
            if (w >> bit) & 1:
                crc ^= 0x04C11DB7
    return crc


def _random_lowcmd(rng):
    from unitree_hg.msg import LowCmd

    m = LowCmd()
    m.mode_pr, m.mode_machine = 0, int(rng.integers(1, 6))
    for k, mc in enumerate(m.motor_cmd):
        mc.mode = int(k < 29)
        mc.q, mc.dq, mc.tau = (float(v) for v in rng.normal(0, 1, 3))
        mc.kp, mc.kd = float(rng.uniform(20, 200)), float(rng.uniform(1, 8))
    return m


def test_messages_are_unitrees_field_for_field():
    from unitree_hg.msg import IMUState, LowCmd, LowState, MotorCmd, MotorState

    f = lambda cls: list(cls.get_fields_and_field_types().items())  # noqa: E731
    assert f(MotorCmd) == [("mode", "uint8"), ("q", "float"), ("dq", "float"), ("tau", "float"), ("kp", "float"),
                           ("kd", "float"), ("reserve", "uint32")]
    assert f(LowCmd) == [("mode_pr", "uint8"), ("mode_machine", "uint8"), ("motor_cmd", "unitree_hg/MotorCmd[35]"),
                         ("reserve", "uint32[4]"), ("crc", "uint32")]
    assert f(IMUState) == [("quaternion", "float[4]"), ("gyroscope", "float[3]"), ("accelerometer", "float[3]"),
                           ("rpy", "float[3]"), ("temperature", "int16")]
    assert f(MotorState) == [("mode", "uint8"), ("q", "float"), ("dq", "float"), ("ddq", "float"), ("tau_est", "float"),
                             ("temperature", "int16[2]"), ("vol", "float"), ("sensor", "uint32[2]"),
                             ("motorstate", "uint32"), ("reserve", "uint32[4]")]
    assert f(LowState) == [("version", "uint32[2]"), ("mode_pr", "uint8"), ("mode_machine", "uint8"), ("tick", "uint32"),
                           ("imu_state", "unitree_hg/IMUState"), ("motor_state", "unitree_hg/MotorState[35]"),
                           ("wireless_remote", "uint8[40]"), ("reserve", "uint32[4]"), ("crc", "uint32")]


def test_packed_sizes_are_the_c_structs():
    assert C.LOWCMD_SIZE == 1004 and C.LOWSTATE_SIZE == 2092


def test_table_crc_is_the_catalogued_crc32_mpeg2():
    # CRC-32/MPEG-2 (poly 0x04C11DB7, init 0xFFFFFFFF, no reflection, no xorout): check value of "123456789"
    assert C.crc32_msb(b"123456789") == 0x0376E6E7


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lowcmd_crc_matches_the_written_algorithm(seed):
    m = _random_lowcmd(np.random.default_rng(seed))
    packed = C.pack_lowcmd(m)
    # the packing by hand: header, 35 motors, reserve, crc — little-endian words with the C padding
    assert packed[:4] == struct.pack("<BBxx", 0, m.mode_machine)
    q0 = struct.unpack_from("<f", packed, 4 + 4)[0]
    assert q0 == pytest.approx(m.motor_cmd[0].q, rel=1e-6)
    words = struct.unpack("<251I", packed)
    expected = reference_crc(words[:250])
    assert C.lowcmd_crc(m) == expected
    C.sign_lowcmd(m)
    assert m.crc == expected
    m.motor_cmd[3].q += 1e-3  # any change to a command changes its CRC
    assert C.lowcmd_crc(m) != expected


def test_a_corrupted_lowstate_is_recognised():
    from unitree_hg.msg import LowState

    rng = np.random.default_rng(3)
    s = LowState()
    s.tick, s.mode_machine = 123456, 4
    s.imu_state.quaternion = [1.0, 0.0, 0.0, 0.0]
    for ms in s.motor_state:
        ms.q, ms.dq, ms.tau_est = (float(v) for v in rng.normal(0, 1, 3))
    words = struct.unpack("<523I", C.pack_lowstate(s))
    s.crc = reference_crc(words[:522])
    assert C.lowstate_crc_ok(s)
    s.motor_state[7].q += 0.01
    assert not C.lowstate_crc_ok(s)


def _random_lowstate(rng):
    from unitree_hg.msg import LowState

    from unitree_lowlevel.lowlevel import fill_lowstate

    q, dq, tau = rng.normal(0, 1, (3, 29))
    quat, (gyro, acc, rpy) = rng.normal(0, 1, 4), rng.normal(0, 1, (3, 3))
    m = LowState()
    fill_lowstate(m, int(rng.integers(0, 2**31)), q, dq, tau, quat, gyro, acc, rpy=rpy, epoch=int(rng.integers(0, 99)),
                  mode_machine=int(rng.integers(1, 6)))
    return m, (q, dq, tau, quat, gyro, acc, rpy)


def test_the_cdr_codec_is_rclpys_serialization_and_the_robots_crc():
    """Bytes in, bytes out: the codec writes what rclpy serializes (every data byte; CDR's padding bytes are
    unspecified and rclpy leaves whatever its buffer held there), reads what rclpy serialized, and its CRC is the
    struct packing's; a flipped data bit is caught."""
    from rclpy.serialization import serialize_message

    from unitree_lowlevel.cdr import LowCmdCodec, LowStateCodec
    from unitree_lowlevel.lowlevel import MotorCommand, read_lowcmd, read_lowstate

    rng = np.random.default_rng(7)
    S, Cm = LowStateCodec(), LowCmdCodec()

    def same_data(codec, a: bytes, b: bytes) -> bool:
        idx = 4 + codec.layout.byte_map()[1]
        return len(a) == len(b) and a[:4] == b[:4] and np.array_equal(np.frombuffer(a, np.uint8)[idx],
                                                                      np.frombuffer(b, np.uint8)[idx])
    assert (S.layout.c_size, Cm.layout.c_size) == (C.LOWSTATE_SIZE, C.LOWCMD_SIZE)
    for _ in range(5):
        m, (q, dq, tau, quat, gyro, acc, rpy) = _random_lowstate(rng)
        wire = bytes(serialize_message(m))
        assert same_data(S, S.encode(m.tick, q, dq, tau, quat, gyro, acc, rpy=rpy, epoch=m.reserve[0],
                                     mode_machine=m.mode_machine), wire)
        view, ok = S.decode(wire)
        want = read_lowstate(m)
        assert ok and view.tick == want.tick and view.epoch == want.epoch
        f32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731 (what the wire carries)
        for k in ("q", "dq", "tau_est", "quat_wxyz", "gyro", "acc"):
            assert np.array_equal(getattr(view, k), f32(getattr(want, k))), k
        bad = bytearray(wire)
        bad[4 + int(rng.choice(S.layout.byte_map()[1]))] ^= 0x10
        assert not S.decode(bytes(bad))[1]

        cmd = MotorCommand(*rng.normal(0, 1, (5, 29)), enable=bool(rng.integers(0, 2)))
        from unitree_hg.msg import LowCmd

        from unitree_lowlevel.lowlevel import fill_lowcmd

        mc = LowCmd()
        fill_lowcmd(mc, cmd, 3)
        wire = bytes(serialize_message(mc))
        assert same_data(Cm, Cm.encode(cmd, 3), wire)
        got, ok = Cm.decode(wire)
        ref = read_lowcmd(mc)
        assert ok and got.enable == ref.enable
        for k in ("q", "dq", "tau", "kp", "kd"):
            assert np.array_equal(getattr(got, k), f32(getattr(ref, k))), k
        assert C.lowcmd_crc(mc) == mc.crc  # the codec's CRC is the packing's
    with pytest.raises(ValueError, match="bytes"):
        S.decode(wire[:100])
