# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""rosbag2 helpers on top of rosbags: open any bag robustly, find topics by type, write safely.

* :class:`BagSource` opens a rosbag2 given as a folder (with ``metadata.yaml``, or without it but
  holding one ``.mcap``/``.db3``) or as a single ``.mcap``/``.db3`` file. A truncated ``.mcap``
  (no footer or summary, as left by a killed recorder) is read by a salvaging scanner up to the
  last complete record. Read errors in the middle of a bag end the iteration and are recorded in
  :attr:`BagSource.problems` instead of raising, so callers process everything readable.
  Messages compressed one by one (rosbag2's ``compression_mode: message``, zstd) are decompressed
  here, one at a time, also when no ``metadata.yaml`` says so (a bare or truncated ``.mcap``): a
  corrupt one is a message that does not deserialise, not the end of the read.
* :func:`find_topic` picks a topic by message type (or checks a given one).
* :class:`SafeWriter` writes a new bag into a hidden temporary folder beside the target and renames
  it into place when closed — also when the caller is interrupted (Ctrl-C), keeping what was done;
  on any other error the partial bag is removed — so the target is either absent or a finalised
  bag.
"""

from __future__ import annotations

import functools
import os
import shutil
import struct
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from ihpe_ros.errors import BagError

__all__ = ['BagMessage', 'BagSource', 'SafeWriter', 'check_new_bag', 'find_topic',
           'jazzy_typestore', 'prepare_types']

_MCAP_MAGIC = b'\x89MCAP0\r\n'
#: The first bytes of a zstd frame. A CDR message starts with its encapsulation header
#: (``00 00`` or ``00 01``), so raw data starting with these is a compressed message.
_ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'


@functools.cache
def _zstd_decompressor() -> Callable[[bytes], bytes]:
    """The zstd frame decompressor of the zstd module rosbags itself uses (looked up once: a
    failed import is not cheap, and it runs for every compressed message)."""
    try:
        from compression import zstd  # Python 3.14
    except ImportError:
        try:
            from backports import zstd  # rosbags >= 0.11 on Python < 3.14
        except ImportError:
            import zstandard  # older rosbags

            return lambda data: zstandard.ZstdDecompressor().decompressobj().decompress(data)
    return zstd.decompress


def _zstd_decompress(data: bytes) -> bytes:
    """Decompress one zstd frame."""
    return _zstd_decompressor()(data)


def jazzy_typestore() -> Any:
    """The rosbags type store of ROS 2 Jazzy's standard messages."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def prepare_types(typestore: Any, msgtype: str) -> None:
    """Generate ``typestore``'s (de)serialisers of ``msgtype`` (and so of the types nested in it).

    rosbags generates them on first use, about 25 ms for a MarkerArray; done here, that cost
    falls in a replay's setup instead of on its first frame. Never raises: a type that cannot be
    generated (unknown, or a bag's own definition missing a nested type) is left to its first
    use, which reports it (a replay counts such frames as rejected).
    """
    try:
        if msgtype in typestore.fielddefs:
            typestore.get_msgdef(msgtype)
    except Exception:  # noqa: BLE001 - rosbags raises several types; the first use reports it
        pass


class BagMessage(NamedTuple):
    """One raw message: topic, type (``'pkg/msg/Name'``), log time (ns) and CDR bytes."""

    topic: str
    msgtype: str
    timestamp: int
    rawdata: bytes


def _bag_file_in(folder: Path) -> Path | None:
    files = sorted([*folder.glob('*.mcap'), *folder.glob('*.db3')])
    return files[0] if len(files) == 1 else None


class _McapSalvage:
    """Sequential MCAP scanner that stops quietly at the first incomplete record."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[str, str] = {}
        self.problems: list[str] = []
        self._data = path.read_bytes()
        if not self._data.startswith(_MCAP_MAGIC):
            raise BagError(f'{path} is not an MCAP file (bad magic)')
        self._channels: dict[int, tuple[str, str]] = {}
        self._schemas: dict[int, str] = {}
        for _ in self.messages():
            pass
        self.problems.clear()

    @staticmethod
    def _string(buf: bytes, pos: int) -> tuple[str, int]:
        (n,) = struct.unpack_from('<I', buf, pos)
        return buf[pos + 4:pos + 4 + n].decode('utf-8', 'replace'), pos + 4 + n

    def _records(self, buf: bytes, pos: int, end: int) -> Iterator[tuple[int, bytes]]:
        while pos + 9 <= end:
            op = buf[pos]
            (size,) = struct.unpack_from('<Q', buf, pos + 1)
            if pos + 9 + size > end:
                self.problems.append(f'{self.path}: record at byte {pos} is truncated; '
                                     f'stopped reading there')
                if op == 0x06:  # a cut chunk: its complete records are still readable
                    yield 0x106, buf[pos + 9:end]
                return
            yield op, buf[pos + 9:pos + 9 + size]
            pos += 9 + size

    def _handle(self, op: int, body: bytes) -> Iterator[BagMessage]:
        if op == 0x03:
            (sid,) = struct.unpack_from('<H', body, 0)
            name, _ = self._string(body, 2)
            self._schemas[sid] = name
        elif op == 0x04:
            cid, sid = struct.unpack_from('<HH', body, 0)
            topic, _ = self._string(body, 4)
            msgtype = self._schemas.get(sid, '')
            self._channels[cid] = (topic, msgtype)
            if msgtype:
                self.topics.setdefault(topic, msgtype)
        elif op == 0x05:
            cid, _, log_time, _ = struct.unpack_from('<HIQQ', body, 0)
            if cid in self._channels:
                topic, msgtype = self._channels[cid]
                yield BagMessage(topic, msgtype, log_time, bytes(body[22:]))
        elif op == 0x06:
            from rosbags.rosbag2.storage_mcap import decompress
            _, _, size, crc = struct.unpack_from('<QQQI', body, 0)
            compression, pos = self._string(body, 28)
            (n,) = struct.unpack_from('<Q', body, pos)
            raw = decompress(body[pos + 8:pos + 8 + n], compression, size, crc)
            for sub_op, sub_body in self._records(raw, 0, len(raw)):
                yield from self._handle(sub_op, sub_body)
        elif op == 0x106 and len(body) > 40:
            compression, pos = self._string(body, 28)
            if compression:
                self.problems.append(f'{self.path}: the last chunk is cut and {compression}-'
                                     f'compressed; its messages are lost')
                return
            records = body[pos + 8:]
            for sub_op, sub_body in self._records(records, 0, len(records)):
                yield from self._handle(sub_op, sub_body)

    def messages(self) -> Iterator[BagMessage]:
        buf = self._data
        pos = len(_MCAP_MAGIC)
        for op, body in self._records(buf, pos, len(buf)):
            if op == 0x0F or op == 0x02:  # data end / footer
                return
            try:
                yield from self._handle(op, body)
            except Exception as err:  # noqa: BLE001 - a corrupt chunk: skip it, keep scanning
                self.problems.append(f'{self.path}: skipped a corrupt record (op {op:#x}): '
                                     f'{err}')


def _bag_folder_reader(reader: Any) -> Any:
    """The rosbag2 folder reader inside an opened ``AnyReader`` of one bag, or None.

    (rosbags' ``AnyReader.readers[0]`` is a ``rosbag2.Reader`` whose ``storage`` reads the folder
    of ``metadata.yaml`` and its storage files; a bare ``.mcap``/``.db3`` has no such reader.)
    """
    bags = getattr(reader, 'readers', None)
    if not bags or len(bags) != 1:
        return None
    folder = getattr(bags[0], 'storage', None)
    return folder if hasattr(folder, 'metadata') and hasattr(folder, 'storages') else None


def _compressed_per_message(folder: Any) -> bool:
    """Whether a rosbag2 folder reader's metadata says ``compression_mode: message``."""
    return getattr(getattr(folder, 'metadata', None), 'compression_mode', None) == 'message'


class BagSource:
    """A readable rosbag2 (context manager).

    Parameters
    ----------
    path : str or Path
        A bag folder, or a ``.mcap`` / ``.db3`` file.

    Attributes
    ----------
    topics : dict of str to str
        Topic -> message type, e.g. ``'/camera/camera/depth/image_rect_raw'`` ->
        ``'sensor_msgs/msg/Image'``.
    problems : list of str
        What could not be read (filled while opening and iterating).
    salvaged : bool
        True when the bag was read by the truncated-MCAP scanner.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.topics: dict[str, str] = {}
        self.problems: list[str] = []
        self.salvaged = False
        self._reader: Any = None
        self._salvage: _McapSalvage | None = None
        self._typestore: Any = None
        #: Whether the bag's metadata says its messages are compressed one by one ...
        self._declared_compressed = False
        #: ... and then its storage readers, read directly (None: read through rosbags).
        self._compressed_storages: list | None = None

    def __enter__(self) -> BagSource:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _target(self) -> Path:
        path = self.path
        if not path.exists():
            raise BagError(f'bag {str(path)!r} does not exist')
        if path.is_dir() and not (path / 'metadata.yaml').exists():
            inner = _bag_file_in(path)
            if inner is None:
                raise BagError(f'{str(path)!r} is a folder without metadata.yaml and without a '
                               f'single .mcap or .db3 file; expected a rosbag2')
            self.problems.append(f'{path}: no metadata.yaml; reading {inner.name} directly')
            return inner
        if path.is_file() and path.suffix not in ('.mcap', '.db3'):
            raise BagError(f'{str(path)!r}: expected a rosbag2 folder, .mcap or .db3 file, got a '
                           f'{path.suffix or "suffix-less"} file')
        return path

    def open(self) -> None:
        """Open the bag; raises :class:`BagError` if nothing in it is readable."""
        from rosbags.highlevel import AnyReader

        target = self._target()
        try:
            reader = AnyReader([target], default_typestore=jazzy_typestore())
            reader.open()
        except Exception as err:  # noqa: BLE001 - rosbags raises several types
            mcap = target if target.suffix == '.mcap' else (
                _bag_file_in(target) if target.is_dir() else None)
            if mcap is None or mcap.suffix != '.mcap':
                raise BagError(f'cannot open bag {str(target)!r}: {err}') from err
            try:
                self._salvage = _McapSalvage(mcap)
            except (OSError, BagError, struct.error) as err2:
                raise BagError(f'cannot open bag {str(target)!r}: {err}; salvaging failed: '
                               f'{err2}') from err
            self.salvaged = True
            self.problems.append(f'{mcap}: {err}; reading it as a truncated MCAP file up to the '
                                 f'last complete record')
            self.topics = dict(self._salvage.topics)
            self._typestore = jazzy_typestore()
            return
        self._reader = reader
        self.topics = {c.topic: c.msgtype for c in reader.connections}
        folder = _bag_folder_reader(reader)
        self._declared_compressed = _compressed_per_message(folder)
        if self._declared_compressed:
            self._compressed_storages = getattr(folder, 'storages', None) or None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._compressed_storages = None
            self._reader = None

    def message_count(self, topic: str) -> int:
        """Messages on ``topic`` according to the bag's index (0 when unknown, e.g. salvaged)."""
        if self._reader is None:
            return 0
        return sum(c.msgcount for c in self._reader.connections if c.topic == topic)

    def _problem(self, text: str) -> None:
        """Record a problem once (a bag is often read more than once)."""
        if text not in self.problems:
            self.problems.append(text)

    def _plain(self, msg: BagMessage) -> BagMessage:
        """``msg`` with its data decompressed when it is a zstd frame (see the module doc)."""
        if not msg.rawdata.startswith(_ZSTD_MAGIC):
            return msg
        try:
            data = _zstd_decompress(msg.rawdata)
        except Exception as err:  # noqa: BLE001 - left as it is; deserialising it then fails
            self._problem(f'{self.path}: a message on {msg.topic} looks zstd-compressed but does '
                          f'not decompress: {err!r}')
            return msg
        if not self._declared_compressed:
            self._problem(f'{self.path}: messages are zstd-compressed one by one (compression '
                          f'mode "message") and were read without the metadata that says so; '
                          f'decompressed while reading')
        return msg._replace(rawdata=data)

    def messages(self, topics: set[str] | None = None) -> Iterator[BagMessage]:
        """Raw messages in time order, of ``topics`` (default: all); stops at a read error.

        The data of each is plain CDR: compressed messages are decompressed (see the module doc).
        """
        count = 0
        try:
            if self._salvage is not None:
                self._salvage.problems.clear()
                for msg in self._salvage.messages():
                    if topics is None or msg.topic in topics:
                        count += 1
                        yield self._plain(msg)
                for text in self._salvage.problems:
                    self._problem(text)
                return
            reader = self._reader
            if reader is None:
                raise BagError('bag is not open')
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            if not conns:
                return
            for topic, msgtype, timestamp, raw in self._raw_messages(conns):
                count += 1
                yield self._plain(BagMessage(topic, msgtype, timestamp, bytes(raw)))
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001 - keep what was read, report the rest
            self._problem(f'{self.path}: read error after {count} messages, the rest of the bag '
                          f'is skipped: {err!r}')

    def _raw_messages(self, conns: list) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, msgtype, timestamp, data)`` of the connections ``conns``, in time order.

        A rosbag2 whose messages are compressed one by one is read from its storage files
        directly, its messages still compressed: :meth:`_plain` then decompresses each, so that
        one corrupt message is one message that does not deserialise (the caller counts it)
        instead of an error inside rosbags' iterator that ends the whole read. Any other bag,
        or a rosbags version without these attributes, is read through ``reader.messages``.
        """
        storages = self._compressed_storages
        if storages is None:
            for conn, timestamp, raw in self._reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, timestamp, raw
            return
        wanted = {(c.topic, c.msgtype) for c in conns}
        for storage in storages:      # (the files of a split bag follow each other in time)
            own = [c for c in storage.connections if (c.topic, c.msgtype) in wanted]
            if own:
                for conn, timestamp, raw in storage.messages(own, None, None):
                    yield conn.topic, conn.msgtype, timestamp, raw

    def prepare(self, msgtype: str) -> None:
        """Generate the deserialiser of ``msgtype`` now (:func:`prepare_types`)."""
        reader = self._reader
        store = getattr(reader, 'typestore', None) if reader is not None else self._typestore
        if store is not None:
            prepare_types(store, msgtype)

    def deserialize(self, msg: BagMessage) -> Any:
        """Deserialise a raw message (raises on corrupt data; callers count that)."""
        if self._reader is not None:
            return self._reader.deserialize(msg.rawdata, msg.msgtype)
        return self._typestore.deserialize_cdr(msg.rawdata, msg.msgtype)


def find_topic(topics: dict[str, str], msgtype: str, given: str | None = None,
               prefer: tuple[str, ...] = ()) -> str | None:
    """The topic of type ``msgtype``.

    Parameters
    ----------
    topics : dict of str to str
        Topic -> type, e.g. :attr:`BagSource.topics`.
    msgtype : str
        E.g. ``'sensor_msgs/msg/Image'``.
    given : str, optional
        A topic the user named: checked to exist and to have that type.
    prefer : tuple of str
        Substrings that rank topics when several have the type, the first the most important
        (``('depth', 'rect')``: a depth topic before a rectified colour one); compared without
        case; among equals the first topic (sorted) wins.

    Returns
    -------
    str or None
        None when no topic has the type (and none was given).
    """
    if given:
        if given not in topics:
            raise BagError(f'topic {given!r} is not in the bag; it has {sorted(topics)}')
        if topics[given] != msgtype:
            raise BagError(f'topic {given!r} has type {topics[given]!r}, expected {msgtype!r}')
        return given
    candidates = sorted(t for t, m in topics.items() if m == msgtype)
    if not candidates:
        return None
    wanted = [p.lower() for p in prefer]
    return max(candidates, key=lambda t: (tuple(p in t.lower() for p in wanted),
                                          -candidates.index(t)))


def check_new_bag(path: Path, storage: str) -> None:
    """Raise BagError unless a new bag can be written at ``path`` with ``storage``: the path
    must not exist, its folder must, and the storage be 'mcap' or 'sqlite3' (what
    :class:`SafeWriter` checks, for callers that want to know before any work)."""
    if path.exists():
        raise BagError(f'output bag {str(path)!r} exists already; choose a new path or remove it')
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'storage must be mcap or sqlite3, got {storage!r}')
    if not path.parent.exists():
        raise BagError(f'folder {str(path.parent)!r} of the output bag does not exist')


def compression_mode(storage: str) -> Any:
    """The rosbags ``CompressionMode`` of zstd for a storage: the mcap file's own chunk
    compression (what ``ros2 bag record -s mcap`` with a zstd preset writes, which every MCAP
    reader opens), each message for sqlite3 (which has none of its own)."""
    from rosbags.rosbag2 import CompressionMode

    return CompressionMode.STORAGE if storage == 'mcap' else CompressionMode.MESSAGE


class SafeWriter:
    """Write a new rosbag2 at ``path`` via a temporary folder, renamed into place on close.

    Parameters
    ----------
    path : str or Path
        Target bag folder; must not exist.
    storage : {'mcap', 'sqlite3'}
    typestore : rosbags Typestore, optional
        Default: :func:`jazzy_typestore`.
    compress : bool
        zstd compression: per chunk for mcap (readable by ``ros2 bag`` and Foxglove as is),
        per message for sqlite3.

    Use as a context manager; :meth:`add_topic` then :meth:`write`. On leaving the block
    normally or by ``KeyboardInterrupt`` (a user stopping a long replay keeps what was done), the
    bag is finalised and renamed to ``path``. On any other exception (a full disk, a bug) the
    partial bag is removed and ``path`` stays absent: it is never a bag that looks complete but
    is not.
    """

    def __init__(self, path: str | os.PathLike, storage: str = 'mcap',
                 typestore: Any = None, compress: bool = False) -> None:
        self.path = Path(path)
        check_new_bag(self.path, storage)
        self.storage = storage
        self.compress = bool(compress)
        self.typestore = typestore or jazzy_typestore()
        # The bag is written under its own name in a hidden folder beside the target, so that
        # the names rosbags records (metadata.yaml, and inside the storage file) are final.
        self.temp_parent = self.path.parent / f'.{self.path.name}.partial-{os.getpid()}'
        self.temp_path = self.temp_parent / self.path.name
        self.counts: dict[str, int] = {}
        self._writer: Any = None
        self._connections: dict[str, Any] = {}

    def __enter__(self) -> SafeWriter:
        from rosbags.rosbag2 import CompressionFormat, StoragePlugin, Writer

        if self.temp_parent.exists():
            shutil.rmtree(self.temp_parent)
        self.temp_parent.mkdir()
        plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
        self._writer = Writer(self.temp_path, version=8, storage_plugin=plugin)
        if self.compress:
            self._writer.set_compression(compression_mode(self.storage), CompressionFormat.ZSTD)
        self._writer.open()
        return self

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic before writing to it."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore)
            self.counts[topic] = 0
            prepare_types(self.typestore, msgtype)

    def write(self, topic: str, timestamp_ns: int, msg: Any) -> None:
        """Serialise ``msg`` (a rosbags message of the topic's type) at ``timestamp_ns``."""
        conn = self._connections[topic]
        self._writer.write(conn, int(timestamp_ns),
                           self.typestore.serialize_cdr(msg, conn.msgtype))
        self.counts[topic] += 1

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self.discard()

    def discard(self) -> None:
        """Close the writer and remove the partial bag; :attr:`path` is not created."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except Exception:  # noqa: BLE001 - the partial bag goes anyway
            pass
        shutil.rmtree(self.temp_parent, ignore_errors=True)

    def close(self) -> None:
        """Finalise the bag and move it to :attr:`path`."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except Exception as err:
            shutil.rmtree(self.temp_parent, ignore_errors=True)
            raise BagError(f'could not finalise output bag {str(self.path)!r}: {err}') from err
        if self.path.exists():
            raise BagError(f'output bag {str(self.path)!r} appeared while writing; the result '
                           f'is kept in {str(self.temp_path)!r}')
        os.replace(self.temp_path, self.path)
        self.temp_parent.rmdir()
