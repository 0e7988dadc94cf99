"""tiarapost.outputs: outputs only to regular files, atomically, with the umask honoured."""
import os
import stat

import pytest

from tiarapost.errors import OutputError, Terminated
from tiarapost.outputs import AtomicFile, atomic_output, atomic_path, check_output


def _temps(d):
    return [p for p in os.listdir(d) if p.endswith(".tmp")]


def test_writes_atomically_with_umask(tmp_path):
    target = tmp_path / "out.bin"
    old = os.umask(0o027)
    try:
        with atomic_output(target) as f:
            f.write(b"abc")
            assert not target.exists()
    finally:
        os.umask(old)
    assert target.read_bytes() == b"abc"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert not _temps(tmp_path)


@pytest.mark.parametrize("exc", [RuntimeError("boom"), Terminated(15), KeyboardInterrupt()])
def test_exception_or_signal_leaves_nothing(tmp_path, exc):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(type(exc)):
        with atomic_output(target) as f:
            f.write(b"new")
            raise exc
    assert target.read_bytes() == b"old" and not _temps(tmp_path)


def test_refuses_devices_fifos_directories(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for p, kind in [("/dev/null", "character device"), (fifo, "FIFO"), (tmp_path, "directory")]:
        with pytest.raises(OutputError, match=kind):
            check_output(p)
        with pytest.raises(OutputError):
            AtomicFile(p)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_missing_or_readonly_directory(tmp_path):
    with pytest.raises(OutputError, match="does not exist"):
        check_output(tmp_path / "nope" / "x.mcap")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):   # root ignores the mode bits
            pytest.skip("running as a user that can write a 0500 directory (root)")
        with pytest.raises(OutputError, match="not writable"):
            check_output(ro / "x")
    finally:
        ro.chmod(0o700)
    assert OutputError("x").exit_code == 2


def test_atomic_path_for_name_writers(tmp_path):
    target = tmp_path / "fig.png"
    with atomic_path(target) as tmp:
        assert tmp != str(target) and tmp.endswith(".tmp")
        with open(tmp, "wb") as f:
            f.write(b"png")
    assert target.read_bytes() == b"png" and not _temps(tmp_path)
