"""WorkLimit: so many run, so many wait in arrival order, the rest are refused at once."""

import asyncio

import pytest
from morphid.services.limits import Busy, WorkLimit


def test_running_and_waiting_are_bounded_first_come_first_served():
    async def scenario() -> None:
        limit = WorkLimit("jobs", running=2, waiting=1, retry_after_s=7)
        release, order = asyncio.Event(), []

        async def work(k: int) -> None:
            async with limit.place() as place, place.turn():
                order.append(k)
                await release.wait()

        tasks = [asyncio.create_task(work(k)) for k in range(3)]
        await asyncio.sleep(0.01)
        assert order == [0, 1] and limit.claimed == 3  # the third waits
        with pytest.raises(Busy, match="2 jobs are running and 1 waiting") as refused:
            limit.place()
        assert refused.value.retry_after_s == 7
        release.set()
        await asyncio.gather(*tasks)
        assert order == [0, 1, 2] and limit.claimed == 0
        async with limit.place():  # a place is back once its holder is done
            pass

    asyncio.run(scenario())


def test_a_place_left_by_a_failure_is_given_back():
    async def scenario() -> None:
        limit = WorkLimit("jobs", running=1, waiting=0, retry_after_s=1)
        with pytest.raises(ValueError):
            async with limit.place():
                raise ValueError("a body that does not parse")
        assert limit.claimed == 0

    asyncio.run(scenario())
