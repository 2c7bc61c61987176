"""crc32_core against an independent bitwise reference and hand-derived vectors."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadcal.backends.hardware.crc import crc32_core, crc32_mpeg2
from quadcal.errors import InputError

POLY = 0x04C11DB7


def reference_crc32_core(words: list[int]) -> int:
    """Unitree's loop, one bit at a time: shift, fold the polynomial in on a carry, then once more per data bit."""
    crc = 0xFFFFFFFF
    for word in words:
        for bit in range(31, -1, -1):
            carry = crc & 0x80000000
            crc = (crc << 1) & 0xFFFFFFFF
            if carry:
                crc ^= POLY
            if (word >> bit) & 1:
                crc ^= POLY
    return crc


def reference_mpeg2(data: bytes) -> int:
    """Textbook MSB-first CRC over bytes."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte << 24
        for _ in range(8):
            crc = ((crc << 1) ^ POLY if crc & 0x80000000 else crc << 1) & 0xFFFFFFFF
    return crc


def test_mpeg2_catalogue_check_value():
    assert crc32_mpeg2(b"123456789") == 0x0376E6E7
    assert reference_mpeg2(b"123456789") == 0x0376E6E7


def test_hand_derived_vectors():
    assert crc32_core(b"") == 0xFFFFFFFF  # nothing processed: the initial value
    assert crc32_core(np.array([0xFFFFFFFF], dtype=np.uint32)) == 0  # data cancels the register bit by bit
    assert crc32_core(np.array([0xFFFFFFFE], dtype=np.uint32)) == POLY  # leaves x^0, shifted out once: the poly


@given(st.lists(st.integers(0, 0xFFFFFFFF), max_size=40))
def test_matches_bitwise_reference(words):
    arr = np.array(words, dtype=np.uint32)
    want = reference_crc32_core(words)
    assert crc32_core(arr) == want
    assert crc32_core(arr.astype("<u4").tobytes()) == want
    assert crc32_core(arr.astype(">u4").astype(np.uint32)) == want  # native uint32 whatever the source order
    assert crc32_mpeg2(arr.astype(">u4").tobytes()) == want


@given(st.binary(max_size=64))
def test_bytewise_engine_matches_textbook(data):
    assert crc32_mpeg2(data) == reference_mpeg2(data)


def test_full_packet_span():
    rng = np.random.default_rng(1)
    words = rng.integers(0, 2**32, 221, dtype=np.uint64).astype(np.uint32)
    assert crc32_core(words) == reference_crc32_core([int(w) for w in words])


def test_rejects_partial_words_and_wrong_dtype():
    with pytest.raises(InputError):
        crc32_core(b"\x00" * 5)
    with pytest.raises(InputError):
        crc32_core(np.zeros(3, dtype=np.int64))
