"""
Byte-stream fault injection shared by the device emulators' owners.

A loose connector or electrical noise shows up on a serial line as flipped bytes; this
module models it on a byte string, seedably, without any I/O.
"""

from __future__ import annotations

import math
import random
from typing import Optional


class ByteCorrupter:
    """
    Flip each byte of a stream with a given probability (XOR with a random non-zero value).

    Parameters
    ----------
    rate
        Probability per byte in [0, 1].
    seed
        Seed of the generator (None for a random one).

    """

    def __init__(self, rate: float = 0.0, seed: Optional[int] = 0) -> None:
        self.rate = rate
        self._rng = random.Random(seed)
        self.corrupted = 0

    @property
    def rate(self) -> float:
        """Return the per-byte corruption probability."""
        return self._rate

    @rate.setter
    def rate(self, value: float) -> None:
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise ValueError(f'corrupt rate must be in [0, 1], got {value!r}')
        self._rate = float(value)

    def apply(self, data: bytes) -> bytes:
        """Return ``data`` with bytes corrupted at the configured rate."""
        if self._rate <= 0.0 or not data:
            return data
        out = bytearray(data)
        rng = self._rng
        # Geometric gaps between corrupted bytes: one random draw per fault, not per byte.
        if self._rate >= 1.0:
            positions = range(len(out))
        else:
            positions = []
            log_q = math.log1p(-self._rate)
            i = int(math.log(1.0 - rng.random()) / log_q)
            while i < len(out):
                positions.append(i)
                i += 1 + int(math.log(1.0 - rng.random()) / log_q)
        for i in positions:
            out[i] ^= rng.randint(1, 255)
            self.corrupted += 1
        return bytes(out)
