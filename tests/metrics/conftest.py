import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """Metric caches (voxels, grid SDFs) go to a temporary folder, never the user's cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("ZEROHOI_CACHE", str(tmp_path_factory.mktemp("zerohoi_cache")))
    yield
    mp.undo()
