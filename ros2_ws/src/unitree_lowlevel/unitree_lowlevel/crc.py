"""Unitree hg LowCmd / LowState as the robot's C structs, and the CRC the robot checks (no rclpy).

The robot refuses a ``LowCmd`` whose ``crc`` is not the CRC-32 of the message's C-struct packing: polynomial
0x04C11DB7, initial value 0xFFFFFFFF, bits taken MSB first, no reflection, no final xor, over the first
``sizeof(struct) / 4 - 1`` little-endian 32-bit words (every word but the ``crc`` itself; 250 for LowCmd's 1004
bytes, 522 for LowState's 2092). Unitree's reference loop shifts first and xors the polynomial when the data bit
is set, which is the textbook MSB-first CRC fed each word's bits from bit 31 down, i.e. over each word's
big-endian bytes; here that CRC runs through zlib on bit-reversed bytes (see ``crc32_msb``), fast enough for a
500 Hz command and state stream in Python.

Packing follows the C layout with its padding: ``uint8`` fields followed by 32-bit ones are padded to 4 bytes;
the IMU block's trailing ``int16`` is padded to 4. Messages are read by attribute, so the generated
``unitree_hg`` classes and any object with the same fields work.
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

POLY = 0x04C11DB7
N_MOTORS = 35
_MOTOR_CMD = "B3x5fI"                  # mode, pad, q dq tau kp kd, reserve: 28 bytes
_MOTOR_STATE = "B3x4f2hf2II4I"         # mode, pad, q dq ddq tau_est, temperature[2], vol, sensor[2], motorstate, reserve[4]: 56
_IMU = "4f3f3f3fh2x"                   # quaternion, gyroscope, accelerometer, rpy, temperature, pad: 56
LOWCMD_FORMAT = "<BB2x" + _MOTOR_CMD * N_MOTORS + "4I" + "I"
LOWSTATE_FORMAT = "<2IBB2xI" + _IMU + _MOTOR_STATE * N_MOTORS + "40B" + "4I" + "I"
LOWCMD_SIZE = struct.calcsize(LOWCMD_FORMAT)      # 1004
LOWSTATE_SIZE = struct.calcsize(LOWSTATE_FORMAT)  # 2092


# bit-reversal of every byte value: the MSB-first CRC of some bytes is the bit-reversed reflected CRC (zlib's,
# with its final xor undone) of the bit-reversed bytes -- the same polynomial and initial value read the other
# way round -- so the whole CRC runs in C (13 us for a LowState instead of 350 us byte by byte in Python)
_REVERSED = np.array([int(f"{b:08b}"[::-1], 2) for b in range(256)], dtype=np.uint8)


def crc32_msb(data: bytes, crc: int = 0xFFFFFFFF) -> int:
    """MSB-first CRC-32 (poly 0x04C11DB7, no reflection, no final xor) of ``data``, starting from ``crc``."""
    reflected_init = int(f"{crc:032b}"[::-1], 2)
    r = _REVERSED[np.frombuffer(bytes(data), dtype=np.uint8)].tobytes()
    # zlib takes ~init and returns ~register: undo both to run the bare reflected register
    out = ~zlib.crc32(r, reflected_init ^ 0xFFFFFFFF) & 0xFFFFFFFF
    return int(f"{out:032b}"[::-1], 2)


def crc32_words(packed: bytes) -> int:
    """Unitree's CRC of a packed struct: every little-endian 32-bit word but the last (the crc field)."""
    if len(packed) % 4:
        raise ValueError(f"a packed struct is a whole number of 32-bit words, got {len(packed)} bytes")
    words = np.frombuffer(packed, dtype="<u4")[:-1]
    return crc32_msb(words.astype(">u4").tobytes())


def pack_lowcmd(msg) -> bytes:
    """The C-struct bytes of a LowCmd (its ``crc`` field as it stands)."""
    vals: list = [int(msg.mode_pr), int(msg.mode_machine)]
    if len(msg.motor_cmd) != N_MOTORS:
        raise ValueError(f"LowCmd has {len(msg.motor_cmd)} motor commands, expected {N_MOTORS}")
    for m in msg.motor_cmd:
        vals += [int(m.mode), float(m.q), float(m.dq), float(m.tau), float(m.kp), float(m.kd), int(m.reserve)]
    vals += [int(v) for v in msg.reserve] + [int(msg.crc)]
    return struct.pack(LOWCMD_FORMAT, *vals)


def pack_lowstate(msg) -> bytes:
    """The C-struct bytes of a LowState (its ``crc`` field as it stands)."""
    i = msg.imu_state
    vals: list = [*map(int, msg.version), int(msg.mode_pr), int(msg.mode_machine), int(msg.tick),
                  *map(float, i.quaternion), *map(float, i.gyroscope), *map(float, i.accelerometer), *map(float, i.rpy),
                  int(i.temperature)]
    if len(msg.motor_state) != N_MOTORS:
        raise ValueError(f"LowState has {len(msg.motor_state)} motor states, expected {N_MOTORS}")
    for m in msg.motor_state:
        vals += [int(m.mode), float(m.q), float(m.dq), float(m.ddq), float(m.tau_est), *map(int, m.temperature),
                 float(m.vol), *map(int, m.sensor), int(m.motorstate), *map(int, m.reserve)]
    vals += [*map(int, msg.wireless_remote), *map(int, msg.reserve), int(msg.crc)]
    return struct.pack(LOWSTATE_FORMAT, *vals)


def lowcmd_crc(msg) -> int:
    return crc32_words(pack_lowcmd(msg))


def lowstate_crc(msg) -> int:
    return crc32_words(pack_lowstate(msg))


def sign_lowcmd(msg):
    """Set ``msg.crc`` to the CRC the robot expects; returns the message."""
    msg.crc = lowcmd_crc(msg)
    return msg


def lowstate_crc_ok(msg) -> bool:
    """Whether an incoming LowState carries the CRC of its contents (a corrupted one is refused)."""
    return int(msg.crc) == lowstate_crc(msg)
