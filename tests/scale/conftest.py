import pytest

pytest.importorskip("distributed", reason="dask.distributed not installed (pip install "
                    "'tiarapost[scale]')")


@pytest.fixture(scope="session")
def dask2():
    """One LocalCluster of 2 worker processes on loopback for the whole test session."""
    from tiarapost.scale.executor import DaskExecutor

    ex = DaskExecutor(workers=2)
    yield ex
    ex.close()
