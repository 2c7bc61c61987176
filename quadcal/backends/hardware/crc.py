"""Unitree's `crc32_core` checksum (CRC-32/MPEG-2 over 32-bit words fed most-significant bit first).

Parameters: init 0xFFFFFFFF, polynomial 0x04C11DB7, no reflection, no final XOR. A non-reflected CRC equals
the reflected one (zlib's CRC-32, polynomial 0xEDB88320 = bit-reversed 0x04C11DB7) run over bit-reversed
bytes, with the register bit-reversed at the end. That lets zlib's C loop do the work: a few µs per packet.
"""

from __future__ import annotations

import zlib

import numpy as np

from quadcal.errors import InputError

_BIT_REVERSED_BYTE = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))
_ZLIB_FINAL_XOR = 0xFFFFFFFF


def _bitrev32(x: int) -> int:
    """Reverse the 32 bits of x."""
    return int.from_bytes(x.to_bytes(4, "little").translate(_BIT_REVERSED_BYTE), "big")


def crc32_mpeg2(data: bytes) -> int:
    """CRC-32/MPEG-2 of a byte stream, each byte fed most-significant bit first."""
    # zlib.crc32(·, 0) starts from 0xFFFFFFFF (bit-reversal invariant) and XORs 0xFFFFFFFF at the end.
    reflected = zlib.crc32(data.translate(_BIT_REVERSED_BYTE), 0) ^ _ZLIB_FINAL_XOR
    return _bitrev32(reflected)


def crc32_core(words: np.ndarray | bytes) -> int:
    """Unitree `crc32_core` over 32-bit words: a uint32 array, or bytes holding little-endian words."""
    if isinstance(words, np.ndarray):
        if words.dtype.kind != "u" or words.dtype.itemsize != 4:
            raise InputError(f"crc32_core needs uint32 words, got dtype {words.dtype}")
        big_endian = words.astype(">u4", copy=False).tobytes()
    else:
        if len(words) % 4:
            raise InputError(f"crc32_core needs whole 32-bit words, got {len(words)} bytes")
        big_endian = np.frombuffer(words, dtype="<u4").astype(">u4").tobytes()
    return crc32_mpeg2(big_endian)
