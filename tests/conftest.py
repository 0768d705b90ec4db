import pytest

from tests.faults import LOCAL_RAY


@pytest.fixture(scope="session")
def ray_local():
    """One real local Ray for the whole run (starting one costs seconds)."""
    import ray

    ray.init(**LOCAL_RAY)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def session():
    """A PyBullet session for a module's identify tests (a test module may define its own)."""
    from morphid.workers.sim import PhysicsSession

    with PhysicsSession() as s:
        yield s
