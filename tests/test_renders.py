"""Robot pictures: rendered by real Ray tasks (real PyBullet), at most `concurrency` at once,
one render per code however many ask, kept within a byte budget."""

import asyncio

import pytest
from morphid.schemas.morphology import RobotCode
from morphid.services.limits import Busy
from morphid.services.renders import Renders

STANDING = [
    RobotCode.parse(c)
    for c in (
        "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1",
        "6_2_4_6_15_0_11_1_19_0_1_11_9_10_8_6",
        "11_0_9_6_15_6_0_2_19_6_0_10_13_0_3_6",
    )
]


def test_renders_are_bounded_shared_and_cached(ray_local):
    a, b, c = STANDING

    async def scenario() -> None:
        renders = Renders(concurrency=1, cache_bytes=10_000_000)
        first, again = await asyncio.gather(renders.png(a), renders.png(a))  # one render serves both
        assert first == again and first[:8] == b"\x89PNG\r\n\x1a\n"
        rendering = asyncio.ensure_future(renders.png(b))
        await asyncio.sleep(0)  # it takes the only slot
        with pytest.raises(Busy, match="1 renders are running"):
            await renders.png(c)
        assert await renders.png(a) == first  # kept: served while the slot is busy
        await rendering
        assert a in renders and b in renders and c not in renders
        small = Renders(concurrency=1, cache_bytes=len(first))  # under one picture and its overhead
        assert await small.png(a) == first and a not in small

    asyncio.run(scenario())
