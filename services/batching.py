"""Concurrent predict requests share forward passes.

A request that finds its model idle goes straight through; requests that arrive while a
forward pass runs wait for it to end and then go through together, in one pass. Nobody
waits for a batch to fill, so one client alone sees no added latency, and under load a
window costs what it costs in a batch (OM-pose, H = 64, one thread: 0.86 ms alone, 0.46 ms
in a batch of 8; docs/benchmarks.md).
"""

from __future__ import annotations

import asyncio

import numpy as np
from fastapi.concurrency import run_in_threadpool
from morphid.trainer.predict import Predictor


class ForwardBatcher:
    """One queue and at most one running forward pass per model; a pass takes queued
    requests, oldest first, up to `max_windows` windows (and always at least one request)."""

    def __init__(self, max_windows: int) -> None:
        self.max_windows = max_windows
        self._queues: dict[Predictor, list[tuple[np.ndarray, asyncio.Future]]] = {}
        self._drains: dict[Predictor, asyncio.Task] = {}  # held here, or the loop may collect a running one

    async def log_probs(self, predictor: Predictor, features: np.ndarray) -> list[np.ndarray]:
        """Per head, the windows' log-probabilities, as Predictor.log_probs gives them."""
        future = asyncio.get_running_loop().create_future()
        self._queues.setdefault(predictor, []).append((features, future))
        if predictor not in self._drains:
            self._drains[predictor] = asyncio.create_task(self._drain(predictor))
        return await future

    async def _drain(self, predictor: Predictor) -> None:
        try:
            while batch := self._take(predictor):
                await self._forward(predictor, batch)
        finally:
            del self._drains[predictor]

    @staticmethod
    async def _forward(predictor: Predictor, batch: list[tuple[np.ndarray, asyncio.Future]]) -> None:
        try:
            heads = await run_in_threadpool(predictor.log_probs, np.concatenate([f for f, _ in batch]))
        except Exception as e:  # the inputs were checked: a failure here is the server's, so every waiter gets it
            for _, future in batch:
                if not future.done():
                    future.set_exception(e)
            return
        start = 0
        for features, future in batch:
            if not future.done():  # a client that went away cancelled its future
                future.set_result([head[start : start + len(features)] for head in heads])
            start += len(features)

    def _take(self, predictor: Predictor) -> list[tuple[np.ndarray, asyncio.Future]]:
        queue = self._queues.get(predictor)
        if not queue:
            self._queues.pop(predictor, None)
            return []
        taken, windows = 0, 0
        while taken < len(queue) and (taken == 0 or windows + len(queue[taken][0]) <= self.max_windows):
            windows += len(queue[taken][0])
            taken += 1
        batch, queue[:] = queue[:taken], queue[taken:]
        return batch
