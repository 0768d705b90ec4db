import pytest


@pytest.fixture(scope="session")
def ray_local():
    """One real local Ray for the whole run (starting one costs seconds)."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
