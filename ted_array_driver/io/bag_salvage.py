"""Reading a cut off bag past rosbags: mcap up to its truncation, sqlite3 with sqlite3 itself.

A recording killed before the bag was closed has no metadata.yaml, and its mcap file no
footer; rosbags refuses both. :func:`salvage` reads the storage files directly and hands every
message of the wanted topics to a :class:`MessageSink`, saying what it recovered.
"""

from __future__ import annotations

import contextlib
import shutil
import sqlite3
import tempfile
import urllib.parse
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Protocol

from ted_array_driver.core.errors import BagError
from ted_array_driver.io.typestore import make_typestore, typestore_from_definition

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_SQLITE_MAGIC = b'SQLite format 3\x00'


class ProgressReporter(Protocol):
    """What the readers report their progress to (the calibrate tool's bar, or nothing)."""

    def start(self, label: str, total: float | None, unit: str) -> None: ...

    def update(self, done: float) -> None: ...

    def finish(self, done: float) -> None: ...


class NoProgress:
    """A :class:`ProgressReporter` that reports nothing."""

    def start(self, label: str, total: float | None, unit: str) -> None:
        """Do nothing."""

    def update(self, done: float) -> None:
        """Do nothing."""

    def finish(self, done: float) -> None:
        """Do nothing."""


class MessageSink(Protocol):
    """Where the readers put the deserialized messages of the wanted topics."""

    @property
    def topics(self) -> tuple[str, ...]: ...

    @property
    def messages(self) -> int: ...

    def add(self, topic: str, message: Any) -> None: ...

    def counts(self) -> str:
        """Say how many messages of each topic it holds, for notes."""
        ...


def one_line(text: str) -> str:
    """Return ``text`` with every run of white space one blank (for one-line messages)."""
    return ' '.join(str(text).split())


class _Damaged(Exception):
    """A storage file damaged past some point (a salvage keeps what came before)."""


class _Types:
    """Message definitions of a bag (mcap schemas, sqlite3 message_definitions).

    A type the bag defines is decoded with its own definition (a bag recorded with an
    earlier BoardReadings decodes as it was written); others with the installed interfaces.
    """

    def __init__(self) -> None:
        self._stores: dict[str, Any] = {}
        self._installed: Any = None

    def define(self, msgtype: str, encoding: str, text: str) -> None:
        if msgtype in self._stores or encoding != 'ros2msg' or not text.strip():
            return
        store = typestore_from_definition(msgtype, text)
        if store is not None:    # else the installed definition is the fallback
            self._stores[msgtype] = store

    def decode(self, data: bytes | memoryview, msgtype: str) -> Any:
        store = self._stores.get(msgtype)
        if store is None:
            if self._installed is None:
                self._installed = make_typestore()
            store = self._installed
        return store.deserialize_cdr(bytes(data), msgtype)


def missing_topics(path: Path, wanted: Sequence[str], present: Iterable[str]) -> BagError:
    have = sorted(set(present))
    missing = [t for t in wanted if t not in have]
    msg = (f'bag {path} has no topic {", ".join(missing)} '
           f'(its topics: {", ".join(have) or "none"})')
    return BagError(msg)


def file_kind(path: Path) -> str | None:
    """Return 'mcap' or 'sqlite3' from a file's magic bytes, None for anything else."""
    try:
        with path.open('rb') as stream:
            head = stream.read(16)
    except OSError as exc:
        raise BagError(f'cannot read {path}: {exc.strerror or exc}') from exc
    if head.startswith(_MCAP_MAGIC):
        return 'mcap'
    if head.startswith(_SQLITE_MAGIC):
        return 'sqlite3'
    return None


def salvage(files: Sequence[Path], sink: MessageSink, progress: ProgressReporter,
             why: str) -> tuple[str, bool]:
    """Read storage files directly; return (the note for stderr, truncated).

    The files of a split bag are read one after the other; the topics must be in one of
    them at least.
    """
    truncated = False
    details = []
    seen: set[str] = set()
    for file in files:
        kind = file_kind(file)
        if kind == 'mcap':
            cut, detail = _read_mcap_stream(file, sink, progress, seen)
        elif kind == 'sqlite3':
            cut, detail = False, _read_sqlite3(file, sink, progress, seen)
        else:
            raise BagError(f'bag {file} is truncated or corrupt: not an mcap or sqlite3 file')
        truncated |= cut
        details.append(detail)
    where = ', '.join(str(f) for f in files)
    if any(topic not in seen for topic in sink.topics):
        error = missing_topics(Path(where), sink.topics, seen)
        raise BagError(f'{error} ({"; ".join(details)})') if truncated else error
    counts = f'recovered {sink.messages} messages ({sink.counts()})'
    return f'{where}: {why}; {"; ".join(details)}; {counts}', truncated


def _read_mcap_stream(path: Path, sink: MessageSink, progress: ProgressReporter,
                      seen: set[str]) -> tuple[bool, str]:
    """Stream an mcap file up to its end or its truncation; return (truncated, detail).

    Adds the topics of the channels met to ``seen``.
    """
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader

    types = _Types()
    size = path.stat().st_size
    wanted = set(sink.topics)
    channels: set[str] = set()
    truncated, damage = False, ''
    progress.start('reading mcap', size, 'bytes')
    with path.open('rb') as stream:
        try:
            reader = NonSeekingReader(stream, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                progress.update(stream.tell())
                channels.add(channel.topic)
                if channel.topic not in wanted:
                    continue
                if schema is None or not schema.name:
                    raise BagError(f'bag {path}: channel {channel.topic} has no schema')
                types.define(schema.name, schema.encoding, schema.data.decode('utf-8', 'replace'))
                try:
                    decoded = types.decode(message.data, schema.name)
                except BagError:
                    raise   # the installed interfaces are missing: not a damaged bag
                except Exception as err:  # noqa: BLE001 - a message that does not decode
                    raise _Damaged(f'a {channel.topic} message does not decode as '
                                   f'{schema.name}: {one_line(str(err))}') from err
                sink.add(channel.topic, decoded)
        except EndOfFile:
            truncated = True
        except _Damaged as err:
            truncated, damage = True, str(err)
        except BagError:
            raise   # a topic of the wrong type, a malformed message: not salvageable
        except Exception as err:  # noqa: BLE001 - any damage ends the salvage at that point
            truncated, damage = True, one_line(f'{type(err).__name__}: {err}')
        position = stream.tell()
    progress.finish(position)
    seen.update(channels)
    if truncated and not channels:
        raise BagError(f'bag {path} is truncated or corrupt: no complete message in it'
                       + (f' ({damage})' if damage else ''))
    if not truncated:
        return False, 'read to its end with the mcap library'
    cause = f'damaged ({damage})' if damage else 'the file ends before its footer'
    return True, (f'truncated: {cause}; read {position / 1e6:.1f} of {size / 1e6:.1f} MB '
                  'with the mcap library')


def _read_sqlite3(path: Path, sink: MessageSink, progress: ProgressReporter,
                  seen: set[str]) -> str:
    """Read a rosbag2 sqlite3 file with sqlite3 itself; return a detail for the note."""
    try:
        return _query_sqlite3(path, sink, progress, seen)
    except sqlite3.OperationalError as err:
        journal = path.with_name(path.name + '-journal')
        if not journal.exists():
            raise BagError(f'bag {path} is truncated or corrupt: {err}') from err
    # A hot journal: a transaction was cut off. Rolling it back needs write access; do it
    # on a copy, never on the user's bag.
    with tempfile.TemporaryDirectory(prefix='calibrate-') as tmp:
        copy = Path(tmp) / path.name
        shutil.copyfile(path, copy)
        shutil.copyfile(journal, copy.with_name(copy.name + '-journal'))
        try:
            return _query_sqlite3(copy, sink, progress, seen, read_only=False) + (
                ' (after rolling back a cut off transaction on a copy)')
        except sqlite3.Error as err:
            raise BagError(f'bag {path} is truncated or corrupt: {err}') from err


def _query_sqlite3(path: Path, sink: MessageSink, progress: ProgressReporter, seen: set[str],
                   read_only: bool = True) -> str:
    mode = 'ro' if read_only else 'rw'
    uri = f'file:{urllib.parse.quote(str(path.resolve()))}?mode={mode}'
    try:
        connection = sqlite3.connect(uri, uri=True)
    except sqlite3.Error as err:
        raise BagError(f'bag {path} is truncated or corrupt: {err}') from err
    types = _Types()
    try:
        tables = {row[0] for row in connection.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not {'topics', 'messages'} <= tables:
            raise BagError(f'bag {path} is truncated or corrupt: no topics and messages '
                           'tables (not a rosbag2 sqlite3 file)')
        topics = {str(name): (int(topic_id), str(msgtype)) for topic_id, name, msgtype in
                  connection.execute('SELECT id, name, type FROM topics')}
        seen.update(topics)
        wanted = [t for t in sink.topics if t in topics]
        if not wanted:
            return 'read 0 messages with sqlite3'
        if 'message_definitions' in tables:
            with contextlib.suppress(sqlite3.DatabaseError):
                for msgtype, encoding, text in connection.execute(
                        'SELECT topic_type, encoding, encoded_message_definition '
                        'FROM message_definitions'):
                    types.define(str(msgtype), str(encoding), str(text))
        ids = {topics[t][0]: (t, topics[t][1]) for t in wanted}
        marks = ', '.join('?' * len(ids))
        total = connection.execute(
            f'SELECT COUNT(*) FROM messages WHERE topic_id IN ({marks})',
            tuple(ids)).fetchone()[0]
        progress.start('reading sqlite3', int(total), 'msgs')
        count = 0
        # Insertion order (the primary key): no sort; the series are ordered afterwards.
        rows = connection.execute(
            f'SELECT topic_id, data FROM messages WHERE topic_id IN ({marks}) ORDER BY id',
            tuple(ids))
        for topic_id, data in rows:
            topic, msgtype = ids[int(topic_id)]
            try:
                message = types.decode(data, msgtype)
            except BagError:
                raise
            except Exception as err:  # noqa: BLE001 - a message that does not decode
                raise BagError(f'bag {path} is corrupt: a {topic} message does not decode '
                               f'as {msgtype} ({one_line(str(err))})') from err
            sink.add(topic, message)
            count += 1
            progress.update(count)
        progress.finish(count)
        return f'read {count} messages with sqlite3'
    except sqlite3.OperationalError:
        raise   # locked, or a hot journal: the caller decides
    except sqlite3.DatabaseError as err:   # not a database, malformed
        raise BagError(f'bag {path} is truncated or corrupt: {err}') from err
    finally:
        connection.close()
