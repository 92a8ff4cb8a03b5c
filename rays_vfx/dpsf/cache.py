"""DPSF banks of recent frames, keyed by the optics, the frame width and the planes, bounded by bytes: a sequence
whose optics do not change between frames builds its bank once (see :mod:`rays_vfx.cache`)."""

from __future__ import annotations

from collections.abc import Callable, Hashable

import numpy as np

from rays_vfx.cache import ByteCache
from rays_vfx.dpsf.bank import DpsfBank


class BankCache(ByteCache):
    """Banks by (optics identity, width, plane diopters); ``builds`` counts the banks built."""

    def __init__(self, budget_bytes: int = 256 * 2**20) -> None:
        super().__init__(budget_bytes)
        self.builds = 0

    def bank(self, identity: Hashable, width: int, diopters: np.ndarray, build: Callable[[], DpsfBank]) -> DpsfBank:
        def counted() -> DpsfBank:
            self.builds += 1
            return build()

        return self.get((identity, width, diopters.tobytes()), counted)
