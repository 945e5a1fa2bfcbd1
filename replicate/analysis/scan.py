"""A linear scan of an MCAP file that survives a cut: it reads record after record from the
start and stops at the first one that is incomplete or damaged, so that a run killed before
its summary and footer were written still gives back every chunk that reached the disk.

MCAP (mcap.dev/spec): 8 magic bytes, then records ``opcode (u8) | length (u64 LE) | body``,
then the magic again after the Footer record. Messages sit in ZSTD chunks whose
decompressed bytes carry a CRC-32, checked here. A record that cannot be parsed (a chunk
failing its CRC, a length past the end of the file, damaged bytes) ends the scan as a cut
does: what came before it is kept, and the result says it is truncated.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import breakup_chunk
from zstandard import ZstdError

from replicate.errors import UsageError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")


class LogError(UsageError):
    """A file that cannot be read as a run's log (missing, not MCAP, not from ``replicate``)."""


@dataclass
class Scan:
    """What a linear scan recovered: the metadata records by name, every message as
    (topic, log_time in ns, JSON bytes) in file order, and whether the file was cut short
    (no Footer record followed by the closing magic)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)
    truncated: bool = True


def _open(path: Path) -> BinaryIO:
    try:
        f = path.open("rb")
    except FileNotFoundError:
        raise LogError(
            f"{path}: no such file; give the path of a log written by replicate run"
        ) from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a folder; give the path of a .mcap log") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read the file ({exc.strerror})") from None
    start = f.read(len(MAGIC))
    if start != MAGIC:
        f.close()
        if MAGIC.startswith(start):
            raise LogError(f"{path}: cut within its first {len(MAGIC)} bytes; nothing to recover")
        raise LogError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    return f


def _records(f: BinaryIO, size: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each complete record of a file of ``size`` bytes; stops at the
    first incomplete one."""
    while len(head := f.read(_RECORD_HEADER.size)) == _RECORD_HEADER.size:
        opcode, length = _RECORD_HEADER.unpack(head)
        if length > size - f.tell():
            return
        yield opcode, f.read(length)


def _parsed(opcode: int, body: bytes) -> list[object]:
    """The records a record holds: itself, or for a chunk the records inside it."""
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.METADATA:
        return [Metadata.read(stream)]
    if opcode == Opcode.CHUNK:
        return breakup_chunk(Chunk.read(stream), validate_crc=True)
    if opcode == Opcode.CHANNEL:  # unchunked files keep channels and messages outside chunks
        return [Channel.read(stream)]
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    return []


_DAMAGED = (McapError, ValueError, struct.error, zlib.error, ZstdError, EOFError)


def scan(path: Path) -> Scan:
    """Every intact record of the MCAP file at ``path``, read from the start."""
    result = Scan()
    topics: dict[int, str] = {}
    with _open(path) as f:
        size = os.fstat(f.fileno()).st_size
        for opcode, body in _records(f, size):
            if opcode == Opcode.FOOTER:
                result.truncated = f.read(len(MAGIC)) != MAGIC
                return result
            try:
                records = _parsed(opcode, body)
            except _DAMAGED:  # (UnicodeDecodeError is a ValueError)
                return result  # what follows a damaged record cannot be trusted
            for record in records:
                if isinstance(record, Metadata):
                    result.metadata[record.name] = record.metadata
                elif isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in topics:
                    result.messages.append(
                        (topics[record.channel_id], record.log_time, record.data)
                    )
    return result
