"""A linear scan of an MCAP file that survives a cut and reads it defensively.

It reads the file record after record from the start with the mcap package's
``StreamReader`` (``emit_chunks``: the chunks come back compressed), so that a run killed
before its summary and footer were written still gives back every chunk that reached the
disk, and it yields each chunk's messages as it reaches them: a reader keeps what it
makes of them, never the whole file.

Nothing is allocated from a size the file claims before it is checked:

- a record longer than ``max_chunk_bytes`` (``MAX_CHUNK_BYTES``, 16 MiB by default) is a
  ``LogError``, and so is a chunk that claims to decompress to more;
- a field that claims more bytes than the file has left reads as the end of the file (a
  cut), never as an allocation;
- a chunk is decompressed into at most the size it claims (zstd, lz4 or none), and its
  records must be what a chunk holds (schemas, channels and messages, each at least as
  long as its fixed fields) before they are parsed (``LogError`` otherwise: a chunk of
  zeros is refused at its first record, not skipped through 9 bytes at a time);
- more than ``MAX_CHANNELS`` channels, a topic longer than ``MAX_TOPIC``, a message on a
  channel no record declared, or any chunk or message before the ``experiment`` metadata
  record (which replicate writes first) is a ``LogError``.

A record cut short, a chunk failing its CRC, decompressing to another size than it
claims, or whose compressed bytes are damaged ends the scan as a cut does: what came
before it is kept, and the scan says it is truncated.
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

import lz4.frame  # installed with mcap, as zstandard is
import zstandard
from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, McapRecord, Message, Metadata
from mcap.stream_reader import StreamReader

from replicate.errors import UsageError

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 16 * 2**20
"""The largest record, and the largest decompressed chunk, a log may hold (bytes): 256
times the 64 KiB chunks replicate writes, whose largest message (a robot run's PNG image)
is far smaller; ``replicate analyze|plot|report --max-chunk-mib`` changes it."""
MAX_CHANNELS = 256
MAX_TOPIC = 256
"""The most channels a log may declare, and the longest topic (characters): a log of
replicate has at most 7 channels, named in docs/log-format.md."""
FIX = "give a log written by replicate run"
EXPERIMENT = "experiment"
"""The metadata record replicate writes before any message (``replicate.log.Recorder``)."""
_HEADER = struct.Struct("<BQ")  # a record's opcode and length
_IN_CHUNK = {  # the records a chunk may hold, and the length of their fixed fields
    Opcode.SCHEMA: 2 + 4 + 4 + 4,  # id, name, encoding, data lengths
    Opcode.CHANNEL: 2 + 2 + 4 + 4 + 4,  # id, schema id, topic, encoding, metadata lengths
    Opcode.MESSAGE: 2 + 4 + 8 + 8,  # channel id, sequence, log time, publish time
}

Raw = tuple[str, int, bytes]
"""A message as the scan gives it: (topic, log time in ns, JSON bytes)."""


class LogError(UsageError):
    """A file that cannot be read as a run's log (missing, not MCAP, not from ``replicate``,
    or holding what replicate never writes)."""


class _Damaged(Exception):
    """A chunk whose bytes are damaged: the scan ends there, as at a cut."""


class _Bounded:
    """The file as ``StreamReader`` reads it: a read of more than the file has left gives
    nothing, which the reader takes for the end of the file, so that a damaged or hostile
    length is a cut, never an allocation of the size it claims."""

    def __init__(self, f: BinaryIO) -> None:
        self._f = f
        self.left = os.fstat(f.fileno()).st_size - f.tell()

    def read(self, n: int) -> bytes:
        if n < 0 or n > self.left:
            return b""
        self.left -= n
        return self._f.read(n)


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


def _mib(n: int) -> str:
    return f"{n / 2**20:.4g} MiB"


def _decompressed(chunk: Chunk) -> bytes:
    """The chunk's records, decompressed into at most the size the chunk claims."""
    size = chunk.uncompressed_size
    try:
        if chunk.compression == "zstd":
            data = zstandard.ZstdDecompressor().stream_reader(chunk.data).read(size + 1)
        elif chunk.compression == "lz4":
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise ValueError(f"unknown compression {chunk.compression[:20]!r}")
    except (zstandard.ZstdError, RuntimeError, ValueError, EOFError) as exc:
        raise _Damaged(str(exc)) from None
    if len(data) != size or (chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc):
        raise _Damaged("size or CRC")
    return data


def _check_framing(data: bytes) -> str | None:
    """What is wrong with the records of a decompressed chunk, or None: each must be a
    schema, a channel or a message, at least as long as its fixed fields and within the
    chunk."""
    offset = 0
    while offset < len(data):
        if len(data) - offset < _HEADER.size:
            return f"{len(data) - offset} trailing bytes"
        opcode, length = _HEADER.unpack_from(data, offset)
        if opcode not in _IN_CHUNK:
            return f"a record of opcode 0x{opcode:02x}, which a chunk cannot hold"
        if not _IN_CHUNK[opcode] <= length <= len(data) - offset - _HEADER.size:
            return f"a {Opcode(opcode).name.lower()} record of {length} bytes"
        offset += _HEADER.size + length
    return None


def _chunk_records(data: bytes) -> Iterator[McapRecord]:
    """The records of a decompressed chunk whose framing was checked."""
    try:
        yield from StreamReader(BytesIO(data), skip_magic=True).records
    except EndOfFile:  # the end of the chunk
        return


@dataclass
class Scan:
    """A scan of the log at ``path``: ``chunks()`` yields the messages as it reaches them,
    filling ``metadata`` (the metadata records by name) on the way; ``truncated`` is
    cleared when the scan reaches a Footer record followed by the closing magic."""

    path: Path
    max_chunk_bytes: int = MAX_CHUNK_BYTES
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = True
    _topics: dict[int, str] = field(default_factory=dict)
    _chunks: int = 0

    def chunks(self) -> Iterator[list[Raw]]:
        """The messages of each chunk (an unchunked message alone), in file order; a cut
        or damaged record ends them, the scan truncated."""
        with _open(self.path) as f:
            reader = StreamReader(
                _Bounded(f),
                skip_magic=True,
                emit_chunks=True,
                record_size_limit=self.max_chunk_bytes,
            )
            try:
                for record in reader.records:
                    if messages := self._messages(record):
                        yield messages
            except RecordLengthLimitExceeded:
                raise self._too_large("a record", None) from None
            except (_Damaged, McapError, ValueError, struct.error):  # UnicodeDecodeError too
                return
            self.truncated = False  # the reader met the Footer and the closing magic

    def _messages(self, record: McapRecord) -> list[Raw]:
        if isinstance(record, Metadata):
            self.metadata[record.name] = record.metadata
        elif isinstance(record, Channel):
            self._declare(record)
        elif isinstance(record, Chunk | Message) and EXPERIMENT not in self.metadata:
            raise LogError(
                f"{self.path}: an MCAP file, but not a log of replicate run (messages before "
                f"its {EXPERIMENT!r} metadata); {FIX}"
            )
        elif isinstance(record, Chunk):
            return self._chunk(record)
        elif isinstance(record, Message):
            return [self._raw(record)]
        return []

    def _chunk(self, chunk: Chunk) -> list[Raw]:
        self._chunks += 1
        if chunk.uncompressed_size > self.max_chunk_bytes:
            raise self._too_large(f"chunk {self._chunks}", chunk.uncompressed_size)
        data = _decompressed(chunk)
        problem = _check_framing(data)
        if problem is not None:
            raise LogError(
                f"{self.path}: chunk {self._chunks} holds {problem}; not a log replicate "
                f"writes (a foreign or forged file): {FIX}"
            )
        messages = []
        for record in _chunk_records(data):
            if isinstance(record, Channel):
                self._declare(record)
            elif isinstance(record, Message):
                messages.append(self._raw(record))
        return messages

    def _declare(self, channel: Channel) -> None:
        """A channel's topic, at most MAX_TOPIC characters, of at most MAX_CHANNELS."""
        problem = None
        if len(channel.topic) > MAX_TOPIC:
            problem = f"a channel topic of {len(channel.topic)} characters (at most {MAX_TOPIC})"
        elif channel.id not in self._topics and len(self._topics) == MAX_CHANNELS:
            problem = f"more than {MAX_CHANNELS} channels"
        if problem is not None:
            raise LogError(f"{self.path}: {problem}; not a log replicate writes: {FIX}")
        self._topics[channel.id] = channel.topic

    def _raw(self, message: Message) -> Raw:
        topic = self._topics.get(message.channel_id)
        if topic is None:
            raise LogError(
                f"{self.path}: a message on channel {message.channel_id}, which no channel "
                f"record declares before it; not a log replicate writes: {FIX}"
            )
        return topic, message.log_time, message.data

    def _too_large(self, what: str, size: int | None) -> LogError:
        limit = _mib(self.max_chunk_bytes)
        claim = f"is longer than the limit of {limit}"
        if size is not None:
            claim = f"claims {_mib(size)} decompressed, above the limit of {limit}"
        return LogError(
            f"{self.path}: {what} {claim} (a damaged or hostile file, such as a decompression "
            "bomb); if the log is genuine, raise --max-chunk-mib"
        )
