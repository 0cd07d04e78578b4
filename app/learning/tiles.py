"""Hashed tile coding with a deterministic hash.

Tile coding (Sutton & Barto 1998, sec. 8.3.2) covers the input space with
``n_tilings`` overlapping grids, each offset from the others; an input activates
exactly one tile per tiling. We follow the layout of Sutton's ``tiles3``:

* inputs are divided by the tile ``width`` and quantised at ``1 / n_tilings`` of
  a tile: ``q_i = floor(x_i / width * n_tilings)``;
* tiling ``t`` is displaced along dimension ``i`` by ``t * (1 + 2 i)`` quanta, so
  the offsets are spread asymmetrically over the tilings (never all along the
  diagonal);
* the tile coordinate is ``(q_i + t * (1 + 2 i)) // n_tilings``.

The coordinates ``(t, c_0, ..., c_{n-1})`` are hashed into ``memory_size``
slots. Python's ``hash()`` is not a stable contract across versions or runs, and
saved weights must stay valid, so the hash here is our own: a splitmix64-style
mix of the coordinates in unsigned 64-bit arithmetic (numpy wraps on overflow).

The paper's configuration: 4 inputs normalised to [0, 1], width 1 (coarse
tilings: each tiling has at most 2 tiles per dimension), 100 tilings, memory
2048. Hash collisions are left as they fall: two tilings may map to the same
slot. :class:`app.learning.features.FeatureVector` decides what that means
(one binary feature) so that every code path agrees.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TileCoder", "mix64"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def mix64(h: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser: a bijective, well-spread mix of uint64 values."""
    h = h ^ (h >> np.uint64(30))
    h = h * _M1
    h = h ^ (h >> np.uint64(27))
    h = h * _M2
    return h ^ (h >> np.uint64(31))


class TileCoder:
    """Map points of ``[0, 1]^n_dims`` to ``n_tilings`` hashed tile indices.

    Args:
        n_dims: number of input dimensions.
        n_tilings: number of tilings (= active tiles per input).
        memory_size: number of hash slots; indices lie in ``[0, memory_size)``.
        width: tile width in input units (1.0 = the paper's coarse tilings).
        seed: salt of the hash; different seeds give independent codings.
    """

    def __init__(
        self,
        n_dims: int,
        n_tilings: int,
        memory_size: int,
        *,
        width: float = 1.0,
        seed: int = 0,
    ) -> None:
        if n_dims < 1 or n_tilings < 1 or memory_size < 1:
            raise ValueError("n_dims, n_tilings and memory_size must be positive")
        if not (width > 0 and np.isfinite(width)):
            raise ValueError(f"width must be a positive finite number, got {width!r}")
        self.n_dims = int(n_dims)
        self.n_tilings = int(n_tilings)
        self.memory_size = int(memory_size)
        self.width = float(width)
        self.seed = int(seed)
        t = np.arange(self.n_tilings, dtype=np.int64)[:, None]
        i = np.arange(self.n_dims, dtype=np.int64)[None, :]
        # Displacement of tiling t along dim i, in quanta (tiles3's asymmetric offsets).
        self._offsets = t * (1 + 2 * i)
        # Hash: a linear key of the coordinates with odd 64-bit multipliers, salted per
        # tiling and seed, then one splitmix64 mix. One mix instead of one per
        # dimension keeps the coder near 10 us a call here.
        self._mult = mix64(np.arange(1, self.n_dims + 1, dtype=np.uint64) + _GOLDEN) | np.uint64(1)
        self._salt = mix64(
            np.arange(self.n_tilings, dtype=np.uint64)
            + np.uint64(((self.seed + 1) * 0x9E3779B97F4A7C15) % 2**64)
        )
        self._scale = self.n_tilings / self.width
        pow2 = self.memory_size & (self.memory_size - 1) == 0
        # For a power-of-two memory, Knuth's multiplicative hashing (the top bits of
        # key * odd constant) finishes the hash in two operations; otherwise mix and
        # take the remainder.
        self._shift = np.uint64(64 - (self.memory_size.bit_length() - 1)) if pow2 and self.memory_size > 1 else None
        # A quantum q of dimension i contributes ((q + offset_ti) // n_tilings) * mult_i
        # to the key of tiling t. q lies in [0, q_max] (quantize clips to [0, 1]), so
        # the contributions fit a table (n_dims * (q_max + 1), n_tilings): then a key
        # is one gather and one sum (uint64 wraps the same way as the matmul). The
        # paper's coder: 4 * 101 * 100 entries, 323 KB.
        q_max = int(1.0 * self._scale)
        self._q_rows = (np.arange(self.n_dims, dtype=np.int64) * (q_max + 1))
        self._table: np.ndarray | None = None
        if self.n_dims * (q_max + 1) * self.n_tilings <= 1 << 22:
            q = np.arange(q_max + 1, dtype=np.int64)[None, :, None]  # (1, Q, 1)
            coords = (q + self._offsets.T[:, None, :]) // self.n_tilings  # (D, Q, T)
            table = coords.astype(np.uint64) * self._mult[:, None, None]
            self._table = np.ascontiguousarray(table.reshape(self.n_dims * (q_max + 1), self.n_tilings))

    def quantize(self, x: np.ndarray) -> np.ndarray:
        """The input in quanta of ``width / n_tilings``: the indices depend on ``x`` only
        through this (so equal quanta mean equal indices).

        Values outside [0, 1] (and NaN) are clipped into it, so a sensor glitch can
        never index outside memory.
        """
        x = np.fmin(np.fmax(np.asarray(x, dtype=np.float64).reshape(self.n_dims), 0.0), 1.0)  # NaN -> 0
        return (x * self._scale).astype(np.int64)  # x >= 0, so truncation is floor

    def indices(self, x: np.ndarray) -> np.ndarray:
        """Active tile index of each tiling for input ``x`` (shape ``(n_dims,)``).

        Returns an int64 array of shape ``(n_tilings,)`` with values in
        ``[0, memory_size)``.
        """
        return self.indices_of_quanta(self.quantize(x))

    def indices_of_quanta(self, q: np.ndarray) -> np.ndarray:
        """:meth:`indices` from :meth:`quantize`'s output (quanta in ``[0, q_max]``)."""
        if self._table is not None:
            key = np.add.reduce(self._table.take(q + self._q_rows, axis=0), axis=0)
        else:
            coords = q + self._offsets
            coords //= self.n_tilings  # (n_tilings, n_dims) tile coordinates
            key = coords.view(np.uint64) @ self._mult  # wraps modulo 2**64
        key ^= self._salt
        if self._shift is not None:
            key *= _GOLDEN
            key >>= self._shift
            return key.view(np.int64)
        return (mix64(key) % np.uint64(self.memory_size)).view(np.int64)
