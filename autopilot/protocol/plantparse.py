"""Compiled parser of the well-formed plant datagram (the autopilot's hot path).

The plant sends, every control step, one datagram of exactly four MAVLink 2 frames
(HIL_SENSOR, ODOMETRY, AOA_SSA, ACTUATOR_OUTPUT_STATUS; ``sitl.link``). ``parse_plant``
checks that shape, every CRC, the sender and the common ``time_usec`` in one compiled call
and returns the float32 payload values as float64 (exact). Signed frames (MAVLink 2
signing) are read the same way, their 13-byte signature blocks skipped: the signatures are
checked before, by ``autopilot.protocol.framesign.FrameSigner.verify``, when the link is
keyed. Anything else -- garbage, a truncated frame, other messages, another order -- returns
``ok = False`` and the
caller takes the general, counting path (``autopilot.protocol.wire.Deframer``), so this
changes speed only, never what is delivered (a test feeds both paths the same datagrams).
"""

from __future__ import annotations

import numpy as np

from autopilot.protocol import jit as nb  # numba.njit, made on first use

# Layout of ``values``: HIL_SENSOR's 13 floats, ODOMETRY's first 13 floats (x, y, z, q[4],
# vx, vy, vz, rates), AOA_SSA's 2, ACTUATOR_OUTPUT_STATUS actuator[0..10] (10: the plant
# session id, ``protocol.ACT_SESSION_ID``).
SENSOR0, ODOMETRY0, AOA0, ACT0, N_VALUES = 0, 13, 26, 28, 39
_MSGIDS = np.array([107, 331, 11020, 375], dtype=np.int64)
_SIZES = np.array([65, 233, 16, 140], dtype=np.int64)
_EXTRAS = np.array([108, 91, 205, 251], dtype=np.int64)
_FLOAT_AT = np.array([8, 8, 8, 12], dtype=np.int64)  # first float of each payload
_N_FLOATS = np.array([13, 13, 2, 11], dtype=np.int64)


@nb.njit(cache=True)
def _crc(buf, start, end, extra):
    crc = 0xFFFF
    for i in range(start, end + 1):
        b = buf[i] if i < end else extra
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@nb.njit(cache=True)
def parse_plant(buf, sysid, compid):
    """(ok, time_usec, active, values) of a well-formed plant datagram ``buf`` (uint8).

    ``sysid``/``compid`` < 0 accept any sender.
    """
    values = np.zeros(N_VALUES)
    pay = np.zeros(240, dtype=np.uint8)
    f32 = np.zeros(1, dtype=np.float32)
    f32b = f32.view(np.uint8)
    n = buf.size
    pos = 0
    t0 = -1
    active = 0
    out_at = (SENSOR0, ODOMETRY0, AOA0, ACT0)
    for m in range(4):
        if pos + 12 > n or buf[pos] != 0xFD or buf[pos + 2] > 1:
            return False, 0, 0, values
        plen = buf[pos + 1]
        sig = 13 if buf[pos + 2] else 0  # signed: the signature is checked by the caller
        msgid = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
        if msgid != _MSGIDS[m] or plen > _SIZES[m] or pos + 12 + plen + sig > n:
            return False, 0, 0, values
        if (sysid >= 0 and buf[pos + 5] != sysid) or (compid >= 0 and buf[pos + 6] != compid):
            return False, 0, 0, values
        crc_at = pos + 10 + plen
        if _crc(buf, pos + 1, crc_at, _EXTRAS[m]) != (buf[crc_at] | (buf[crc_at + 1] << 8)):
            return False, 0, 0, values
        for k in range(_SIZES[m]):
            pay[k] = buf[pos + 10 + k] if k < plen else 0  # MAVLink 2 zero-truncation
        if pay[7] >= 0x80:
            return False, 0, 0, values  # time_usec >= 2**63: leave it to the general path
        t = 0
        for k in range(8):
            t |= np.int64(pay[k]) << (8 * k)
        if m == 0:
            t0 = t
        elif t != t0:
            return False, 0, 0, values
        if m == 3:
            active = pay[8] | (pay[9] << 8) | (pay[10] << 16) | (np.int64(pay[11]) << 24)
        at = _FLOAT_AT[m]
        for j in range(_N_FLOATS[m]):
            for k in range(4):
                f32b[k] = pay[at + 4 * j + k]
            values[out_at[m] + j] = f32[0]
        pos = crc_at + 2 + sig
    if pos != n:
        return False, 0, 0, values
    return True, t0, active, values
