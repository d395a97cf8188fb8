"""OutputPool: the memory the numba backend (fast.py) writes its results into.

Returned tensors are fresh in the sense that matters to a caller that keeps them (a replay
buffer, the ROS twin): nothing a step or reset returns is written again later. Making new
tensors every step is what that would naively take; at B = 1024 that is ~7 MB of page-faulted
memory a step, more than the simulation itself. So:

- every output field is allocated for K steps at once and step k writes slice k of it (a
  *block*); a tensor a caller keeps keeps its whole block alive;
- the T-step history fields are ring buffers [K + T - 1, B, A, ...], time first: step k's
  observation is slots k..k+T-1 (a [B, A, T, ...] view), so a step writes one new slot
  instead of T (the older slots are the previous steps'), and that slot is one contiguous
  run of memory; the first step of a block copies T - 1 slots over;
- a block is written again only once no tensor of it is referenced any more (its storage's
  use count is back to the block's own), and never the one retired last (it holds the history
  the next step reads).

Observations of neighbouring steps share their history slots, so a caller must not write into
a returned tensor in place (clone it first); reading and keeping are safe.
"""
from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch

BLOCK_BYTES = 32 << 20  # target size of one block, all fields together
MIN_K, MAX_K = 4, 64  # steps per block


def _uses(t: torch.Tensor) -> int:
    """Tensors (views included) that reference t's storage."""
    return torch._C._storage_Use_Count(t.untyped_storage()._cdata)


def steps_per_block(specs: Sequence[Tuple[tuple, torch.dtype, bool]], history: int,
                    episode: int) -> int:
    """K for these fields: about BLOCK_BYTES a block, within [MIN_K, MAX_K], and no more than
    an episode of ``episode`` steps plus its reset needs (a reset starts a new block).
    """
    per_step = 0
    for shape, dtype, ring in specs:
        n = int(np.prod(shape)) * torch.empty((), dtype=dtype).element_size()
        per_step += n // history if ring else n
    return max(MIN_K, min(MAX_K, episode + 1, BLOCK_BYTES // max(1, per_step)))


class OutputPool:
    """Blocks of output tensors. specs: (shape of one step's tensor, dtype, ring) per field;
    a ring field's shape is [B, A, T, ...] (T = history on axis 2), stored [L, B, A, ...].
    """

    def __init__(self, specs: Sequence[Tuple[tuple, torch.dtype, bool]], k: int,
                 history: int) -> None:
        self.specs, self.k, self.t = list(specs), k, history
        self.length = k + history - 1  # L, slots of a ring field per block
        self.i = k  # index of the last step taken in the current block
        self.arrays: List[np.ndarray] = []  # numpy views of the current block's tensors
        self.flats: List[np.ndarray] = []  # the same, flat (the kernels index by hand)
        self.stepped: List[torch.Tensor] = []  # [K, ...] views of the block's tensors
        self.views: Optional[list] = None  # views[k]: step k's tensors (see step_views)
        self.block: Optional[tuple] = None  # (tensors, arrays, base use counts, flats)
        self.retired: list = []

    def take(self, fresh: bool = False) -> int:
        """Index k of the next step in the current block; fresh: start a new block (k = 0)."""
        i = self.i + 1
        if fresh or i >= self.k:
            self._renew()
            i = 0
        self.i = i
        return i

    def _alloc(self) -> tuple:
        tensors = []
        for shape, dtype, ring in self.specs:
            if ring:
                shape = (self.length,) + shape[:2] + shape[3:]
            else:
                shape = (self.k,) + shape
            tensors.append(torch.empty(shape, dtype=dtype))
        arrays = [t.numpy() for t in tensors]
        return tensors, arrays, [_uses(t) for t in tensors], [a.reshape(-1) for a in arrays]

    def _stepped(self, t: torch.Tensor, ring: bool) -> torch.Tensor:
        """[K, ...] view of a block tensor: index k is step k's tensor."""
        if not ring:
            return t
        windows = t.unfold(0, self.t, 1)  # [K, B, A, ..., T]
        return windows.movedim(-1, 3)  # [K, B, A, T, ...]

    def step_views(self, k: int) -> tuple:
        """Step k's tensor of every field (made for the whole block at once: one unbind per
        field; K is at most an episode, so a block's views are all used).
        """
        if self.views is None:
            self.views = list(zip(*[s.unbind(0) for s in self.stepped]))
        return self.views[k]

    def _renew(self) -> None:
        self.views, self.stepped = None, []  # drop our views before checking use counts
        if self.block is not None:
            self.retired.append(self.block)
        block = None
        for k in range(len(self.retired) - 1):
            cand = self.retired[k]
            if all(_uses(t) == n for t, n in zip(cand[0], cand[2])):
                del self.retired[k]
                block = cand
                break
        if block is None:
            block = self._alloc()
        del self.retired[:-2]
        self.block = block
        self.arrays, self.flats = block[1], block[3]
        self.stepped = [self._stepped(t, spec[2]) for t, spec in zip(block[0], self.specs)]
