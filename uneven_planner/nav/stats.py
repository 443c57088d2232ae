"""Small statistics for the simulation report: latency percentiles and message rates."""

from __future__ import annotations

from collections import deque
from typing import Iterable

import numpy as np


def percentiles(values: Iterable[float]) -> dict[str, float | None]:
    """Return ``{'p50', 'p95', 'max'}`` of ``values`` in their own units; None if empty.

    None rather than NaN, so an empty series still writes valid JSON.
    """
    array = np.asarray(list(values), dtype=float)
    if array.size == 0:
        return {'p50': None, 'p95': None, 'max': None}
    if not np.all(np.isfinite(array)):
        raise ValueError('percentiles of non-finite values')
    p50, p95 = np.percentile(array, [50.0, 95.0])
    return {'p50': float(p50), 'p95': float(p95), 'max': float(array.max())}


class RateMeter:
    """Messages per second from their timestamps, over a sliding window or the whole run."""

    def __init__(self, window: float | None = 5.0) -> None:
        """``window`` in seconds; None keeps every stamp (the mean rate of the whole run)."""
        if window is not None and (not np.isfinite(window) or window <= 0.0):
            raise ValueError(f'window must be positive or None, got {window!r}')
        self.window = window
        self._stamps: deque[float] = deque()

    def __len__(self) -> int:
        """Return the number of stamps in the window."""
        return len(self._stamps)

    def tick(self, stamp: float) -> None:
        """Record one message at ``stamp`` seconds (stamps are expected not to decrease)."""
        self._stamps.append(float(stamp))
        self._drop(float(stamp))

    def _drop(self, now: float) -> None:
        """Forget stamps older than the window before ``now``."""
        if self.window is not None:
            while self._stamps and self._stamps[0] < now - self.window:
                self._stamps.popleft()

    def rate(self, now: float | None = None) -> float:
        """Messages per second: (n − 1) / span of the stamps in the window, 0 if under two.

        With ``now`` the window ends there, so a stream that stopped reads 0 a window later.
        """
        if now is not None:
            self._drop(float(now))
        if len(self._stamps) < 2:
            return 0.0
        span = self._stamps[-1] - self._stamps[0]
        return (len(self._stamps) - 1) / span if span > 0.0 else 0.0
