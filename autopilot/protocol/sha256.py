"""Compiled SHA-256 (FIPS 180-4) of ``prefix || buf[start:stop]``, and the keyed SHA-256 that
MAVLink 2 signing's compiled fast path calls (OpenSSL's when it can, this one otherwise).

A MAVLink 2 signature is the first 6 bytes of SHA-256(secret_key + frame + link id +
timestamp) (https://mavlink.io/en/guide/message_signing.html). ``hashlib`` computes that in
about a microsecond, but a Python call per frame and the bytes around it cost several times
that, per frame and at both ends of every lockstep step; so the hash runs inside the one
compiled call that signs or verifies a whole datagram (:mod:`autopilot.protocol.framesign`),
through :data:`keyed_sha256` (see the section at the end). ``hashlib.sha256`` is the
reference: ``tests/test_signing_links.py`` compares :func:`sha256_into` and both keyed
backends with it on inputs of every length across the padding boundaries.

Words are uint32 (sums wrap modulo 2^32 where they are stored or converted). Sections cited:
FIPS 180-4 (2015) 4.1.2 (functions), 4.2.2 (constants K), 5.1.1 (padding), 5.3.3 (initial
hash value), 6.2.2 (the computation).

Imports: numba, numpy; ctypes and llvmlite (libcrypto) in :func:`select_keyed_sha256`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numba as nb
import numpy as np

__all__ = ["DIGEST_LEN", "KEYED_SIG", "KeyedSha256", "keyed_sha256", "select_keyed_sha256",
           "sha256_into"]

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


# === SHA-256(key || data) behind one linker symbol: OpenSSL's when it can, ours otherwise ===
#
# The signing kernels (``autopilot.protocol.framesign``) call ``f16_keyed_sha256`` through
# :data:`keyed_sha256`, a symbol resolved when the kernels are linked (so numba's cache
# holds them, and a call costs no more than a C call). :func:`select_keyed_sha256` binds it,
# once per process and before the kernels are first used, to a compiled function of the C
# signature :data:`KEYED_SIG` -- ``(keyed, data, n, digest, scratch)``: SHA-256 of the key
# and ``data[:n]`` into ``digest``:
#
# - ``openssl``: OpenSSL's SHA256_Update/SHA256_Final (libcrypto, the library ``hashlib``
#   uses; SHA-NI where the CPU has it) from a context that has hashed the key already
#   (``keyed``: that midstate, copied to ``scratch`` per call) -- 0.3 us for a 300-byte
#   frame where the code above takes 2 us;
# - ``numba``: :func:`sha256_into` (``keyed``: the 32-byte key), when libcrypto or its
#   symbols cannot be found or its result is not hashlib's.
#
# Both are checked against ``hashlib`` when selected and in tests/test_signing_links.py.

KEYED_SYMBOL = "f16_keyed_sha256"
"""The linker symbol of the keyed hash."""
KEYED_STATE_LEN = 256
"""Bytes of a keyed state and of a scratch buffer (OpenSSL's SHA256_CTX is 112)."""
_CTX_COPY = 128  # bytes of the midstate copied per call (>= sizeof(SHA256_CTX) = 112)
_KEY_LEN = 32
KEYED_SIG = nb.types.void(nb.types.CPointer(nb.types.uint8), nb.types.CPointer(nb.types.uint8),
                          nb.types.intp, nb.types.CPointer(nb.types.uint8),
                          nb.types.CPointer(nb.types.uint8))
"""C signature of the keyed hash: (keyed state, data, n, digest[32], scratch)."""
keyed_sha256 = nb.types.ExternalFunction(KEYED_SYMBOL, KEYED_SIG)
"""The keyed hash as the compiled kernels call it (bound by :func:`select_keyed_sha256`)."""


@dataclass(frozen=True)
class KeyedSha256:
    """The process's keyed SHA-256 (see above)."""

    backend: str
    """``openssl`` or ``numba``."""
    key_state: Callable[[bytes], np.ndarray]
    """The keyed state of a 32-byte key (uint8, :data:`KEYED_STATE_LEN` bytes)."""


def _libcrypto() -> Any | None:
    """libcrypto with the three SHA-256 functions, or None."""
    import ctypes
    import ctypes.util

    for name in (ctypes.util.find_library("crypto"), "libcrypto.so.3", "libcrypto.so"):
        if not name:
            continue
        try:
            lib = ctypes.CDLL(name)
            for fn in ("SHA256_Init", "SHA256_Update", "SHA256_Final"):
                getattr(lib, fn)
        except (OSError, AttributeError):
            continue
        return lib
    return None


def _openssl_backend(lib: Any) -> tuple[Any, Callable[[bytes], np.ndarray]]:
    """(the compiled keyed hash on OpenSSL, its keying function)."""
    import ctypes

    from llvmlite import binding as llvm

    for fn in ("SHA256_Update", "SHA256_Final"):
        llvm.add_symbol(f"f16_{fn}", ctypes.cast(getattr(lib, fn), ctypes.c_void_p).value)
    u8p = nb.types.CPointer(nb.types.uint8)
    update = nb.types.ExternalFunction("f16_SHA256_Update", nb.types.intc(u8p, u8p, nb.types.uintp))
    final = nb.types.ExternalFunction("f16_SHA256_Final", nb.types.intc(u8p, u8p))

    @nb.cfunc(KEYED_SIG, cache=True)
    def openssl_keyed(keyed, data, n, digest, scratch):  # pragma: no cover - compiled
        for i in range(_CTX_COPY):
            scratch[i] = keyed[i]
        update(scratch, data, n)
        final(digest, scratch)

    def key_state(key: bytes) -> np.ndarray:
        state = np.zeros(KEYED_STATE_LEN, dtype=np.uint8)
        p = state.ctypes.data_as(ctypes.c_void_p)
        lib.SHA256_Init(p)
        lib.SHA256_Update(p, key, ctypes.c_size_t(len(key)))
        return state

    return openssl_keyed, key_state


def _numba_backend() -> tuple[Any, Callable[[bytes], np.ndarray]]:
    @nb.cfunc(KEYED_SIG, cache=True)
    def numba_keyed(keyed, data, n, digest, scratch):  # pragma: no cover - compiled
        sha256_into(nb.carray(keyed, _KEY_LEN), nb.carray(data, n), 0, n,
                    nb.carray(digest, DIGEST_LEN))

    def key_state(key: bytes) -> np.ndarray:
        state = np.zeros(KEYED_STATE_LEN, dtype=np.uint8)
        state[:_KEY_LEN] = np.frombuffer(key, dtype=np.uint8)
        return state

    return numba_keyed, key_state


def _agrees_with_hashlib(fn: Any, key_state: Callable[[bytes], np.ndarray]) -> bool:
    import ctypes
    import hashlib

    key = hashlib.sha256(b"f16 keyed sha256 check").digest()
    state, scratch = key_state(key), np.zeros(KEYED_STATE_LEN, dtype=np.uint8)
    digest = np.zeros(DIGEST_LEN, dtype=np.uint8)
    ptr = ctypes.POINTER(ctypes.c_uint8)
    for n in (0, 1, 23, 24, 55, 56, 64, 119, 120, 300):
        data = np.arange(n, dtype=np.uint8) * np.uint8(7)
        fn.ctypes(state.ctypes.data_as(ptr), data.ctypes.data_as(ptr), n,
                  digest.ctypes.data_as(ptr), scratch.ctypes.data_as(ptr))
        if digest.tobytes() != hashlib.sha256(key + data.tobytes()).digest():
            return False
    return True


@lru_cache(maxsize=1)
def select_keyed_sha256() -> KeyedSha256:
    """Bind :data:`keyed_sha256` for this process, once (kernels linked against it keep the
    function they resolved): OpenSSL's when libcrypto is there and agrees with hashlib."""
    from llvmlite import binding as llvm

    lib = _libcrypto()
    backend = "numba"
    fn, key_state = None, None
    if lib is not None:
        fn, key_state = _openssl_backend(lib)
        if _agrees_with_hashlib(fn, key_state):
            backend = "openssl"
    if backend == "numba":
        fn, key_state = _numba_backend()
    assert fn is not None and key_state is not None
    llvm.add_symbol(KEYED_SYMBOL, fn.address)
    return KeyedSha256(backend, key_state)
