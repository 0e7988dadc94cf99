import pytest

pytest.importorskip("distributed", reason="dask.distributed not installed (pip install "
                    "'tiarapost[scale]')")


#: a test whose cluster lost its workers fails after this long instead of hanging
RESULT_TIMEOUT_S = 300


@pytest.fixture(scope="module")
def dask2():
    """A LocalCluster of 2 worker processes on loopback, one per test module (a module that
    breaks its cluster cannot stall the next)."""
    from tiarapost.scale.executor import DaskExecutor

    ex = DaskExecutor(workers=2, timeout_s=RESULT_TIMEOUT_S)
    yield ex
    ex.close()
