"""Reading plan archives back: decoded messages per topic, and a full integrity check."""

from __future__ import annotations

import os
import struct
import zlib
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import orjson
from mcap.decoder import DecoderFactory
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Message, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_MAGIC_BYTES = 8


class ArchiveCorruptError(ValueError):
    """The file is not a whole, intact MCAP archive (bad CRC, truncated, garbled records)."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: corrupt MCAP archive: {reason}")
        self.path = path
        self.reason = reason


class _JsonDecoderFactory(DecoderFactory):
    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        if message_encoding != "json":
            return None
        return orjson.loads


def read_archive(
    path: Path, validate: bool = True, topics: Iterable[str] | None = None
) -> dict[str, Any]:
    """Decode a plan archive.

    Returns a dict with one key per topic (``"/pcg/gait"`` -> list of messages in the order
    written: dicts for JSON channels, protobuf messages for ``/viz/*``), plus ``"metadata"``
    (record name -> {key: value}) and ``"channels"`` (topic -> schema name, schema encoding,
    message encoding). ``topics`` restricts the decoding to those topics (a plan's cube and
    graph tables can hold millions of rows). With ``validate`` the whole file is first checked
    by :func:`validate_archive`, so a damaged file raises :class:`ArchiveCorruptError`.
    """
    path = Path(path)
    if validate:
        validate_archive(path)
    out: dict[str, Any] = {}
    channels: dict[str, dict[str, str]] = {}
    rows: dict[str, list[tuple[int, int, Any]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(
            f,
            validate_crcs=True,
            decoder_factories=[_JsonDecoderFactory(), ProtobufDecoderFactory()],
        )
        wanted = None if topics is None else list(topics)
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=wanted, log_time_order=False
        ):
            channels.setdefault(
                channel.topic,
                {
                    "schema_name": schema.name if schema else "",
                    "schema_encoding": schema.encoding if schema else "",
                    "message_encoding": channel.message_encoding,
                },
            )
            rows.setdefault(channel.topic, []).append((message.sequence, message.log_time, decoded))
        out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        summary = reader.get_summary()
        if summary is not None:
            for ch in summary.channels.values():
                sch = summary.schemas.get(ch.schema_id)
                channels.setdefault(
                    ch.topic,
                    {
                        "schema_name": sch.name if sch else "",
                        "schema_encoding": sch.encoding if sch else "",
                        "message_encoding": ch.message_encoding,
                    },
                )
    for topic, items in rows.items():
        items.sort(key=lambda r: (r[0], r[1]))
        out[topic] = [r[2] for r in items]
    for topic in channels:
        if wanted is None or topic in wanted:
            out.setdefault(topic, [])
    out["channels"] = channels
    return out


def validate_archive(path: Path) -> dict[str, int]:
    """Read every byte of the archive and check it; return the message count per topic.

    Checks the magic at both ends, every chunk's CRC (over its decompressed records), the data
    section CRC (everything before the DataEnd record), the summary CRC (summary section and
    footer fields), that the footer ends the file, and that the summary's statistics agree with
    the messages found. Any failure raises :class:`ArchiveCorruptError`.
    """
    path = Path(path)
    try:
        size = os.path.getsize(path)
        counts, footer, stats = _scan(path, size)
        _check_summary_crc(path, size, footer)
        if stats is None:
            raise ArchiveCorruptError(path, "no statistics record in the summary")
        found = {k: v for k, v in counts.items() if v}
        if (
            stats.message_count != sum(found.values())
            or dict(stats.channel_message_counts) != found
        ):
            raise ArchiveCorruptError(path, "summary statistics disagree with the messages")
        return _topic_counts(path, counts)
    except (ArchiveCorruptError, FileNotFoundError):
        raise
    except Exception as exc:  # the mcap reader raises many kinds on garbled input
        raise ArchiveCorruptError(path, f"{type(exc).__name__}: {exc}") from exc


def _scan(path: Path, size: int) -> tuple[Counter[int], Footer, Statistics | None]:
    counts: Counter[int] = Counter()
    footer: Footer | None = None
    stats: Statistics | None = None
    data_end: DataEnd | None = None
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True, record_size_limit=size)
        for record in reader.records:
            if isinstance(record, Message):
                if data_end is not None:
                    raise ArchiveCorruptError(path, "message after the data section")
                counts[record.channel_id] += 1
            elif isinstance(record, DataEnd):
                if data_end is not None:
                    raise ArchiveCorruptError(path, "two DataEnd records")
                data_end = record
            elif isinstance(record, Statistics):
                stats = record
            elif isinstance(record, Footer):
                footer = record
            elif isinstance(record, Chunk):  # pragma: no cover - chunks are broken up
                raise ArchiveCorruptError(path, "unexpected raw chunk")
        if f.tell() != size:
            raise ArchiveCorruptError(path, "data after the closing magic")
    if data_end is None or data_end.data_section_crc == 0:
        raise ArchiveCorruptError(path, "missing DataEnd record or data section CRC")
    if footer is None or footer.summary_crc == 0:
        raise ArchiveCorruptError(path, "missing footer or summary CRC")
    return counts, footer, stats


def _check_summary_crc(path: Path, size: int, footer: Footer) -> None:
    footer_at = size - _MAGIC_BYTES - _FOOTER_BYTES
    start = footer.summary_start
    if not 0 < start <= footer_at:
        raise ArchiveCorruptError(path, "summary start out of range")
    crc = 0
    with open(path, "rb") as f:
        f.seek(start)
        remaining = footer_at - start
        while remaining:
            block = f.read(min(remaining, 1 << 20))
            if not block:
                raise ArchiveCorruptError(path, "truncated summary")
            crc = zlib.crc32(block, crc)
            remaining -= len(block)
    crc = zlib.crc32(
        struct.pack(
            "<BQQQ", Opcode.FOOTER, 8 + 8 + 4, footer.summary_start, footer.summary_offset_start
        ),
        crc,
    )
    if crc != footer.summary_crc:
        raise ArchiveCorruptError(path, "summary CRC mismatch")


def _topic_counts(path: Path, by_id: Counter[int]) -> dict[str, int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise ArchiveCorruptError(path, "no summary section")
    return {ch.topic: by_id.get(cid, 0) for cid, ch in summary.channels.items()}
