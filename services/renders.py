"""Robot pictures for the API: each a posture search (seconds of CPU), so it runs as a Ray
task, out of the API process whose event loop and GIL must keep answering /healthz and
polls. At most `concurrency` renders run; a request beyond that is refused at once
(limits.Busy, a 503 with Retry-After) rather than queued: a WorkLimit with no waiting
places. Finished pictures
are kept in memory, least recently used dropped first, within a byte budget."""

from __future__ import annotations

import asyncio

from cachetools import LRUCache
from morphid.schemas.morphology import RobotCode
from morphid.services.limits import Place, WorkLimit
from morphid.workers.posture import RestPosture
from morphid.workers.tasks import render_task

ENTRY_OVERHEAD_BYTES = 1024  # what an entry costs besides its PNG (key, objects): bounds the count too
RETRY_AFTER_S = 10  # about one posture search


class Renders:
    def __init__(self, concurrency: int, cache_bytes: int) -> None:
        self.limit = WorkLimit("renders", concurrency, 0, RETRY_AFTER_S)
        self._cache: LRUCache[str, bytes | None] = LRUCache(
            cache_bytes, getsizeof=lambda png: len(png or b"") + ENTRY_OVERHEAD_BYTES
        )
        self._running: dict[str, asyncio.Task] = {}  # one render per code, however many ask

    async def png(self, code: RobotCode, stored: tuple[str, RestPosture] | None = None) -> bytes | None:
        """The PNG of the robot standing; None when it does not stand. `stored`: a dataset's
        id and the posture it stores for the robot, rendered as it is. A render belongs to
        no request: one that disconnects neither cancels it nor frees its slot early."""
        key = str(code) if stored is None else f"{stored[0]}/{code}"
        if key in self._cache:
            return self._cache[key]
        if key not in self._running:
            posture = None if stored is None else stored[1]
            self._running[key] = asyncio.ensure_future(self._render(key, code, posture, self.limit.place()))
        return await asyncio.shield(self._running[key])

    async def _render(self, key: str, code: RobotCode, posture: RestPosture | None, place: Place) -> bytes | None:
        try:
            async with place, place.turn():
                png = await asyncio.wrap_future(render_task.remote(code, posture).future())
        finally:
            del self._running[key]
        if self._cache.getsizeof(png) <= self._cache.maxsize:  # a picture over the whole budget is not kept
            self._cache[key] = png
        return png

    def __contains__(self, code: RobotCode) -> bool:
        """Whether the code's picture is kept."""
        return str(code) in self._cache
