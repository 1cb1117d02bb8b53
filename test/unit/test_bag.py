"""ted_array_driver.io.bags: the typestore, the threaded bag writer and read_messages."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_share_directory
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

from ted_array_driver.core.errors import BagError
from ted_array_driver.io.bags import BagWriterThread, Storage, TopicSpec, read_messages
from ted_array_driver.io.typestore import (
    add_message_types,
    jazzy_typestore,
    make_typestore,
    message_definition,
)

READINGS = 'ted_array_msgs/msg/BoardReadings'
TEMPERATURES = 'ted_array_msgs/msg/SegmentTemperatures'
N = 96
MSG_DIR = Path(get_package_share_directory('ted_array_msgs')) / 'msg'


@pytest.fixture(scope='module')
def store() -> Typestore:
    return make_typestore()


def header(store: Typestore, sec: int) -> object:
    time_cls = store.types['builtin_interfaces/msg/Time']
    return store.types['std_msgs/msg/Header'](stamp=time_cls(sec=sec, nanosec=0),
                                              frame_id='ted_array')


def board_readings(store: Typestore, i: int) -> object:
    return store.types[READINGS](
        header=header(store, i), axes=12, segments_per_axis=8, rate_hz=50.0, cycle=i,
        heat_exchanger_c=25.5,
        seebeck_v=np.arange(N, dtype=np.float32) * 1e-3,
        current_a=np.full(N, 0.5, np.float32), duty=np.full(N, -0.25, np.float32),
        joule_a2=np.full(N, 0.0625, np.float32), peltier_w=np.full(N, 0.01, np.float32),
        valid=(np.arange(N) % 2).astype(np.uint8))


def segment_temperatures(store: Typestore, i: int) -> object:
    return store.types[TEMPERATURES](
        header=header(store, i), axes=12, segments_per_axis=8,
        temperature_c=np.arange(N, dtype=np.float32) + i)


def write_bag(store: Typestore, path: Path, storage: str, count: int) -> list[tuple[str, int]]:
    """Write ``count`` messages per topic with rosbags directly; return (topic, ns) written."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    written = []
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        readings = writer.add_connection('/readings', READINGS, typestore=store)
        temps = writer.add_connection('/temperature', TEMPERATURES, typestore=store)
        for i in range(count):
            t_ns = 1_000_000_000_000 + i * 20_000_000
            writer.write(readings, t_ns, store.serialize_cdr(board_readings(store, i), READINGS))
            writer.write(temps, t_ns + 1, store.serialize_cdr(
                segment_temperatures(store, i), TEMPERATURES))
            written += [('/readings', t_ns), ('/temperature', t_ns + 1)]
    return written


# --- typestore -------------------------------------------------------------------------------


def test_the_typestore_has_the_board_readings_fields_of_the_msg_file(store: Typestore) -> None:
    _, fields = store.fielddefs[READINGS]
    assert [name for name, _ in fields] == [
        'header', 'axes', 'segments_per_axis', 'rate_hz', 'cycle', 'heat_exchanger_c',
        'seebeck_v', 'current_a', 'duty', 'joule_a2', 'peltier_w', 'valid']
    _, fields = store.fielddefs[TEMPERATURES]
    assert [name for name, _ in fields] == [
        'header', 'axes', 'segments_per_axis', 'temperature_c']


def test_the_typestore_keeps_the_array_state_constants(store: Typestore) -> None:
    state = store.types['ted_array_msgs/msg/ArrayState']
    assert (state.PHASE_COLD, state.PHASE_HOT, state.PHASE_FAULT) == (0, 2, 4)
    assert state.SEGMENT_FAULT_STALE == 64


@pytest.mark.parametrize('path', sorted(MSG_DIR.glob('*.json')), ids=lambda p: p.stem)
def test_every_project_type_hashes_as_rosidl_computed_it(store: Typestore, path: Path) -> None:
    # The installed type description carries rosidl's RIHS01 hash: equal hashes mean the
    # typestore's definition is the one the publishers use, field for field.
    described = json.loads(path.read_text())['type_hashes'][0]
    assert store.hash_rihs01(described['type_name']) == described['hash_string']


def test_the_typestore_also_has_the_jazzy_interfaces(store: Typestore) -> None:
    for msgtype in ('std_msgs/msg/Header', 'sensor_msgs/msg/Imu',
                    'diagnostic_msgs/msg/DiagnosticArray'):
        assert msgtype in store.fielddefs


def test_a_message_definition_includes_the_types_it_uses(store: Typestore) -> None:
    text = message_definition(store, READINGS)
    assert text.startswith('std_msgs/Header header\n')
    assert 'float32[] seebeck_v' in text
    assert 'MSG: std_msgs/Header' in text and 'MSG: builtin_interfaces/Time' in text


def test_add_message_types_loads_an_installed_type_into_a_jazzy_store() -> None:
    store = jazzy_typestore()
    assert READINGS not in store.fielddefs
    add_message_types(store, [READINGS])
    assert 'valid' in dict(store.fielddefs[READINGS][1])


@pytest.mark.parametrize(('msgtype', 'named'), [
    ('no_such_pkg/msg/Thing', "'no_such_pkg' is not installed"),
    ('ted_array_msgs/msg/NoSuchType', 'NoSuchType.msg does not exist'),
    ('ted_array_msgs/srv/InjectFault', 'only message types'),
])
def test_add_message_types_names_a_type_without_definition(msgtype: str, named: str) -> None:
    with pytest.raises(BagError, match=named):
        add_message_types(jazzy_typestore(), [msgtype])


# --- reading what rosbags wrote --------------------------------------------------------------


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_read_messages_returns_what_rosbags_wrote_in_order(
        store: Typestore, tmp_path: Path, storage: str) -> None:
    written = write_bag(store, tmp_path / 'bag', storage, count=20)
    got = list(read_messages(tmp_path / 'bag', ['/readings', 'temperature']))
    assert [(m.topic, m.timestamp_ns) for m in got] == written
    readings = [m.message for m in got if m.topic == '/readings']
    assert [r.cycle for r in readings] == list(range(20))
    np.testing.assert_allclose(readings[3].seebeck_v, np.arange(N) * 1e-3, rtol=1e-6)
    np.testing.assert_array_equal(readings[3].valid, np.arange(N) % 2)
    assert readings[3].header.frame_id == 'ted_array' and readings[3].header.stamp.sec == 3
    temps = [m.message for m in got if m.topic == '/temperature']
    np.testing.assert_allclose(temps[7].temperature_c, np.arange(N) + 7.0)


def test_read_messages_unpacks_as_topic_timestamp_message(
        store: Typestore, tmp_path: Path) -> None:
    write_bag(store, tmp_path / 'bag', 'mcap', count=2)
    topic, timestamp_ns, message = next(iter(read_messages(tmp_path / 'bag', ['readings'])))
    assert (topic, timestamp_ns, message.cycle) == ('/readings', 10**12, 0)


def test_read_messages_of_all_topics_without_a_topic_list(
        store: Typestore, tmp_path: Path) -> None:
    write_bag(store, tmp_path / 'bag', 'sqlite3', count=5)
    assert len(list(read_messages(tmp_path / 'bag'))) == 10


def test_read_messages_accepts_the_storage_file_of_a_bag(store: Typestore, tmp_path: Path) -> None:
    write_bag(store, tmp_path / 'bag', 'mcap', count=3)
    assert len(list(read_messages(tmp_path / 'bag' / 'bag.mcap', ['readings']))) == 3


# --- errors ------------------------------------------------------------------------------------


def test_a_missing_topic_is_named_with_the_topics_the_bag_has(
        store: Typestore, tmp_path: Path) -> None:
    write_bag(store, tmp_path / 'bag', 'mcap', count=1)
    with pytest.raises(BagError) as caught:
        list(read_messages(tmp_path / 'bag', ['readings', 'state', '/truth']))
    text = str(caught.value)
    assert 'no topic /state, /truth' in text
    assert 'its topics: /readings, /temperature' in text
    assert '\n' not in text


def test_a_missing_path_is_a_bag_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=r'no bag at .*nowhere: no such file or directory'):
        list(read_messages(tmp_path / 'nowhere', ['readings']))


def test_a_directory_without_metadata_or_storage_is_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='is not a rosbag2 bag: it has no metadata.yaml'):
        list(read_messages(tmp_path, ['readings']))


def test_a_plain_file_is_not_a_bag(tmp_path: Path) -> None:
    path = tmp_path / 'data.csv'
    path.write_text('1,2,3\n')
    with pytest.raises(BagError, match='is not a rosbag2 bag'):
        list(read_messages(path, ['readings']))


@pytest.mark.parametrize(('storage', 'name'), [('mcap', 'bag.mcap'), ('sqlite3', 'bag.db3')])
def test_a_storage_file_overwritten_with_garbage_is_corrupt(
        store: Typestore, tmp_path: Path, storage: str, name: str) -> None:
    write_bag(store, tmp_path / 'bag', storage, count=5)
    (tmp_path / 'bag' / name).write_bytes(b'this is not a bag at all' * 100)
    with pytest.raises(BagError, match='is truncated or corrupt'):
        list(read_messages(tmp_path / 'bag', ['readings']))


@pytest.mark.parametrize(('storage', 'name'), [('mcap', 'bag.mcap'), ('sqlite3', 'bag.db3')])
def test_a_storage_file_cut_anywhere_reads_whole_or_raises_a_bag_error(
        store: Typestore, tmp_path: Path, storage: str, name: str) -> None:
    write_bag(store, tmp_path / 'bag', storage, count=10)
    data = (tmp_path / 'bag' / name).read_bytes()
    for cut in range(0, len(data), len(data) // 23):
        (tmp_path / 'bag' / name).write_bytes(data[:cut])
        try:
            assert len(list(read_messages(tmp_path / 'bag'))) == 20
        except BagError as err:
            assert 'is truncated or corrupt' in str(err)


def test_a_storage_file_with_flipped_bytes_reads_or_raises_a_bag_error(
        store: Typestore, tmp_path: Path) -> None:
    write_bag(store, tmp_path / 'bag', 'mcap', count=10)
    data = (tmp_path / 'bag' / 'bag.mcap').read_bytes()
    for start in range(0, len(data), len(data) // 37):
        damaged = bytearray(data)
        damaged[start:start + 16] = bytes(b ^ 0xA5 for b in damaged[start:start + 16])
        (tmp_path / 'bag' / 'bag.mcap').write_bytes(bytes(damaged))
        try:
            list(read_messages(tmp_path / 'bag'))
        except BagError as err:
            assert 'is truncated or corrupt' in str(err)


def test_read_messages_opens_nothing_before_it_is_iterated(tmp_path: Path) -> None:
    messages = read_messages(tmp_path / 'nowhere', ['readings'])
    with pytest.raises(BagError):
        next(messages)


# --- the writer thread -------------------------------------------------------------------------


def specs() -> list[TopicSpec]:
    return [TopicSpec('/readings', READINGS), TopicSpec('/temperature', TEMPERATURES)]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_the_writer_thread_writes_every_queued_message_and_counts_them(
        store: Typestore, tmp_path: Path, storage: str) -> None:
    sink = BagWriterThread(tmp_path / 'bag', storage, specs(), store)
    sink.start()
    for i in range(30):
        assert sink.put(0, 10**12 + i, store.serialize_cdr(board_readings(store, i), READINGS))
        if i % 3 == 0:
            assert sink.put(1, 10**12 + i, store.serialize_cdr(
                segment_temperatures(store, i), TEMPERATURES))
    summary = sink.close()
    assert [(t.topic, t.received, t.written, t.dropped) for t in summary.topics] == [
        ('/readings', 30, 30, 0), ('/temperature', 10, 10, 0)]
    assert (summary.first_ns, summary.last_ns) == (10**12, 10**12 + 29)
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    got = list(read_messages(tmp_path / 'bag', ['readings']))
    assert [m.message.cycle for m in got] == list(range(30))


def test_the_writer_thread_counts_what_a_full_queue_dropped(
        store: Typestore, tmp_path: Path) -> None:
    sink = BagWriterThread(tmp_path / 'bag', 'mcap', specs(), store, queue_size=2)
    data = store.serialize_cdr(board_readings(store, 0), READINGS)
    # Before start() nothing consumes the queue: the third message finds it full.
    assert [sink.put(0, 10**12 + i, data) for i in range(3)] == [True, True, False]
    sink.start()
    summary = sink.close()
    assert (summary.topics[0].received, summary.topics[0].written,
            summary.topics[0].dropped) == (3, 2, 1)
    assert summary.max_queued == 2


def test_the_writer_thread_refuses_an_existing_directory_and_leaves_it_alone(
        store: Typestore, tmp_path: Path) -> None:
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'keep.txt').write_text('mine')
    with pytest.raises(BagError, match='exists already'):
        BagWriterThread(tmp_path / 'bag', 'mcap', specs(), store).start()
    assert [p.name for p in (tmp_path / 'bag').iterdir()] == ['keep.txt']


def test_the_writer_thread_refuses_a_type_it_has_no_definition_for(tmp_path: Path) -> None:
    sink = BagWriterThread(tmp_path / 'bag', 'sqlite3', specs(), jazzy_typestore())
    with pytest.raises(BagError, match='BoardReadings'):
        sink.start()
    assert not (tmp_path / 'bag').exists()


def test_the_writer_thread_refuses_an_unknown_storage(store: Typestore, tmp_path: Path) -> None:
    with pytest.raises(BagError, match="unknown storage 'zip'"):
        BagWriterThread(tmp_path / 'bag', 'zip', specs(), store)


def killed_recording(store: Typestore, tmp_path: Path, storage: Storage) -> Path:
    """Record 25 messages, then copy what a SIGKILL would leave now: the files, no close.

    Index 0 (/readings) gets BoardReadings in an mcap bag, index 1 (/temperature)
    SegmentTemperatures in a sqlite3 one; the copy is refused as an incomplete bag.
    """
    sink = BagWriterThread(tmp_path / 'bag', storage, specs(), store)
    sink.start()
    index, make, msgtype = ((0, board_readings, READINGS) if storage == 'mcap' else
                            (1, segment_temperatures, TEMPERATURES))
    for i in range(25):
        sink.put(index, 10**12 + i, store.serialize_cdr(make(store, i), msgtype))
    assert sink.sync(timeout_s=30.0)
    copy = tmp_path / 'killed'
    shutil.copytree(sink.path, copy)
    sink.close()
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    with pytest.raises(BagError, match=f'is incomplete: it has bag{suffix} but no metadata'):
        list(read_messages(copy))
    return copy


def test_a_killed_mcap_recording_keeps_the_flushed_messages(
        store: Typestore, tmp_path: Path) -> None:
    killed = killed_recording(store, tmp_path, 'mcap')
    # No summary, no footer: the mcap library's streaming reader gets every flushed message,
    # with its schema, then meets the end of the file where the footer should be.
    cycles = []
    with (killed / 'bag.mcap').open('rb') as stream, pytest.raises(EndOfFile):
        for schema, channel, message in NonSeekingReader(stream).iter_messages(
                log_time_order=False):
            assert (schema.name, schema.encoding, channel.topic) == (
                READINGS, 'ros2msg', '/readings')
            cycles.append(store.deserialize_cdr(message.data, READINGS).cycle)
    assert cycles == list(range(25))


def test_a_killed_sqlite3_recording_keeps_the_committed_messages(
        store: Typestore, tmp_path: Path) -> None:
    killed = killed_recording(store, tmp_path, 'sqlite3')
    with sqlite3.connect(killed / 'bag.db3') as db:
        topics = db.execute('SELECT name, type FROM topics ORDER BY id').fetchall()
        rows = db.execute('SELECT topic_id, data FROM messages ORDER BY id').fetchall()
    assert topics == [('/readings', READINGS), ('/temperature', TEMPERATURES)]
    assert len(rows) == 25 and {topic_id for topic_id, _ in rows} == {2}
    last = store.deserialize_cdr(rows[-1][1], TEMPERATURES)
    assert last.header.stamp.sec == 24
