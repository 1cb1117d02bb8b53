"""``calibrate``: turn a calibration bag into the per-segment calibration file the driver loads.

    calibrate BAG -o CALIBRATION.yaml [--report DIR] [--allow-partial]
              [--readings-topic T] [--reference-topic T] [--namespace NS]
              [--tolerance-ms MS] [--progress | --no-progress]

BAG is a rosbag2 bag (mcap or sqlite3): its directory, or a bare ``.mcap`` / ``.db3`` file.
It must hold the driver's ``readings`` (ted_array_msgs/msg/BoardReadings, one per estimation
cycle) and ``reference_temperature`` (ted_array_msgs/msg/SegmentTemperatures: a thermocouple
on every SMA segment), recorded while the driver played the calibration excitation.

What it does:

1. Reads both topics (:func:`read_bag`). A bag whose recording was cut off (SIGKILL, crash:
   no metadata.yaml, an mcap file without its footer) is salvaged: mcap through the mcap
   library's non-seeking reader up to the truncation, sqlite3 through sqlite3 itself. A
   note on stderr says what was recovered.
2. Aligns every reading with the reference by header stamp (:func:`align`): the reference
   is interpolated linearly between the two neighbours of the reading's stamp; a reading
   whose nearest reference is further than the tolerance (15 ms), and which does not lie
   between two references at most three tolerances apart, is dropped, and counted.
   The samples are put on the driver's cycle grid (``cycle`` / ``rate_hz``), so that a
   missing message is a gap (invalid samples), not a shifted time axis.
3. Builds the :class:`~ted_array_driver.core.identification.Recording`, with the Peltier work
   ``Q = current_a * duty * seebeck_v`` per sample, and runs the identification (eq. 5 with
   the Peltier term, eq. 23).
4. Writes the calibration YAML atomically (:meth:`Calibration.save`) and, with ``--report``,
   the figures and ``summary.txt`` (:mod:`ted_array_driver.tools.report`).

Segments that cannot be fitted fail the whole calibration, naming them; ``--allow-partial``
keeps the seed values for them instead (method ``fallback`` in the file's quality record).

Exit codes: 0 written; 1 the output could not be written, or an unexpected error; 2 bad
input (missing path, not a bag, corrupt, a topic missing, no overlap in time, too little
excitation, ...), with a one-line message on stderr and no output file; 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import math
import shutil
import sqlite3
import sys
import tempfile
import time
import traceback
import urllib.parse
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt
import yaml

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.errors import BagError, CalibrationError, TedArrayError, UsageError
from ted_array_driver.core.estimation import seed_params
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import (
    FitFailure,
    FitMethod,
    Identification,
    IdentificationOptions,
    PeltierTerm,
    Recording,
    identify,
)
from ted_array_driver.io.bags import make_typestore, read_messages
from ted_array_driver.tools.cli import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    Parser,
    one_line,
)

PROG = 'calibrate'
READINGS_TYPE = 'ted_array_msgs/msg/BoardReadings'
REFERENCE_TYPE = 'ted_array_msgs/msg/SegmentTemperatures'
DEFAULT_READINGS_TOPIC = 'readings'
DEFAULT_REFERENCE_TOPIC = 'reference_temperature'
#: A reading is kept when the nearest reference is at most this far in time, ms.
DEFAULT_TOLERANCE_MS = 15.0
#: Readings stamped this much off their nominal period (cycle / rate_hz) draw a warning.
RATE_WARNING_FRACTION = 0.1
#: Above this fraction of cycles without a usable reading, warn: a steady-state window of
#: the identification needs every sample of its 2 s, so scattered losses cost windows
#: (at 3 % lost at random most of them are gone).
GAP_WARNING_FRACTION = 0.01

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_SQLITE_MAGIC = b'SQLite format 3\x00'
_STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}
# Per-segment fields of BoardReadings the tool uses (peltier_w, where a bag has it, is not:
# Q is computed from these, so that bags recorded before the field was added work alike).
_READING_FIELDS = ('seebeck_v', 'current_a', 'duty', 'joule_a2', 'valid')


class OutputError(TedArrayError):
    """The calibration was computed but a file could not be written (exit code 1)."""


# --- progress ----------------------------------------------------------------------------------


class Progress:
    """A one-line progress bar on a text stream, redrawn at most every ``interval_s``.

    Disabled (every method a no-op) when ``stream`` is None. ``total`` None draws a counter
    without a bar (a salvaged bag of unknown length).
    """

    def __init__(self, stream: TextIO | None, interval_s: float = 0.1, width: int = 28) -> None:
        self._stream = stream
        self._interval_s = interval_s
        self._width = width
        self._label = ''
        self._unit = ''
        self._total: float | None = None
        self._started = 0.0
        self._drawn = -math.inf
        self._active = False

    @property
    def enabled(self) -> bool:
        return self._stream is not None

    def start(self, label: str, total: float | None, unit: str) -> None:
        self._label, self._total, self._unit = label, total, unit
        self._started = time.monotonic()
        self._drawn = -math.inf
        self._active = self._stream is not None

    def update(self, done: float) -> None:
        if not self._active:
            return
        now = time.monotonic()
        if now - self._drawn >= self._interval_s:
            self._drawn = now
            self._draw(done, now)

    def finish(self, done: float) -> None:
        if self._active and self._stream is not None:
            self._draw(done, time.monotonic())
            self._stream.write('\n')
            self._stream.flush()
        self._active = False

    def note(self, text: str) -> None:
        """Write one line (a stage of the work) when enabled."""
        if self._stream is not None:
            self._stream.write(f'{PROG}: {text}\n')
            self._stream.flush()

    def _draw(self, done: float, now: float) -> None:
        assert self._stream is not None
        elapsed = max(now - self._started, 1e-9)
        if self._unit == 'bytes':
            count = f'{done / 1e6:.1f}' + (f'/{self._total / 1e6:.1f}' if self._total else '')
            count += ' MB'
        else:
            count = f'{int(done)}' + (f'/{int(self._total)}' if self._total else '')
            count += f' {self._unit}'
        if self._total:
            fraction = min(max(done / self._total, 0.0), 1.0)
            filled = int(round(fraction * self._width))
            bar = f' {fraction:6.1%} |{"#" * filled}{"." * (self._width - filled)}|'
        else:
            bar = ''
        self._stream.write(f'\r{self._label}{bar} {count} {elapsed:.1f} s')
        self._stream.flush()


# --- collecting messages -----------------------------------------------------------------------


def _stamp_ns(message: Any) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _check_type(topic: str, message: Any, expected: str) -> None:
    msgtype = getattr(type(message), '__msgtype__', None) or getattr(message, '__msgtype__', '')
    if msgtype != expected:
        msg = f'topic {topic} has type {msgtype or "unknown"}, expected {expected}'
        raise BagError(msg)


def _count_text(counts: dict[Any, int], show: Callable[[Any], str]) -> str:
    return ', '.join(f'{show(key)} ({count} messages)' for key, count in
                     sorted(counts.items(), key=lambda item: -item[1]))


class _ReadingsCollector:
    """Fields of the BoardReadings messages, appended as they are read."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.count = 0
        self.stamp_ns: list[int] = []
        self.cycle: list[int] = []
        self.heat_exchanger_c: list[float] = []
        self.arrays: dict[str, list[Any]] = {name: [] for name in _READING_FIELDS}
        self.shapes: dict[tuple[int, int], int] = {}
        self.rates: dict[float, int] = {}

    def add(self, message: Any) -> None:
        if self.count == 0:
            _check_type(self.topic, message, READINGS_TYPE)
        shape = (int(message.axes), int(message.segments_per_axis))
        self.shapes[shape] = self.shapes.get(shape, 0) + 1
        rate = float(message.rate_hz)
        self.rates[rate] = self.rates.get(rate, 0) + 1
        size = shape[0] * shape[1]
        for name, values in self.arrays.items():
            array = getattr(message, name)
            if len(array) != size:
                msg = (f'{self.topic} message of cycle {int(message.cycle)} has '
                       f'{len(array)} {name} values, expected {size} '
                       f'({shape[0]} axes x {shape[1]} segments)')
                raise BagError(msg)
            values.append(array)
        self.stamp_ns.append(_stamp_ns(message))
        self.cycle.append(int(message.cycle))
        self.heat_exchanger_c.append(float(message.heat_exchanger_c))
        self.count += 1


class _ReferenceCollector:
    """Fields of the SegmentTemperatures messages, appended as they are read."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.count = 0
        self.stamp_ns: list[int] = []
        self.temperature_c: list[Any] = []
        self.shapes: dict[tuple[int, int], int] = {}

    def add(self, message: Any) -> None:
        if self.count == 0:
            _check_type(self.topic, message, REFERENCE_TYPE)
        shape = (int(message.axes), int(message.segments_per_axis))
        self.shapes[shape] = self.shapes.get(shape, 0) + 1
        values = message.temperature_c
        if len(values) != shape[0] * shape[1]:
            msg = (f'{self.topic} message has {len(values)} temperature_c values, expected '
                   f'{shape[0] * shape[1]} ({shape[0]} axes x {shape[1]} segments)')
            raise BagError(msg)
        self.stamp_ns.append(_stamp_ns(message))
        self.temperature_c.append(values)
        self.count += 1


class _Sink:
    """Routes deserialized messages of the two topics to their collectors."""

    def __init__(self, readings_topic: str, reference_topic: str) -> None:
        self.readings = _ReadingsCollector(readings_topic)
        self.reference = _ReferenceCollector(reference_topic)

    @property
    def topics(self) -> tuple[str, str]:
        return (self.readings.topic, self.reference.topic)

    def add(self, topic: str, message: Any) -> None:
        if topic == self.readings.topic:
            self.readings.add(message)
        elif topic == self.reference.topic:
            self.reference.add(message)

    @property
    def messages(self) -> int:
        return self.readings.count + self.reference.count


# --- series ------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ReadingsSeries:
    """The readings of a bag, one row per distinct cycle, in cycle order.

    Attributes:
        stamp_ns: header stamps, ns, int64, shape (k,).
        cycle: driver cycle counters, int64, shape (k,), strictly increasing.
        rate_hz: the estimation rate the readings are at (``rate_hz`` of the messages).
        shape: the array shape of the messages.
        heat_exchanger_c: T_C, degC, shape (k,).
        seebeck_v, current_a, duty, joule_a2: per segment, shape (k, axes, segments).
        valid: the messages' valid flags, bool, shape (k, axes, segments).
        duplicates: messages dropped because their cycle was read already.

    """

    stamp_ns: IntArray
    cycle: IntArray
    rate_hz: float
    shape: ArrayShape
    heat_exchanger_c: FloatArray
    seebeck_v: FloatArray
    current_a: FloatArray
    duty: FloatArray
    joule_a2: FloatArray
    valid: BoolArray
    duplicates: int = 0

    @property
    def count(self) -> int:
        return int(self.cycle.shape[0])


@dataclass(frozen=True, eq=False)
class ReferenceSeries:
    """Reference temperatures, one row per distinct stamp, in stamp order.

    Attributes:
        stamp_ns: header stamps, ns, int64, shape (m,), strictly increasing.
        temperature_c: degC, shape (m, axes, segments); NaN = no value.
        duplicates: messages dropped because their stamp was read already.

    """

    stamp_ns: IntArray
    temperature_c: FloatArray
    duplicates: int = 0

    @property
    def count(self) -> int:
        return int(self.stamp_ns.shape[0])


def _single(what: str, counts: dict[Any, int], show: Callable[[Any], str]) -> Any:
    if len(counts) > 1:
        msg = f'{what} mixes {_count_text(counts, show)}: record one configuration per bag'
        raise BagError(msg)
    return next(iter(counts))


def _readings_series(collector: _ReadingsCollector) -> ReadingsSeries:
    topic = collector.topic
    axes, segments = _single(topic, collector.shapes, lambda s: f'{s[0]} x {s[1]} segments')
    try:
        shape = ArrayShape(axes, segments)
    except ValueError as exc:
        raise BagError(f'{topic}: invalid array shape: {exc}') from exc
    rate_hz = _single(topic, collector.rates, lambda r: f'rate_hz {r:g}')
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise BagError(f'{topic}: rate_hz must be finite and > 0, got {rate_hz:g}')
    cycle = np.asarray(collector.cycle, dtype=np.int64)
    # Cycle order, first of each cycle (a second recorder, or a replayed message).
    order = np.argsort(cycle, kind='stable')
    _, first = np.unique(cycle[order], return_index=True)
    keep = order[first]

    def stacked(name: str, dtype: type[np.generic]) -> Any:
        values = np.asarray(collector.arrays[name])
        return values[keep].reshape(len(keep), *shape.shape).astype(dtype)

    return ReadingsSeries(
        stamp_ns=np.asarray(collector.stamp_ns, dtype=np.int64)[keep], cycle=cycle[keep],
        rate_hz=rate_hz, shape=shape,
        heat_exchanger_c=np.asarray(collector.heat_exchanger_c, dtype=np.float64)[keep],
        seebeck_v=stacked('seebeck_v', np.float64), current_a=stacked('current_a', np.float64),
        duty=stacked('duty', np.float64), joule_a2=stacked('joule_a2', np.float64),
        valid=stacked('valid', np.bool_), duplicates=collector.count - len(keep))


def _reference_series(collector: _ReferenceCollector, shape: ArrayShape) -> ReferenceSeries:
    topic = collector.topic
    found = _single(topic, collector.shapes, lambda s: f'{s[0]} x {s[1]} segments')
    if found != shape.shape:
        msg = (f'{topic} is for {found[0]} x {found[1]} segments but the readings for '
               f'{shape.axes} x {shape.segments_per_axis}')
        raise BagError(msg)
    stamp = np.asarray(collector.stamp_ns, dtype=np.int64)
    order = np.argsort(stamp, kind='stable')
    _, first = np.unique(stamp[order], return_index=True)
    keep = order[first]
    values = np.asarray(collector.temperature_c, dtype=np.float64)[keep]
    return ReferenceSeries(stamp[keep], values.reshape(len(keep), *shape.shape),
                           collector.count - len(keep))


# --- reading bags ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BagData:
    """What :func:`read_bag` got from a bag.

    Attributes:
        readings, reference: the two topics' series.
        storage: 'mcap' or 'sqlite3'.
        salvaged: None when the bag was read normally, else why and how it was read past
            rosbags (a cut off recording) and what was recovered: one line for stderr.
        truncated: the storage file ends inside a record (data after it is lost).

    """

    readings: ReadingsSeries
    reference: ReferenceSeries
    storage: str
    salvaged: str | None = None
    truncated: bool = False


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
        from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

        store = get_typestore(Stores.EMPTY)
        try:
            store.register(get_types_from_msg(text, msgtype))
        except (TypesysError, ValueError, KeyError):
            return   # the installed definition is the fallback
        self._stores[msgtype] = store

    def decode(self, data: bytes | memoryview, msgtype: str) -> Any:
        store = self._stores.get(msgtype)
        if store is None:
            if self._installed is None:
                self._installed = make_typestore()
            store = self._installed
        return store.deserialize_cdr(bytes(data), msgtype)


def _absolute(topic: str, namespace: str = '') -> str:
    if topic.startswith('/'):
        return topic
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{prefix}/{topic}'


def _missing_topics(path: Path, wanted: Sequence[str], present: Iterable[str]) -> BagError:
    have = sorted(set(present))
    missing = [t for t in wanted if t not in have]
    msg = (f'bag {path} has no topic {", ".join(missing)} '
           f'(its topics: {", ".join(have) or "none"})')
    return BagError(msg)


def _metadata_total(directory: Path, topics: Sequence[str]) -> int | None:
    """Return the number of messages of ``topics`` metadata.yaml states, or None."""
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text('utf-8'))
        entries = info['rosbag2_bagfile_information']['topics_with_message_count']
        return sum(int(e['message_count']) for e in entries
                   if e['topic_metadata']['name'] in topics)
    except Exception:  # noqa: BLE001 - only for the progress bar: no total then
        return None


def _storage_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir()
                  if p.is_file() and p.suffix in _STORAGE_SUFFIXES)


def _file_kind(path: Path) -> str | None:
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


def read_bag(bag_path: Path | str, readings_topic: str, reference_topic: str,
             progress: Progress | None = None) -> BagData:
    """Read the readings and reference topics of a bag, salvaging a cut off recording.

    ``bag_path``: a bag directory, or a bare ``.mcap`` / ``.db3`` file (with or without the
    bag's metadata.yaml next to it). Topic names are absolute.

    Raises:
        BagError: missing path, not a bag, corrupt, a topic missing (named, with the topics
            the bag has), a topic of the wrong type, mixed array shapes or rates.

    """
    path = Path(bag_path)
    progress = progress or Progress(None)
    sink = _Sink(readings_topic, reference_topic)
    if not path.exists():
        raise BagError(f'no bag at {path}: no such file or directory')
    if path.is_file() and path.name == 'metadata.yaml':
        path = path.parent
    salvaged: str | None = None
    truncated = False
    if path.is_dir() or (path.parent / 'metadata.yaml').is_file():
        directory = path if path.is_dir() else path.parent
        if path.is_file() and path.suffix not in _STORAGE_SUFFIXES:
            raise BagError(f'{path} is not a rosbag2 bag: expected a bag directory '
                           '(with metadata.yaml and a .mcap or .db3 file)')
        files = _storage_files(directory)
        storage = _STORAGE_SUFFIXES[files[0].suffix] if files else 'mcap'
        if (directory / 'metadata.yaml').is_file():
            try:
                _read_rosbag2(directory, sink, progress)
            except BagError as err:
                # A missing topic has no cause; rosbags failing to parse the bag has one.
                if err.__cause__ is None or not files:
                    raise
                sink = _Sink(readings_topic, reference_topic)
                salvaged, truncated = _salvage(
                    files, sink, progress, f'rosbags cannot read it ({one_line(str(err))})')
        elif files:
            salvaged, truncated = _salvage(
                files, sink, progress, 'it has no metadata.yaml, so its recording was cut '
                'off before the bag was closed (killed, or crashed)')
        else:
            raise BagError(f'{path} is not a rosbag2 bag: it has no metadata.yaml')
    else:
        kind = _file_kind(path)
        if kind is None:
            if path.suffix in _STORAGE_SUFFIXES:
                raise BagError(f'bag {path} is truncated or corrupt: not an '
                               f'{_STORAGE_SUFFIXES[path.suffix]} file')
            raise BagError(f'{path} is not a rosbag2 bag: expected a bag directory '
                           '(with metadata.yaml and a .mcap or .db3 file) or a storage file')
        storage = kind
        salvaged, truncated = _salvage([path], sink, progress,
                                       'a bare storage file (no metadata.yaml)')
    if sink.readings.count == 0 or sink.reference.count == 0:
        empty = [t for t, c in ((readings_topic, sink.readings.count),
                                (reference_topic, sink.reference.count)) if c == 0]
        detail = f' ({salvaged})' if salvaged else ''
        raise BagError(f'bag {path} has no messages on {", ".join(empty)}{detail}')
    readings = _readings_series(sink.readings)
    reference = _reference_series(sink.reference, readings.shape)
    return BagData(readings, reference, storage, salvaged, truncated)


def _read_rosbag2(directory: Path, sink: _Sink, progress: Progress) -> None:
    topics = list(sink.topics)
    progress.start('reading bag', _metadata_total(directory, topics), 'msgs')
    count = 0
    try:
        for topic, _, message in read_messages(directory, topics):
            sink.add(topic, message)
            count += 1
            progress.update(count)
    finally:
        progress.finish(count)


def _salvage(files: Sequence[Path], sink: _Sink, progress: Progress,
             why: str) -> tuple[str, bool]:
    """Read storage files directly; return (the note for stderr, truncated).

    The files of a split bag are read one after the other; the topics must be in one of
    them at least.
    """
    truncated = False
    details = []
    seen: set[str] = set()
    for file in files:
        kind = _file_kind(file)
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
        error = _missing_topics(Path(where), sink.topics, seen)
        raise BagError(f'{error} ({"; ".join(details)})') if truncated else error
    counts = (f'recovered {sink.messages} messages ({sink.readings.topic} '
              f'{sink.readings.count}, {sink.reference.topic} {sink.reference.count})')
    return f'{where}: {why}; {"; ".join(details)}; {counts}', truncated


def _read_mcap_stream(path: Path, sink: _Sink, progress: Progress,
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


def _read_sqlite3(path: Path, sink: _Sink, progress: Progress, seen: set[str]) -> str:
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


def _query_sqlite3(path: Path, sink: _Sink, progress: Progress, seen: set[str],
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


# --- alignment ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class AlignmentStats:
    """How the readings were matched with the reference.

    Attributes:
        readings: distinct reading cycles in the bag.
        aligned: readings with a reference within ``tolerance_s``: the recording's samples.
        no_reference: readings dropped: the nearest reference further than the tolerance.
        missing_cycles: cycles inside the recording's span that no message has (gaps).
        duplicates: messages dropped as repeats (same cycle, or same reference stamp).
        tolerance_s: the tolerance used.
        median_offset_s: median distance of a kept reading to its nearest reference, s.
        duration_s: span of the recording, s (cycles / rate_hz).
        stamp_period_s: median stamp step per cycle of the readings, s.

    """

    readings: int
    aligned: int
    no_reference: int
    missing_cycles: int
    duplicates: int
    tolerance_s: float
    median_offset_s: float
    duration_s: float
    stamp_period_s: float


def _iso(stamp_ns: int) -> str:
    when = datetime.datetime.fromtimestamp(stamp_ns / 1e9, datetime.timezone.utc)
    return when.isoformat(timespec='milliseconds')


def interpolate_reference(stamp_ns: IntArray, reference: ReferenceSeries,
                          tolerance_ns: int) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Interpolate the reference at the readings' stamps.

    Linear between the two references around each stamp (at the ends of the reference the
    nearest value is held). A reading is kept when its nearest reference is at most
    ``tolerance_ns`` away, or when it lies between two references at most three tolerances
    apart. A NaN neighbour gives NaN (that segment's sample is unusable).

    Returns:
        (values (k, axes, segments) degC, kept (k,) bool, distance to the nearest reference
        (k,) s).

    """
    ref_ns = reference.stamp_ns
    m = ref_ns.shape[0]
    right = np.searchsorted(ref_ns, stamp_ns, side='left')
    lo = np.clip(right - 1, 0, m - 1)
    hi = np.clip(right, 0, m - 1)
    # Exact stamp match: both neighbours are that reference.
    exact = (right < m) & (ref_ns[hi] == stamp_ns)
    lo = np.where(exact, hi, lo)
    d_lo = np.abs(stamp_ns - ref_ns[lo])
    d_hi = np.abs(ref_ns[hi] - stamp_ns)
    nearest_ns = np.minimum(d_lo, d_hi)
    span = (ref_ns[hi] - ref_ns[lo]).astype(np.float64)
    # Also kept: a reading between two references at most three tolerances apart (a late or
    # lost thermocouple sample; the interpolation over tens of ms is still good).
    bracketed = (ref_ns[lo] <= stamp_ns) & (stamp_ns <= ref_ns[hi]) & (
        span <= 3.0 * tolerance_ns)
    kept = (nearest_ns <= tolerance_ns) | bracketed
    with np.errstate(invalid='ignore', divide='ignore'):
        weight = np.where(span > 0.0, (stamp_ns - ref_ns[lo]) / np.where(span > 0, span, 1.0),
                          0.0)
    weight = weight[:, None, None]
    values = (1.0 - weight) * reference.temperature_c[lo] + weight * reference.temperature_c[hi]
    # A NaN neighbour (a thermocouple without value) spoils the interpolation only: the
    # nearest reference, within the tolerance, still gives the sample.
    nearest = np.where(d_lo <= d_hi, lo, hi)
    values = np.where(np.isnan(values), reference.temperature_c[nearest], values)
    return (np.asarray(values, dtype=np.float64), np.asarray(kept, dtype=np.bool_),
            nearest_ns.astype(np.float64) * 1e-9)


#: A cycle counter that goes back by more than this between readings received one after the
#: other is a restarted driver, not two readings received out of order.
RESTART_CYCLES = 50


def align(readings: ReadingsSeries, reference: ReferenceSeries,
          tolerance_s: float = DEFAULT_TOLERANCE_MS * 1e-3) -> tuple[Recording, AlignmentStats]:
    """Build the identification input from the readings and the reference.

    Every reading gets the reference interpolated at its header stamp
    (:func:`interpolate_reference`); readings without a reference within ``tolerance_s``
    are dropped. The samples lie on the driver's cycle grid from the first to the last kept
    reading: time = (cycle - first cycle) / rate_hz, and a cycle without a kept reading is
    an invalid sample. Q = current_a * duty * seebeck_v per sample.

    Raises:
        CalibrationError: the two topics do not overlap in time, no reading has a reference
            within the tolerance, the cycle counter goes back or jumps, or too few samples.

    """
    r_ns, f_ns = readings.stamp_ns, reference.stamp_ns
    tolerance_ns = int(round(tolerance_s * 1e9))
    if readings.count == 0 or reference.count == 0:
        raise CalibrationError('no readings or no reference messages to align')
    # The driver's cycle counter orders the readings (stamps can tie or jitter by a cycle);
    # a counter that goes back in the order the bag received them is a restarted driver.
    by_stamp = np.argsort(r_ns, kind='stable')
    backwards = np.flatnonzero(np.diff(readings.cycle[by_stamp]) < -RESTART_CYCLES)
    if backwards.size:
        i = by_stamp[backwards[0] + 1]
        raise CalibrationError(
            f"the readings' cycle counter goes back at {_iso(int(r_ns[i]))} (to cycle "
            f'{int(readings.cycle[i])}): the driver restarted during the recording; '
            'calibrate each run separately')
    r_lo, r_hi, f_lo, f_hi = int(r_ns.min()), int(r_ns.max()), int(f_ns[0]), int(f_ns[-1])
    if r_hi < f_lo - tolerance_ns or f_hi < r_lo - tolerance_ns:
        raise CalibrationError(
            f'the readings ({_iso(r_lo)} to {_iso(r_hi)}) and the reference ({_iso(f_lo)} '
            f'to {_iso(f_hi)}) do not overlap in time')
    values, kept, distance_s = interpolate_reference(r_ns, reference, tolerance_ns)
    n_kept = int(kept.sum())
    if n_kept < 2:
        raise CalibrationError(
            f'no reading has a reference within {tolerance_s * 1e3:g} ms (median distance '
            f'{float(np.median(distance_s)):.3g} s): are both topics stamped with the same '
            'clock?')
    cycles = readings.cycle[kept]
    first, last = int(cycles[0]), int(cycles[-1])
    n = last - first + 1
    if n > 20 * n_kept + 100_000:
        raise CalibrationError(
            f"the readings' cycle counter jumps from {first} to {last} over only {n_kept} "
            'messages: not one recording')
    rows = cycles - first
    shape = (n, *readings.shape.shape)

    def gridded(per_reading: FloatArray) -> FloatArray:
        out = np.full(shape if per_reading.ndim == 3 else (n,), np.nan)
        out[rows] = per_reading[kept]
        return out

    valid = np.zeros(shape, dtype=np.bool_)
    valid[rows] = readings.valid[kept]
    seebeck, current, duty = (gridded(readings.seebeck_v), gridded(readings.current_a),
                              gridded(readings.duty))
    with np.errstate(invalid='ignore'):
        # The Peltier work, W: what the driver computes from the same three values.
        peltier = current * duty * seebeck
    joule = gridded(readings.joule_a2)
    hx = gridded(readings.heat_exchanger_c)
    reference_c = gridded(values)
    valid &= (np.isfinite(seebeck) & np.isfinite(current) & np.isfinite(duty)
              & np.isfinite(joule) & np.isfinite(reference_c) & np.isfinite(hx)[:, None, None])
    recording = Recording(time_s=np.arange(n) / readings.rate_hz, reference_c=reference_c,
                          heat_exchanger_c=hx, joule_a2=joule, seebeck_v=seebeck,
                          peltier_w=peltier, valid=valid)
    steps = np.diff(readings.stamp_ns[kept]) / np.maximum(np.diff(cycles), 1)
    stats = AlignmentStats(
        readings=readings.count, aligned=n_kept, no_reference=readings.count - n_kept,
        missing_cycles=n - readings.count + int(
            np.count_nonzero((readings.cycle < first) | (readings.cycle > last))),
        duplicates=readings.duplicates + reference.duplicates, tolerance_s=tolerance_s,
        median_offset_s=float(np.median(distance_s[kept])), duration_s=n / readings.rate_hz,
        stamp_period_s=float(np.median(steps)) * 1e-9 if steps.size else math.nan)
    return recording, stats


# --- identification ----------------------------------------------------------------------------


def failure_items(identification: Identification) -> list[str]:
    """Return 'axis A segment S: reason' for every segment not fitted (the first failure)."""
    static, dynamic = identification.static, identification.dynamic
    items = []
    failed = ~(static.ok & dynamic.ok)
    for axis, segment in np.argwhere(failed):
        a, s = int(axis), int(segment)
        if not static.ok[a, s]:
            reason = FitFailure(int(static.reason[a, s]))
        else:
            reason = FitFailure(int(dynamic.reason[a, s]))
        items.append(f'axis {a} segment {s}: {reason.description}')
    return items


def _listed(items: Sequence[str], limit: int = 12) -> str:
    shown = '; '.join(items[:limit])
    return shown + (f'; and {len(items) - limit} more' if len(items) > limit else '')


def calibrate_recording(recording: Recording, source: str, allow_partial: bool,
                        options: IdentificationOptions | None = None,
                        ) -> tuple[Calibration, Identification, list[str]]:
    """Identify a calibration; return it, the identification and the fallback items.

    Raises:
        CalibrationError: too little data, or segments not fitted (named) without
            ``allow_partial``, or no segment fitted at all.

    """
    identification = identify(recording, options or IdentificationOptions())
    items = failure_items(identification)
    total = recording.shape[0] * recording.shape[1]
    if len(items) == total:
        raise CalibrationError(f'no segment could be fitted: {_listed(items, 6)}')
    if items and not allow_partial:
        raise CalibrationError(
            f'{len(items)} of {total} segments could not be fitted: {_listed(items)} '
            '(--allow-partial keeps the seed values for them)')
    fallback = seed_params(ArrayShape(*recording.shape), recording.rate_hz) if items else None
    calibration = Calibration.from_identification(identification, source, fallback=fallback)
    return calibration, identification, items


# --- the command line --------------------------------------------------------------------------


@dataclass(frozen=True)
class Options:
    """The validated command line."""

    bag: Path
    output: Path
    report: Path | None
    readings_topic: str
    reference_topic: str
    tolerance_s: float
    allow_partial: bool
    progress: bool | None   # None: when stderr is a terminal
    debug: bool


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = Parser(
        prog=PROG,
        description='Fit the sensorless temperature estimator (seed eq. 5 with the Peltier '
                    "term, eq. 23) of every segment to a calibration bag: the driver's "
                    'readings and the reference thermocouples, recorded during the '
                    'calibration excitation. Writes the calibration file the driver loads.',
        epilog='Exit codes: 0 written, 1 the output could not be written, 2 bad input '
               '(nothing written), 130 interrupted. Example: calibrate calib_run -o '
               'config/calibration/hand.yaml --report calib_report')
    parser.add_argument('bag', metavar='BAG',
                        help='rosbag2 bag directory (mcap or sqlite3), or a .mcap/.db3 file')
    parser.add_argument('-o', '--output', required=True, metavar='CALIBRATION.yaml',
                        help='calibration file to write (atomically; replaced if it exists)')
    parser.add_argument('--report', metavar='DIR',
                        help='also write static_fit.png, dynamic_validation.png, '
                             'parameters.png and summary.txt into DIR (created if needed)')
    parser.add_argument('--allow-partial', action='store_true',
                        help='keep the seed values for segments that cannot be fitted '
                             '(method "fallback" in the file) instead of failing')
    parser.add_argument('--readings-topic', default=DEFAULT_READINGS_TOPIC, metavar='TOPIC',
                        help=f'BoardReadings topic (default: {DEFAULT_READINGS_TOPIC})')
    parser.add_argument('--reference-topic', default=DEFAULT_REFERENCE_TOPIC, metavar='TOPIC',
                        help='SegmentTemperatures topic of the reference thermocouples '
                             f'(default: {DEFAULT_REFERENCE_TOPIC})')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='namespace of relative topic names (e.g. /hand: /hand/readings)')
    parser.add_argument('--tolerance-ms', type=float, default=DEFAULT_TOLERANCE_MS,
                        metavar='MS',
                        help='drop readings whose nearest reference is further away than this '
                             f'(default: {DEFAULT_TOLERANCE_MS:g} ms)')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bar on stderr (default: when stderr is a terminal)')
    parser.add_argument('--debug', action='store_true',
                        help='show the traceback of an unexpected error')
    return parser


def parse_options(argv: Sequence[str] | None) -> Options:
    """Parse and validate the command line (argparse exits 2 on malformed arguments)."""
    args = build_parser().parse_args(argv)
    tolerance_ms = float(args.tolerance_ms)
    if not (math.isfinite(tolerance_ms) and tolerance_ms > 0.0):
        raise UsageError(f'--tolerance-ms must be > 0, got {args.tolerance_ms}')
    for name in ('readings_topic', 'reference_topic'):
        if not getattr(args, name).strip('/'):
            raise UsageError(f'--{name.replace("_", "-")} must not be empty')
    return Options(
        bag=Path(args.bag), output=Path(args.output),
        report=Path(args.report) if args.report else None,
        readings_topic=_absolute(args.readings_topic, args.namespace),
        reference_topic=_absolute(args.reference_topic, args.namespace),
        tolerance_s=tolerance_ms * 1e-3, allow_partial=bool(args.allow_partial),
        progress=args.progress, debug=bool(args.debug))


def _check_outputs(options: Options) -> None:
    """Refuse output paths that cannot work before the bag is read (nothing is created)."""
    output = options.output
    if output.is_dir():
        raise UsageError(f'output {output} is a directory; give the calibration file name')
    parent = output.parent if str(output.parent) else Path('.')
    if not parent.is_dir():
        raise UsageError(f'output directory {parent} does not exist')
    if options.report is not None and options.report.exists() and not options.report.is_dir():
        raise UsageError(f'report {options.report} exists and is not a directory')
    if options.report is not None and options.report.resolve() == output.resolve():
        raise UsageError('the report directory and the output file are the same path')


def _header_lines(options: Options, bag: BagData, stats: AlignmentStats,
                  recording: Recording) -> list[str]:
    r = bag.readings
    lines = [
        f'bag: {options.bag} ({bag.storage}{", salvaged" if bag.salvaged else ""})',
        f'topics: {options.readings_topic} ({r.count} readings), {options.reference_topic} '
        f'({bag.reference.count} references)',
        f'array: {r.shape.axes} x {r.shape.segments_per_axis} segments at '
        f'{recording.rate_hz:g} Hz; {stats.duration_s:.1f} s recorded '
        f'({recording.n_samples} cycles)',
        f'aligned: {stats.aligned} readings with a reference within {stats.tolerance_s * 1e3:g}'
        f' ms (median {stats.median_offset_s * 1e3:.1f} ms); dropped {stats.no_reference} '
        f'without one; {stats.missing_cycles} cycles missing; {stats.duplicates} duplicates',
    ]
    if bag.salvaged:
        lines.append(f'salvaged: {bag.salvaged}')
    return lines


def _fit_lines(calibration: Calibration, fallback: Sequence[str]) -> list[str]:
    quality = calibration.quality
    assert quality is not None
    total = quality.method.size
    methods = {m: int(np.count_nonzero(quality.method == m)) for m in FitMethod}
    fitted = total - methods[FitMethod.FALLBACK]
    lines = [f'fitted: {fitted} of {total} segments (output_error '
             f'{methods[FitMethod.OUTPUT_ERROR]}, equation_error '
             f'{methods[FitMethod.EQUATION_ERROR]}, fallback {methods[FitMethod.FALLBACK]})']
    terms = {t: int(np.count_nonzero(quality.peltier_term[quality.method != FitMethod.FALLBACK]
                                     == t)) for t in PeltierTerm}
    lines.append('peltier term: ' + ', '.join(f'{t.name.lower()} {c}' for t, c in terms.items()
                                              if c))
    if fallback:
        lines.append(f'seed values kept (--allow-partial) for {len(fallback)} segments: '
                     f'{_listed(fallback, 96)}')
    return lines


def run(options: Options, stdout: TextIO, stderr: TextIO) -> int:
    """Do the whole job; raise TedArrayError subclasses for the user's errors."""
    from ted_array_driver.tools import report

    _check_outputs(options)
    show = options.progress if options.progress is not None else stderr.isatty()
    progress = Progress(stderr if show else None)
    started = time.monotonic()
    bag = read_bag(options.bag, options.readings_topic, options.reference_topic, progress)
    if bag.salvaged:
        stderr.write(f'{PROG}: warning: bag {"truncated" if bag.truncated else "incomplete"}: '
                     f'{bag.salvaged}\n')
    try:
        recording, stats = align(bag.readings, bag.reference, options.tolerance_s)
    except CalibrationError as err:
        if bag.salvaged:
            raise CalibrationError(f'{err} (the bag was salvaged: {bag.salvaged})') from err
        raise
    nominal_s = 1.0 / bag.readings.rate_hz
    if abs(stats.stamp_period_s - nominal_s) > RATE_WARNING_FRACTION * nominal_s:
        stderr.write(f'{PROG}: warning: the readings are stamped every '
                     f'{stats.stamp_period_s * 1e3:.2f} ms per cycle, but their rate_hz '
                     f'{bag.readings.rate_hz:g} means {nominal_s * 1e3:.2f} ms\n')
    lost = stats.missing_cycles + stats.no_reference
    if lost > GAP_WARNING_FRACTION * recording.n_samples:
        stderr.write(f'{PROG}: warning: {lost} of {recording.n_samples} cycles '
                     f'({lost / recording.n_samples:.1%}) have no reading or no reference: '
                     'a steady-state window needs every sample of its '
                     f'{IdentificationOptions().steady.min_duration_s:g} s, so scattered '
                     'losses cost windows\n')
    if stats.no_reference:
        stderr.write(f'{PROG}: note: dropped {stats.no_reference} of {stats.readings} readings '
                     f'without a reference within {options.tolerance_s * 1e3:g} ms\n')
    progress.note(f'identifying {recording.shape[0] * recording.shape[1]} segments over '
                  f'{recording.n_samples} samples')
    source = str(options.bag.resolve())
    try:
        calibration, _, fallback = calibrate_recording(
            recording, source, options.allow_partial)
    except CalibrationError as err:
        if bag.salvaged:
            raise CalibrationError(
                f'{err} (the bag was cut off: only {stats.duration_s:.1f} s recovered)') from err
        raise
    header = _header_lines(options, bag, stats, recording) + _fit_lines(calibration, fallback)
    try:
        calibration.save(options.output)
    except CalibrationError as err:
        raise OutputError(str(err)) from err
    elapsed_s = time.monotonic() - started
    stdout.write(report.summary_text(calibration, header, full=False))
    stdout.write(f'wrote {options.output} in {elapsed_s:.1f} s\n')
    if fallback:
        stdout.write(f'note: {len(fallback)} segments kept the seed values (method fallback '
                     'in the file)\n')
    stdout.flush()
    if options.report is not None:
        progress.note(f'writing the report to {options.report}')
        try:
            written = report.write_report(options.report, recording, calibration,
                                          seed_params(ArrayShape(*recording.shape),
                                                      recording.rate_hz), header)
        except OSError as err:
            raise OutputError(f'calibration written to {options.output}, but the report in '
                              f'{options.report} failed: {err}') from err
        stdout.write(f'wrote {options.report}: {", ".join(p.name for p in written)}\n')
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``calibrate`` console script; return the exit code."""
    stderr = sys.stderr
    debug = '--debug' in (sys.argv[1:] if argv is None else argv)
    try:
        try:
            options = parse_options(argv)
        except SystemExit as done:   # argparse: --help (0) or its one-line error (2)
            return done.code if isinstance(done.code, int) else EXIT_USAGE
        return run(options, sys.stdout, stderr)
    except OutputError as err:
        stderr.write(f'{PROG}: error: {one_line(str(err))}\n')
        return EXIT_FAILED
    except TedArrayError as err:
        stderr.write(f'{PROG}: error: {one_line(str(err))}\n')
        return EXIT_USAGE
    except KeyboardInterrupt:
        stderr.write(f'\n{PROG}: interrupted; nothing written\n')
        return EXIT_INTERRUPTED
    except Exception as err:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        if debug:
            traceback.print_exc()
        stderr.write(f'{PROG}: internal error: {type(err).__name__}: {one_line(str(err))} '
                     '(please report it; --debug shows the traceback)\n')
        return EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
