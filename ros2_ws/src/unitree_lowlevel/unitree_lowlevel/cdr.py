"""``LowState`` / ``LowCmd`` straight from and to their serialized bytes (CDR, as DDS carries them), with the CRC.

The message classes rclpy generates cost ~440 us to deserialize a ``LowState`` (35 nested motor states become
Python objects) and ~200 us to pack it for the CRC field by field: at the G1's 500 Hz that alone is a fifth of a
core. The bytes of both layouts are fixed, so a subscription with ``raw=True`` and a publisher given ``bytes`` skip
the objects entirely: the CDR stream and the C struct the CRC is computed over hold the same primitives at
different offsets (CDR aligns each primitive to its size from the stream's origin; C aligns nested structs and pads
them), and one precomputed byte map turns one into the other. Decoding a ``LowState`` and checking its CRC takes
~30 us here, encoding a signed ``LowCmd`` ~25 us (``benchmarks/bench_hw_bridge.py`` has the link figures).

The layouts are derived from the message definitions below (the same fields, in order, as
``ros2_ws/src/unitree_hg/msg``), and the tests check both against rclpy's own serialization and against
``unitree_lowlevel.crc``'s struct packing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unitree_lowlevel.crc import N_MOTORS, crc32_words
from unitree_lowlevel.lowlevel import MODE_ENABLE, SLOTS, LowStateView, MotorCommand

CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation header of little-endian plain CDR

IMU_STATE = [("quaternion", "<f4", 4), ("gyroscope", "<f4", 3), ("accelerometer", "<f4", 3), ("rpy", "<f4", 3),
             ("temperature", "<i2", 1)]
MOTOR_STATE = [("mode", "u1", 1), ("q", "<f4", 1), ("dq", "<f4", 1), ("ddq", "<f4", 1), ("tau_est", "<f4", 1),
               ("temperature", "<i2", 2), ("vol", "<f4", 1), ("sensor", "<u4", 2), ("motorstate", "<u4", 1),
               ("reserve", "<u4", 4)]
LOW_STATE = [("version", "<u4", 2), ("mode_pr", "u1", 1), ("mode_machine", "u1", 1), ("tick", "<u4", 1),
             ("imu_state", IMU_STATE, 1), ("motor_state", MOTOR_STATE, N_MOTORS), ("wireless_remote", "u1", 40),
             ("reserve", "<u4", 4), ("crc", "<u4", 1)]
MOTOR_CMD = [("mode", "u1", 1), ("q", "<f4", 1), ("dq", "<f4", 1), ("tau", "<f4", 1), ("kp", "<f4", 1),
             ("kd", "<f4", 1), ("reserve", "<u4", 1)]
LOW_CMD = [("mode_pr", "u1", 1), ("mode_machine", "u1", 1), ("motor_cmd", MOTOR_CMD, N_MOTORS),
           ("reserve", "<u4", 4), ("crc", "<u4", 1)]


def _align(x: int, a: int) -> int:
    return (x + a - 1) // a * a


def _struct_align(fields) -> int:
    return max(_struct_align(t) if isinstance(t, list) else np.dtype(t).itemsize for _, t, _ in fields)


@dataclass(frozen=True)
class Layout:
    """Byte offsets of every primitive in the C struct and in the CDR payload (after the 4-byte header)."""

    c_size: int
    cdr_size: int
    fields: dict[str, tuple[str, np.ndarray, np.ndarray]]  # path -> (dtype, C offsets (n,), CDR offsets (n,))

    @staticmethod
    def of(fields) -> "Layout":
        out: dict[str, list] = {}

        def walk(fs, prefix, c_base, cdr):
            c = 0
            for name, t, n in fs:
                path = f"{prefix}{name}"
                if isinstance(t, list):
                    a = _struct_align(t)
                    c = _align(c, a)
                    for _ in range(n):
                        size, cdr = walk(t, path + ".", c_base + c, cdr)
                        c += _align(size, a)
                else:
                    k = np.dtype(t).itemsize
                    c = _align(c, k)
                    entry = out.setdefault(path, [t, [], []])
                    for _ in range(n):
                        cdr = _align(cdr, k)
                        entry[1].append(c_base + c)
                        entry[2].append(cdr)
                        c += k
                        cdr += k
            return c, cdr

        c_size, cdr_size = walk(fields, "", 0, 0)
        c_size = _align(c_size, _struct_align(fields))
        return Layout(c_size, cdr_size, {p: (t, np.array(c), np.array(d)) for p, (t, c, d) in out.items()})

    def byte_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(C byte index, CDR byte index) of every data byte (padding excluded)."""
        cs, ds = [], []
        for t, c, d in self.fields.values():
            k = np.dtype(t).itemsize
            cs.append((c[:, None] + np.arange(k)).ravel())
            ds.append((d[:, None] + np.arange(k)).ravel())
        return np.concatenate(cs), np.concatenate(ds)


class _Codec:
    def __init__(self, fields):
        self.layout = Layout.of(fields)
        self._c_idx, self._cdr_idx = self.layout.byte_map()
        self._gather: dict[str, tuple[np.dtype, np.ndarray]] = {}
        for path, (t, _, d) in self.layout.fields.items():
            k = np.dtype(t).itemsize
            self._gather[path] = (np.dtype(t), (d[:, None] + np.arange(k)).ravel())
        crc_t, crc_c, crc_d = self.layout.fields["crc"]
        self._crc_cdr = int(crc_d[0])

    def get(self, payload: np.ndarray, path: str) -> np.ndarray:
        dt, idx = self._gather[path]
        return payload[idx].view(dt)

    def put(self, payload: np.ndarray, path: str, values, select: np.ndarray | None = None) -> None:
        dt, idx = self._gather[path]
        k = dt.itemsize
        if select is not None:
            idx = idx.reshape(-1, k)[select].ravel()
        payload[idx] = np.asarray(values, dtype=dt).reshape(-1).view(np.uint8)

    def crc(self, payload: np.ndarray) -> int:
        """The CRC the robot computes: over the C struct the payload's primitives make."""
        c = np.zeros(self.layout.c_size, dtype=np.uint8)
        c[self._c_idx] = payload[self._cdr_idx]
        return crc32_words(c.tobytes())

    def payload_of(self, buf: bytes) -> np.ndarray:
        if len(buf) < 4 + self.layout.cdr_size:
            raise ValueError(f"serialized message of {len(buf)} bytes, expected {4 + self.layout.cdr_size}")
        if bytes(buf[:4]) != CDR_LE:
            raise ValueError(f"unsupported CDR encapsulation {bytes(buf[:4]).hex()} (little-endian plain CDR only)")
        return np.frombuffer(buf, dtype=np.uint8, count=self.layout.cdr_size, offset=4)

    def signed(self, payload: np.ndarray) -> bytes:
        payload[self._crc_cdr:self._crc_cdr + 4] = np.array([self.crc(payload)], dtype="<u4").view(np.uint8)
        return CDR_LE + payload.tobytes()


class LowStateCodec(_Codec):
    """Serialized ``LowState`` <-> ``LowStateView`` (robot table order)."""

    def __init__(self):
        super().__init__(LOW_STATE)
        self._template = np.zeros(self.layout.cdr_size, dtype=np.uint8)
        modes = np.zeros(N_MOTORS, dtype=np.uint8)
        modes[SLOTS] = MODE_ENABLE
        self.put(self._template, "motor_state.mode", modes)

    def decode(self, buf: bytes) -> tuple[LowStateView, bool]:
        """(the state, whether its CRC matches its contents)."""
        p = self.payload_of(buf)
        ok = int(self.get(p, "crc")[0]) == self.crc(p)
        f = lambda path: self.get(p, path).astype(np.float64)  # noqa: E731
        view = LowStateView(int(self.get(p, "tick")[0]), int(self.get(p, "reserve")[0]),
                            int(self.get(p, "mode_machine")[0]), f("motor_state.q")[SLOTS], f("motor_state.dq")[SLOTS],
                            f("motor_state.tau_est")[SLOTS], f("imu_state.quaternion"), f("imu_state.gyroscope"),
                            f("imu_state.accelerometer"))
        return view, ok

    def encode(self, tick: int, q, dq, tau_est, quat_wxyz, gyro, acc, rpy=(0.0, 0.0, 0.0), epoch: int = 0,
               mode_machine: int = 5) -> bytes:
        """A signed ``LowState`` as the robot sends it (``lowlevel.fill_lowstate``'s fields)."""
        p = self._template.copy()
        self.put(p, "tick", [int(tick) & 0xFFFFFFFF])
        self.put(p, "mode_machine", [int(mode_machine) & 0xFF])
        self.put(p, "reserve", [int(epoch) & 0xFFFFFFFF, 0, 0, 0])
        self.put(p, "imu_state.quaternion", quat_wxyz)
        self.put(p, "imu_state.gyroscope", gyro)
        self.put(p, "imu_state.accelerometer", acc)
        self.put(p, "imu_state.rpy", rpy)
        for path, v in (("motor_state.q", q), ("motor_state.dq", dq), ("motor_state.tau_est", tau_est)):
            self.put(p, path, v, select=SLOTS)
        return self.signed(p)


class LowCmdCodec(_Codec):
    """``MotorCommand`` (robot table order) <-> serialized, signed ``LowCmd``."""

    def __init__(self):
        super().__init__(LOW_CMD)

    def encode(self, cmd: MotorCommand, mode_machine: int) -> bytes:
        """``lowlevel.fill_lowcmd`` on bytes: unused slots mode 0 and zeros, ``mode_machine`` echoed, signed."""
        p = np.zeros(self.layout.cdr_size, dtype=np.uint8)
        self.put(p, "mode_machine", [int(mode_machine) & 0xFF])
        modes = np.zeros(N_MOTORS, dtype=np.uint8)
        modes[SLOTS] = MODE_ENABLE if cmd.enable else 0
        self.put(p, "motor_cmd.mode", modes)
        for path, v in (("motor_cmd.q", cmd.q), ("motor_cmd.dq", cmd.dq), ("motor_cmd.tau", cmd.tau),
                        ("motor_cmd.kp", cmd.kp), ("motor_cmd.kd", cmd.kd)):
            self.put(p, path, v, select=SLOTS)
        return self.signed(p)

    def decode(self, buf: bytes) -> tuple[MotorCommand, bool]:
        """(the command as ``lowlevel.read_lowcmd`` reads it, whether its CRC matches)."""
        p = self.payload_of(buf)
        ok = int(self.get(p, "crc")[0]) == self.crc(p)
        on = self.get(p, "motor_cmd.mode")[SLOTS] == MODE_ENABLE
        f = lambda path: self.get(p, path).astype(np.float64)[SLOTS]  # noqa: E731
        q, dq, tau, kp, kd = (f(f"motor_cmd.{k}") for k in ("q", "dq", "tau", "kp", "kd"))
        return MotorCommand(q, dq, np.where(on, tau, 0.0), np.where(on, kp, 0.0), np.where(on, kd, 0.0),
                            enable=bool(on.any())), ok
