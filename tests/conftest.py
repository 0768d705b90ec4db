import pytest

from tests.faults import LOCAL_RAY


@pytest.fixture(scope="session")
def ray_local():
    """One real local Ray for the whole run (starting one costs seconds)."""
    import ray

    ray.init(**LOCAL_RAY)
    yield ray
    ray.shutdown()
