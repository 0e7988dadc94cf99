"""Every file tiarapost writes goes through here: checked first, written atomically.

* :func:`check_output` — before any work: the target is a regular file or does not exist
  yet (never a directory, device, FIFO or socket), and its directory exists and is writable.
  A compile that would run for minutes fails in milliseconds on ``-o /nonexistent/x.mcap``.
* :class:`AtomicFile` / :func:`atomic_output` — the bytes go to ``.NAME.XXXX.tmp`` in the
  target's directory; :meth:`AtomicFile.commit` gives it the umask's permissions and renames
  it over the target; :meth:`AtomicFile.discard` (any exception, any signal the CLI turns into
  :class:`~tiarapost.errors.Terminated`) removes it. A crash never leaves a half-file under the
  target's name.

Errors are :class:`~tiarapost.errors.OutputError` (exit 2: bad usage).
"""
from __future__ import annotations

import os
import stat
import tempfile
from contextlib import contextmanager

from .errors import OutputError

TEMP_SUFFIX = ".tmp"

_KIND = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
         (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
         (stat.S_ISSOCK, "a socket"))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output(path, what: str = "output") -> str:
    """Check that ``path`` may be written; return it (``str``). Raises :class:`OutputError`."""
    path = os.fspath(path)
    if not path or "\0" in path:
        raise OutputError(f"{what}: not a file name: {path!r}")
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"cannot write {what} {path}: {exc.strerror or exc}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = next((k for test, k in _KIND if test(st.st_mode)), "not a regular file")
        raise OutputError(f"cannot write {what} {path}: it is {kind}; outputs are written "
                          "only to regular files")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise OutputError(f"cannot write {what} {path}: directory {directory} does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {what} {path}: directory {directory} is not writable")
    return path


class AtomicFile:
    """A temp file next to ``path`` that becomes ``path`` on :meth:`commit`.

    ``file`` is the open file object (``mode`` ``"wb"`` or ``"w"``); ``tmp`` its name, for
    writers that want a path (matplotlib's ``savefig``)."""

    def __init__(self, path, mode: str = "wb", what: str = "output", **open_kwargs):
        self.path = check_output(path, what)
        self.what = what
        directory = os.path.dirname(os.path.abspath(self.path))
        try:
            fd, self.tmp = tempfile.mkstemp(dir=directory, suffix=TEMP_SUFFIX,
                                            prefix=f".{os.path.basename(self.path)}.")
        except OSError as exc:
            raise OutputError(f"cannot write {what} {self.path}: {exc.strerror or exc}") from None
        self.file = os.fdopen(fd, mode, **open_kwargs)
        self.done = False

    def commit(self) -> str:
        """Close, set the umask's permissions, rename over ``path``; return ``path``."""
        try:
            self.file.close()
            check_output(self.path, self.what)   # still not a device/FIFO/directory
            os.chmod(self.tmp, 0o666 & ~_umask())
            os.replace(self.tmp, self.path)
        except OSError as exc:
            self.discard()
            raise OutputError(f"cannot write {self.what} {self.path}: "
                              f"{exc.strerror or exc}") from None
        except BaseException:
            self.discard()
            raise
        self.done = True
        return self.path

    def discard(self) -> None:
        """Close and remove the temp file (idempotent); ``path`` is left untouched."""
        if self.done:
            return
        self.done = True
        try:
            self.file.close()
        except OSError:
            pass
        try:
            os.unlink(self.tmp)
        except OSError:
            pass


@contextmanager
def _committed(af: AtomicFile):
    """Commit ``af`` when the block ends normally; discard it on any exception (re-raised;
    an ``OSError`` becomes :class:`OutputError`)."""
    try:
        yield
    except OSError as exc:
        af.discard()
        raise OutputError(f"cannot write {af.what} {af.path}: {exc.strerror or exc}") from None
    except BaseException:
        af.discard()
        raise
    af.commit()


@contextmanager
def atomic_output(path, mode: str = "wb", what: str = "output", **open_kwargs):
    """``with atomic_output(p) as f: f.write(...)`` — committed when the block ends normally,
    discarded on any exception (and re-raised; an ``OSError`` becomes :class:`OutputError`)."""
    af = AtomicFile(path, mode, what, **open_kwargs)
    with _committed(af):
        yield af.file


@contextmanager
def atomic_path(path, what: str = "output"):
    """Like :func:`atomic_output` for writers that take a file name: yields the temp name."""
    af = AtomicFile(path, "wb", what)
    af.file.close()
    with _committed(af):
        yield af.tmp


#: figure formats :func:`save_figure` writes (from the target's extension)
FIGURE_FORMATS = ("png", "svg", "pdf")


def figure_format(path, what: str = "figure") -> str:
    """The format of a figure file from its extension (``png``, ``svg``, ``pdf``); checks
    the target too (:func:`check_output`). Raises :class:`OutputError`."""
    path = check_output(path, what)
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in FIGURE_FORMATS:
        raise OutputError(f"{what} {path}: use a .png, .svg or .pdf file name")
    return ext


def save_figure(fig, path, what: str = "figure", **savefig_kwargs) -> str:
    """``fig.savefig`` atomically to ``path`` (format from the extension); returns ``path``."""
    fmt = figure_format(path, what)
    with atomic_path(path, what) as tmp:
        fig.savefig(tmp, format=fmt, **savefig_kwargs)
    return os.fspath(path)
