"""Reading a stream file through one open file descriptor, with explicit bounded reads.

No memory map: a file shortened underneath a map kills the process with SIGBUS, while a short
``os.pread`` is an ordinary :class:`StreamError`. Every read is explicit and sized by the
caller (one record, one chunk, one CRC block), so memory stays bounded by about one chunk plus
the summary section whatever the file size. The descriptor is opened once: the stream verified
and the stream played are the same inode even if the path is renamed over in between.
"""
from __future__ import annotations

import os
import stat
import zlib

from ..errors import StreamError

CRC_BLOCK_BYTES = 4 << 20
"""Block size of incremental CRC passes over the data section (bytes read per ``pread``)."""


class FileSource:
    """A regular file opened read-only; ``size`` is its size when opened.

    ``read(offset, length)`` returns exactly ``length`` bytes or raises StreamError (a read
    error, or the file shortened since it was opened).
    """

    def __init__(self, path: str):
        self.path = path
        # O_NONBLOCK: a FIFO given as a stream must not block the open (refused below); it
        # changes nothing for a regular file
        flags = os.O_RDONLY | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NONBLOCK", 0)
        try:
            self.fd = os.open(path, flags)
        except OSError as exc:
            raise StreamError(f"cannot read {path}: {exc.strerror or exc}") from None
        try:
            st = os.fstat(self.fd)
            if not stat.S_ISREG(st.st_mode):
                raise StreamError(f"cannot read {path}: not a regular file")
        except BaseException:
            os.close(self.fd)
            self.fd = -1
            raise
        self.size = st.st_size

    def read(self, offset: int, length: int) -> bytes:
        if self.fd < 0:
            raise StreamError(f"{self.path}: stream is closed")
        if offset < 0 or length < 0 or offset + length > self.size:
            raise StreamError(f"read of {length} bytes at byte {offset} outside the file "
                              f"({self.size} bytes)")
        try:
            data = os.pread(self.fd, length, offset)
            if len(data) < length:   # large reads may come back in pieces; EOF gives b""
                parts = [data]
                got = len(data)
                while got < length:
                    more = os.pread(self.fd, length - got, offset + got)
                    if not more:
                        raise StreamError(f"file shortened while being read (byte "
                                          f"{offset + got} of {self.size} is gone)")
                    parts.append(more)
                    got += len(more)
                data = b"".join(parts)
        except OSError as exc:
            raise StreamError(f"read error at byte {offset}: {exc.strerror or exc}") from None
        return data

    def crc32(self, start: int, end: int, block: int = CRC_BLOCK_BYTES) -> int:
        """CRC-32 of bytes [start, end), read ``block`` bytes at a time."""
        crc = 0
        pos = start
        while pos < end:
            n = min(block, end - pos)
            crc = zlib.crc32(self.read(pos, n), crc)
            pos += n
        return crc

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class BytesSource:
    """The same interface over bytes already in memory (tests, small files)."""

    def __init__(self, data, path: str = "<bytes>"):
        self.data = bytes(data)
        self.size = len(self.data)
        self.path = path

    def read(self, offset: int, length: int) -> bytes:
        if offset < 0 or length < 0 or offset + length > self.size:
            raise StreamError(f"read of {length} bytes at byte {offset} outside the file "
                              f"({self.size} bytes)")
        return self.data[offset:offset + length]

    def crc32(self, start: int, end: int, block: int = CRC_BLOCK_BYTES) -> int:
        return zlib.crc32(memoryview(self.data)[start:end])

    def close(self) -> None:
        pass
