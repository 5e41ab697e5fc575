"""Hypothesis strategies that damage a file's bytes: a truncation, bit flips or a span overwritten."""
from __future__ import annotations

from hypothesis import strategies as st


@st.composite
def damaged(draw, data: bytes) -> tuple[str, bytes]:
    """``(description, damaged bytes)`` of ``data`` (non-empty): cut at a random length, 1-16 random
    bits flipped, or a span of up to 64 bytes overwritten by random bytes or zeros."""
    size = len(data)
    kind = draw(st.sampled_from(["truncate", "flip", "overwrite"]))
    if kind == "truncate":
        cut = draw(st.integers(0, size - 1))
        return f"truncated to {cut} of {size} bytes", data[:cut]
    out = bytearray(data)
    if kind == "flip":
        flips = draw(st.lists(st.tuples(st.integers(0, size - 1), st.integers(0, 7)), min_size=1, max_size=16))
        for position, bit in flips:
            out[position] ^= 1 << bit
        return f"bits flipped (byte, bit): {flips}", bytes(out)
    start = draw(st.integers(0, size - 1))
    length = draw(st.integers(1, min(64, size - start)))
    patch = draw(st.one_of(st.just(bytes(length)), st.binary(min_size=length, max_size=length)))
    out[start:start + length] = patch
    return f"bytes {start}..{start + length} overwritten with {patch!r}", bytes(out)
