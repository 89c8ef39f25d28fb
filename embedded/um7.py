"""The CH Robotics UM7's binary packet, as the sketch's parser reads it.

    's' 'n' 'p'  PT  ADDR  DATA[4 n]  CHK_H CHK_L        checksum: the 16-bit sum of every byte before it

The Euler batch starts at DREG_EULER_PHI_THETA (0x70) and carries 5 registers: phi, theta
(int16 x 0.0109863 deg), psi and a reserved half, phi_dot, theta_dot (int16 / 16 deg/s), psi_dot and
a reserved half, and the time stamp (float32 [s]), big-endian (UM7 datasheet, rev. 1.8).
"""

from __future__ import annotations

import math
import struct

import numpy as np

ANGLE_DEG_PER_COUNT = 0.0109863  # [deg] (UM7 datasheet; rig-data README)
RATE_DEG_S_PER_COUNT = 1.0 / 16.0  # [deg/s]
EULER_ADDR = 0x70
EULER_REGISTERS = 5
PT_HAS_DATA, PT_IS_BATCH = 0x80, 0x40
BAUD = 115_200  # the sketch's Serial1.begin [bit/s]
BITS_PER_BYTE = 10  # 8N1: start, 8 data, stop


def packet_bytes(n_registers: int = EULER_REGISTERS) -> int:
    """Length of a batch packet [B]."""
    return 5 + 4 * n_registers + 2


def _count(value: float, per_count: float) -> int:
    c = round(value / per_count)
    return max(-32768, min(32767, c))


def euler_packet(y: np.ndarray, t_s: float) -> bytes:
    """The Euler batch of a measurement y = (phi, theta, psi, phi_dot, theta_dot, psi_dot) [rad, rad/s]
    at time t_s [s], quantised as the UM7 does."""
    deg = [math.degrees(float(v)) for v in y]
    ang = [_count(v, ANGLE_DEG_PER_COUNT) for v in deg[:3]]
    rate = [_count(v, RATE_DEG_S_PER_COUNT) for v in deg[3:]]
    data = struct.pack(">hhhhhhhhf", ang[0], ang[1], ang[2], 0, rate[0], rate[1], rate[2], 0, t_s)
    head = b"snp" + bytes((PT_HAS_DATA | PT_IS_BATCH | (EULER_REGISTERS << 2), EULER_ADDR))
    body = head + data
    return body + struct.pack(">H", sum(body) & 0xFFFF)


def corrupted(packet: bytes, index: int = 6) -> bytes:
    """The packet with one data byte damaged (its checksum then fails)."""
    b = bytearray(packet)
    b[index] ^= 0x5A
    return bytes(b)


def checksum_ok(packet: bytes) -> bool:
    """Whether the packet's last two bytes are the sum of the others."""
    return len(packet) >= 7 and (sum(packet[:-2]) & 0xFFFF) == struct.unpack(">H", packet[-2:])[0]
