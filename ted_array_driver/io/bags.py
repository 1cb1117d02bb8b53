"""rosbag2 bags of the TED array topics, written and read with rosbags (no rosbag2 needed).

Two things, shared by the ``record`` executable and the offline tools (``calibrate``); the
typestores both use come from :mod:`ted_array_driver.io.typestore`:

- :class:`BagWriterThread`: a rosbags :class:`~rosbags.rosbag2.Writer` owned by one thread
  and fed through a queue, so that a slow disk never blocks the thread that receives the
  messages. It flushes the storage file periodically, so that a recording cut off by
  SIGKILL keeps what was written up to the last flush (see the class docstring).
- :func:`read_messages`: (topic, timestamp_ns, message) from a bag of either storage, with
  every failure turned into one :class:`BagError` with a clear message.

Bags are rosbag2 version 9 (the metadata version Jazzy's rosbag2 writes and reads), CDR
serialized, mcap (Jazzy's default) or sqlite3 storage.
"""

from __future__ import annotations

import queue
import shutil
import sqlite3
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys.store import Typestore

from ted_array_driver.core.errors import BagError
from ted_array_driver.io.typestore import message_definition

Storage = Literal['mcap', 'sqlite3']
STORAGES: tuple[Storage, ...] = ('mcap', 'sqlite3')
DEFAULT_STORAGE: Storage = 'mcap'

# rosbag2 metadata version: 9 is what Jazzy's rosbag2 writes (and the newest it reads).
BAG_VERSION: Literal[9] = 9

# Storage file suffix of each storage, as rosbag2 names them.
_SUFFIXES: dict[Storage, str] = {'mcap': '.mcap', 'sqlite3': '.db3'}
_PLUGINS: dict[Storage, StoragePlugin] = {
    'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


class BagMessage(NamedTuple):
    """One message read from a bag (unpacks as ``topic, timestamp_ns, message``)."""

    topic: str
    # Receive time of the message, ns since the epoch (what rosbag2 records).
    timestamp_ns: int
    # The deserialized message: a rosbags dataclass with the .msg fields as attributes.
    message: object



# --- writing ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class TopicSpec:
    """A topic to record: its name, message type and the QoS its publishers offer."""

    name: str
    msgtype: str
    # Stored in the bag's metadata, so that ``ros2 bag play`` republishes with them.
    offered_qos: tuple[Qos, ...] = ()


@dataclass(frozen=True)
class TopicCount:
    """What happened to one topic's messages during a recording."""

    topic: str
    msgtype: str
    # Handed to the writer (put).
    received: int
    # Written to the bag.
    written: int
    # Not written: the queue was full, or writing had failed.
    dropped: int


@dataclass(frozen=True)
class WriteSummary:
    """The result of a closed recording."""

    path: Path
    storage: Storage
    topics: tuple[TopicCount, ...]
    # The largest number of messages waiting in the queue at any time.
    max_queued: int
    # Timestamps of the first and last message written, ns (0, 0 without messages).
    first_ns: int
    last_ns: int

    @property
    def written(self) -> int:
        return sum(t.written for t in self.topics)

    @property
    def dropped(self) -> int:
        return sum(t.dropped for t in self.topics)

    @property
    def duration_s(self) -> float:
        return (self.last_ns - self.first_ns) * 1e-9


@dataclass
class _Stats:
    received: list[int]
    written: list[int]
    dropped: list[int]
    max_queued: int = 0
    first_ns: int = 0
    last_ns: int = 0
    queued: int = 0


class _Message(NamedTuple):
    topic_index: int
    timestamp_ns: int
    data: bytes | memoryview


@dataclass(frozen=True)
class _Sync:
    done: threading.Event


@dataclass(frozen=True)
class _Stop:
    pass


_Item = _Message | _Sync | _Stop


class BagWriterThread:
    """A rosbag2 bag written by its own thread from a queue of serialized messages.

    The producer (an executor callback) calls :meth:`put`, which never blocks: a message
    that finds the queue full is counted as dropped instead (with the default queue of
    20,000 messages, that takes minutes of a stalled disk at the driver's rates). The thread
    owns the rosbags writer for its whole life (sqlite3 connections are bound to the thread
    that opens them): it opens the bag in :meth:`start`, writes, and closes it in
    :meth:`close`, which writes metadata.yaml and finalises the mcap summary and footer.

    Crash safety: every ``flush_period_s`` the thread makes what it has written durable
    against a killed process (not against a power loss: no fsync). For mcap it closes the
    open chunk (rosbags buffers up to 1 MiB per chunk in memory otherwise) and flushes the
    file; for sqlite3 it commits the transaction (rosbags commits only at close otherwise).
    A SIGKILLed recording thus keeps all but the last ``flush_period_s`` of messages, but
    has no metadata.yaml, and its mcap file no summary and no footer: rosbags cannot open
    it (:func:`read_messages` raises :class:`BagError` saying it is incomplete); the mcap
    library's non-seeking reader and sqlite3 itself read the messages, and ``ros2 bag
    reindex`` rebuilds the metadata. The flushing reaches into rosbags' storage writers
    (``McapWriter.close_chunk``, ``Sqlite3Writer.conn``); with a rosbags whose internals
    differ it is skipped, and a killed bag keeps less.
    """

    def __init__(
        self,
        path: Path | str,
        storage: Storage,
        topics: Sequence[TopicSpec],
        typestore: Typestore,
        *,
        queue_size: int = 20_000,
        flush_period_s: float = 1.0,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        if storage not in STORAGES:
            msg = f'unknown storage {storage!r}: expected one of {", ".join(STORAGES)}'
            raise BagError(msg)
        if not topics:
            msg = 'no topics to record'
            raise BagError(msg)
        if queue_size < 1 or flush_period_s <= 0.0:
            msg = 'queue_size must be at least 1 and flush_period_s positive'
            raise BagError(msg)
        self.path = Path(path)
        self.storage: Storage = storage
        self.topics = tuple(topics)
        self._typestore = typestore
        self._flush_period_s = flush_period_s
        self._custom_data = dict(custom_data or {})
        self._queue: queue.Queue[_Item] = queue.Queue(maxsize=queue_size)
        n = len(self.topics)
        self._stats = _Stats([0] * n, [0] * n, [0] * n)
        self._lock = threading.Lock()
        self._opened = threading.Event()
        self._failure: BagError | None = None
        self._thread = threading.Thread(target=self._run, name='bag-writer', daemon=True)
        self._closed = False

    @property
    def received_count(self) -> int:
        """Messages handed to :meth:`put` so far, all topics."""
        return sum(self._stats.received)

    @property
    def dropped_count(self) -> int:
        """Messages :meth:`put` could not queue so far, all topics."""
        return sum(self._stats.dropped)

    @property
    def failure(self) -> BagError | None:
        """The error that stopped the writing thread, if one did."""
        return self._failure

    def start(self) -> None:
        """Create the bag and start the writing thread; return once the bag is open.

        Raises:
            BagError: the bag cannot be created (the path exists, a type is unknown, ...);
                nothing is left on disk then.

        """
        for spec in self.topics:
            message_definition(self._typestore, spec.msgtype)
        if self.path.exists() or self.path.is_symlink():
            msg = f'output {self.path} exists already; choose a new directory'
            raise BagError(msg)
        self._thread.start()
        self._opened.wait()
        if self._failure is not None:
            self._thread.join()
            raise self._failure

    def put(self, index: int, timestamp_ns: int, data: bytes | memoryview) -> bool:
        """Queue one serialized (CDR) message of ``topics[index]``; never block.

        Call it from one thread (the executor's). Return False when the message was
        dropped (queue full, or the writer failed).
        """
        stats = self._stats
        stats.received[index] += 1
        if self._failure is not None:
            stats.dropped[index] += 1
            return False
        try:
            self._queue.put_nowait(_Message(index, timestamp_ns, data))
        except queue.Full:
            stats.dropped[index] += 1
            return False
        with self._lock:
            stats.queued += 1
            stats.max_queued = max(stats.max_queued, stats.queued)
        return True

    def sync(self, timeout_s: float | None = None) -> bool:
        """Wait until everything queued so far is written and flushed; False on timeout."""
        done = threading.Event()
        if self._failure is not None or not self._thread.is_alive():
            return False
        self._queue.put(_Sync(done))
        return done.wait(timeout_s)

    def close(self) -> WriteSummary:
        """Write what is queued, close the bag (metadata.yaml, mcap footer), stop the thread.

        Raises:
            BagError: writing or closing failed (the summary counts are then in the message).

        """
        if not self._closed:
            self._closed = True
            if self._thread.is_alive():
                self._queue.put(_Stop())
            if self._thread.ident is not None:
                self._thread.join()
        summary = self._summary()
        if self._failure is not None:
            msg = (f'{self._failure} ({summary.written} messages written, '
                   f'{summary.dropped} dropped)')
            raise BagError(msg) from self._failure
        return summary

    def _summary(self) -> WriteSummary:
        stats = self._stats
        counts = tuple(
            # Once closed, whatever was received and not written is lost.
            TopicCount(spec.name, spec.msgtype, stats.received[i], stats.written[i],
                       stats.received[i] - stats.written[i] if self._closed
                       else stats.dropped[i])
            for i, spec in enumerate(self.topics))
        return WriteSummary(self.path, self.storage, counts, stats.max_queued,
                            stats.first_ns, stats.last_ns)

    def _fail(self, message: str, err: BaseException | None) -> None:
        failure = BagError(message)
        failure.__cause__ = err
        self._failure = failure

    def _run(self) -> None:
        writer: Writer | None = None
        created = False
        try:
            writer = Writer(self.path, version=BAG_VERSION,
                            storage_plugin=_PLUGINS[self.storage])
            writer.open()
            created = True
            connections = self._add_connections(writer)
        except Exception as err:  # noqa: BLE001 - start() must get an answer, whatever fails
            if writer is not None:
                with suppress(Exception):
                    writer.abort()
            if created:
                shutil.rmtree(self.path, ignore_errors=True)  # nothing half-written
            self._fail(f'cannot create bag {self.path}: {err}', err)
            self._opened.set()
            return
        self._opened.set()
        try:
            self._write_loop(writer, connections)
            writer.close()
        except Exception as err:  # noqa: BLE001 - any failure must end as a BagError
            with suppress(Exception):
                writer.abort()
            self._fail(f'writing bag {self.path} failed: {err}', err)
            self._drain_after_failure()

    def _add_connections(self, writer: Writer) -> list[Connection]:
        for key, value in self._custom_data.items():
            writer.set_custom_data(key, value)
        connections = [
            writer.add_connection(spec.name, spec.msgtype, typestore=self._typestore,
                                  offered_qos_profiles=list(spec.offered_qos))
            for spec in self.topics]
        _flush_storage(writer)  # the schemas and topics, even if no message ever arrives
        return connections

    def _write_loop(self, writer: Writer, connections: list[Connection]) -> None:
        stats = self._stats
        next_flush = time.monotonic() + self._flush_period_s
        dirty = False
        while True:
            try:
                item: _Item | None = self._queue.get(
                    timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = None
            if isinstance(item, _Stop):
                return
            if isinstance(item, _Message):
                writer.write(connections[item.topic_index], item.timestamp_ns, item.data)
                stats.written[item.topic_index] += 1
                stats.first_ns = min(stats.first_ns or item.timestamp_ns, item.timestamp_ns)
                stats.last_ns = max(stats.last_ns, item.timestamp_ns)
                with self._lock:
                    stats.queued -= 1
                dirty = True
            if isinstance(item, _Sync) or time.monotonic() >= next_flush:
                if dirty:
                    _flush_storage(writer)
                    dirty = False
                next_flush = time.monotonic() + self._flush_period_s
            if isinstance(item, _Sync):
                item.done.set()

    def _drain_after_failure(self) -> None:
        # Count what can no longer be written and release anyone waiting in sync().
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if isinstance(item, _Sync):
                item.done.set()
            elif isinstance(item, _Message):
                self._stats.dropped[item.topic_index] += 1


def _flush_storage(writer: Writer) -> None:
    """Make what ``writer`` wrote so far survive the process being killed (no fsync)."""
    storage = writer.storage
    if isinstance(storage, McapWriter):
        chunk = getattr(storage, 'chunk', None)
        close_chunk = getattr(storage, 'close_chunk', None)
        if chunk is not None and getattr(chunk, 'msgs', None) and callable(close_chunk):
            close_chunk()
        storage.bio.flush()
    elif isinstance(storage, Sqlite3Writer):
        conn = getattr(storage, 'conn', None)
        if isinstance(conn, sqlite3.Connection):
            conn.commit()


# --- reading ---------------------------------------------------------------------------------


def bag_directory(bag_path: Path | str) -> Path:
    """Return the bag directory of ``bag_path`` (the directory, or a storage file in it).

    Raises:
        BagError: missing path, not a bag, or a bag without metadata.yaml (cut off).

    """
    path = Path(bag_path)
    if not path.exists():
        msg = f'no bag at {path}: no such file or directory'
        raise BagError(msg)
    if path.is_file():
        if path.suffix in _SUFFIXES.values() and (path.parent / 'metadata.yaml').is_file():
            return path.parent
        msg = (f'{path} is not a rosbag2 bag: expected a bag directory '
               '(with metadata.yaml and a .mcap or .db3 file)')
        raise BagError(msg)
    if not (path / 'metadata.yaml').is_file():
        storage_files = sorted(p.name for s in _SUFFIXES.values() for p in path.glob(f'*{s}'))
        if storage_files:
            msg = (f'bag {path} is incomplete: it has {", ".join(storage_files)} but no '
                   'metadata.yaml, so its recording was cut off before the bag was closed '
                   '(killed, or crashed); `ros2 bag reindex` can rebuild the metadata')
        else:
            msg = f'{path} is not a rosbag2 bag: it has no metadata.yaml'
        raise BagError(msg)
    return path


def read_messages(
    bag_path: Path | str, topics: Iterable[str] | None = None,
) -> Iterator[BagMessage]:
    """Yield the messages of ``topics`` (all topics if None) in timestamp order.

    Works for mcap and sqlite3 bags. The messages are deserialized with the definitions the
    bag carries (rosbags dataclasses with the .msg fields as attributes). Topic names are
    matched as the bag stores them (fully qualified); a relative name ``readings`` means
    ``/readings``. The timestamp is the one the recorder stored: the receive time for
    rosbag2 and ``record``.

    This is a generator: nothing is opened, and no error raised, before the first ``next``.

    Raises:
        BagError: the path is missing, is not a bag, is incomplete (no metadata.yaml: a cut
            off recording), is truncated or corrupt (also while iterating), or lacks some of
            ``topics`` (named in the message, with the topics the bag has).

    """
    directory = bag_directory(bag_path)
    wanted = None if topics is None else list(dict.fromkeys(_absolute(t) for t in topics))
    # A damaged file can make any step of rosbags' parsers fail (its ReaderError, but also
    # struct, apsw, overflow or serde errors): each of them means the bag is corrupt.
    try:
        reader = AnyReader([directory])
        reader.open()
    except Exception as err:  # noqa: BLE001 - see above
        raise _corrupt(directory, err) from err
    try:
        connections = reader.connections
        if wanted is not None:
            present = {c.topic for c in connections}
            missing = [t for t in wanted if t not in present]
            if missing:
                have = ', '.join(sorted(present)) or 'none'
                msg = (f'bag {directory} has no topic {", ".join(missing)} '
                       f'(its topics: {have})')
                raise BagError(msg)
            connections = [c for c in connections if c.topic in wanted]
        if not connections:
            return
        try:
            for connection, timestamp_ns, raw in reader.messages(connections=connections):
                yield BagMessage(connection.topic, timestamp_ns,
                                 reader.deserialize(raw, connection.msgtype))
        except Exception as err:  # noqa: BLE001 - see above
            raise _corrupt(directory, err) from err
    finally:
        with suppress(Exception):
            reader.close()


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else f'/{topic}'


def _corrupt(directory: Path, err: BaseException) -> BagError:
    detail = str(err).strip() or type(err).__name__
    return BagError(f'bag {directory} is truncated or corrupt: {detail}')

