"""The setpoint stream: MCAP files of 0.3 ms six-axis setpoints (docs/stream-format.md).

``write_stream`` writes one atomically from an iterator of :class:`~tiarapost.samples.SampleChunk`;
``open_stream`` reads it back chunk by chunk; ``verify_stream`` proves a file whole and
self-consistent before anything moves.
"""
from .reader import StreamReader, open_stream
from .schema import FORMAT_VERSION, StreamMeta
from .verify import VerifyResult, verify_stream
from .writer import WriteSummary, write_stream

__all__ = ["FORMAT_VERSION", "StreamMeta", "StreamReader", "VerifyResult", "WriteSummary",
           "open_stream", "verify_stream", "write_stream"]
