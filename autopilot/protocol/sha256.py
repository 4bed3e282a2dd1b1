"""Compiled SHA-256 (FIPS 180-4) of ``prefix || buf[start:stop]``: MAVLink 2 signing's hash in
the plant link's compiled fast path.

A MAVLink 2 signature is the first 6 bytes of SHA-256(secret_key + frame + link id +
timestamp) (https://mavlink.io/en/guide/message_signing.html). ``hashlib`` computes that in
about a microsecond, but a Python call per frame and the bytes around it cost several times
that, per frame and at both ends of every lockstep step; here the hash runs inside the one
compiled call that signs or verifies a whole datagram (:mod:`autopilot.protocol.framesign`).
``hashlib.sha256`` is the reference: ``tests/test_framesign_kernel.py`` compares the two on
random inputs of every length across the padding boundaries.

Words are uint32 (sums wrap modulo 2^32 where they are stored or converted). Sections cited:
FIPS 180-4 (2015) 4.1.2 (functions), 4.2.2 (constants K), 5.1.1 (padding), 5.3.3 (initial
hash value), 6.2.2 (the computation).

Imports: numba, numpy.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["DIGEST_LEN", "sha256_into"]

DIGEST_LEN = 32
"""SHA-256 digest length [bytes]."""

# FIPS 180-4 4.2.2: the first 32 bits of the fractional parts of the cube roots of the first
# 64 primes.
_K = np.array([
    0x428A2F98, 0x71374491, 0xB5C0FBCF, 0xE9B5DBA5, 0x3956C25B, 0x59F111F1, 0x923F82A4,
    0xAB1C5ED5, 0xD807AA98, 0x12835B01, 0x243185BE, 0x550C7DC3, 0x72BE5D74, 0x80DEB1FE,
    0x9BDC06A7, 0xC19BF174, 0xE49B69C1, 0xEFBE4786, 0x0FC19DC6, 0x240CA1CC, 0x2DE92C6F,
    0x4A7484AA, 0x5CB0A9DC, 0x76F988DA, 0x983E5152, 0xA831C66D, 0xB00327C8, 0xBF597FC7,
    0xC6E00BF3, 0xD5A79147, 0x06CA6351, 0x14292967, 0x27B70A85, 0x2E1B2138, 0x4D2C6DFC,
    0x53380D13, 0x650A7354, 0x766A0ABB, 0x81C2C92E, 0x92722C85, 0xA2BFE8A1, 0xA81A664B,
    0xC24B8B70, 0xC76C51A3, 0xD192E819, 0xD6990624, 0xF40E3585, 0x106AA070, 0x19A4C116,
    0x1E376C08, 0x2748774C, 0x34B0BCB5, 0x391C0CB3, 0x4ED8AA4A, 0x5B9CCA4F, 0x682E6FF3,
    0x748F82EE, 0x78A5636F, 0x84C87814, 0x8CC70208, 0x90BEFFFA, 0xA4506CEB, 0xBEF9A3F7,
    0xC67178F2], dtype=np.uint32)
# FIPS 180-4 5.3.3: the first 32 bits of the fractional parts of the square roots of the
# first 8 primes.
_H0 = np.array([0x6A09E667, 0xBB67AE85, 0x3C6EF372, 0xA54FF53A, 0x510E527F, 0x9B05688C,
                0x1F83D9AB, 0x5BE0CD19], dtype=np.uint32)


@nb.njit(cache=True, inline="always")
def _rotr(x, n):
    """ROTR^n(x) of a 32-bit word (FIPS 180-4 3.2)."""
    return (x >> np.uint32(n)) | (x << np.uint32(32 - n))


@nb.njit(cache=True)
def _compress(h, msg, at, w):
    """The 64-byte block ``msg[at:at + 64]`` (uint8) into the hash value ``h`` (8 uint32
    words, in place); ``w``: the 64-word message schedule (uint32 scratch). FIPS 180-4 6.2.2
    steps 1-4; every sum is taken modulo 2^32 by the uint32 it is stored in."""
    for t in range(16):
        i = at + 4 * t
        w[t] = ((np.uint32(msg[i]) << np.uint32(24)) | (np.uint32(msg[i + 1]) << np.uint32(16))
                | (np.uint32(msg[i + 2]) << np.uint32(8)) | np.uint32(msg[i + 3]))
    for t in range(16, 64):
        x = w[t - 15]
        y = w[t - 2]
        s0 = _rotr(x, 7) ^ _rotr(x, 18) ^ (x >> np.uint32(3))  # sigma0 (4.6)
        s1 = _rotr(y, 17) ^ _rotr(y, 19) ^ (y >> np.uint32(10))  # sigma1 (4.7)
        w[t] = w[t - 16] + s0 + w[t - 7] + s1
    a, b, c, d, e, f, g, hh = h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7]
    for t in range(64):
        big_s1 = _rotr(e, 6) ^ _rotr(e, 11) ^ _rotr(e, 25)  # Sigma1 (4.5)
        ch = (e & f) ^ (~e & g)  # Ch (4.2)
        t1 = np.uint32(hh + big_s1 + ch + _K[t] + w[t])
        big_s0 = _rotr(a, 2) ^ _rotr(a, 13) ^ _rotr(a, 22)  # Sigma0 (4.4)
        maj = (a & b) ^ (a & c) ^ (b & c)  # Maj (4.3)
        t2 = np.uint32(big_s0 + maj)
        hh = g
        g = f
        f = e
        e = np.uint32(d + t1)
        d = c
        c = b
        b = a
        a = np.uint32(t1 + t2)
    h[0] += a
    h[1] += b
    h[2] += c
    h[3] += d
    h[4] += e
    h[5] += f
    h[6] += g
    h[7] += hh


@nb.njit(cache=True)
def sha256_into(prefix, buf, start, stop, digest):
    """SHA-256 of ``prefix || buf[start:stop]`` (uint8 arrays or ``bytes``) written to
    ``digest`` (uint8, 32 bytes). The message is padded as FIPS 180-4 5.1.1 says: a 1 bit,
    zeros, and the message length in bits as a 64-bit big-endian integer, to a multiple of
    512 bits."""
    n_prefix = prefix.size
    length = n_prefix + (stop - start)
    padded = ((length + 8) // 64 + 1) * 64
    msg = np.zeros(padded, dtype=np.uint8)
    for j in range(n_prefix):
        msg[j] = prefix[j]
    for j in range(n_prefix, length):  # loops, not slices: ``buf`` may be ``bytes``
        msg[j] = buf[start + j - n_prefix]
    msg[length] = 0x80
    bits = np.int64(length) * 8
    for k in range(8):
        msg[padded - 1 - k] = (bits >> (8 * k)) & 0xFF
    h = _H0.copy()
    w = np.empty(64, dtype=np.uint32)
    for at in range(0, padded, 64):
        _compress(h, msg, at, w)
    for i in range(8):
        v = h[i]
        digest[4 * i] = (v >> np.uint32(24)) & np.uint32(0xFF)
        digest[4 * i + 1] = (v >> np.uint32(16)) & np.uint32(0xFF)
        digest[4 * i + 2] = (v >> np.uint32(8)) & np.uint32(0xFF)
        digest[4 * i + 3] = v & np.uint32(0xFF)
