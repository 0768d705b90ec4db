"""Bounds on the work an endpoint hands out, so that a burst of requests cannot start
more Ray workers, or hold more memory, than the server planned for.

A `WorkLimit` lets `running` pieces of work run at once and `waiting` more wait for a
turn, first come first served; past that a claim is refused at once (`Busy`, which the
app answers as 503 with Retry-After) rather than queued without bound. Renders and
identify share this one mechanism, each with its own numbers.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator


class Busy(Exception):
    """Every running slot and every waiting place is taken; retry after `retry_after_s`."""

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class WorkLimit:
    def __init__(self, what: str, running: int, waiting: int, retry_after_s: int) -> None:
        self.what, self.running, self.waiting, self.retry_after_s = what, running, waiting, retry_after_s
        self.turns = asyncio.Semaphore(running)  # FIFO: the first to wait is the first to run
        self.claimed = 0  # places taken: running plus waiting

    def place(self) -> Place:
        """A place, taken now or refused with Busy; the caller enters it at once (`async
        with`), which gives it back at the end. Taking it synchronously lets a request be
        refused before anything is read or parsed, and lets work that outlives the
        request (a shared render) hold it."""
        if self.claimed >= self.running + self.waiting:
            raise Busy(
                f"{self.running} {self.what} are running and {self.waiting} waiting; retry in {self.retry_after_s} s",
                self.retry_after_s,
            )
        self.claimed += 1
        return Place(self)


class Place:
    """A taken place of a WorkLimit; `turn()` waits for one of its running slots."""

    def __init__(self, limit: WorkLimit) -> None:
        self.limit = limit

    async def __aenter__(self) -> Place:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.limit.claimed -= 1

    @contextlib.asynccontextmanager
    async def turn(self) -> AsyncIterator[None]:
        async with self.limit.turns:
            yield
