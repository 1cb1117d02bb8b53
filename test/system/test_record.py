"""The ``record`` executable: real processes, real DDS, real bags read back by two readers."""

from __future__ import annotations

import re
import signal
import sqlite3
import uuid
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from support import REPO, Finished, Proc, wait_for

from ted_array_driver.core.errors import BagError
from ted_array_driver.io.bags import read_messages
from ted_array_driver.io.typestore import make_typestore

pytestmark = pytest.mark.system

HELPER = REPO / 'test' / 'system' / 'helpers' / 'publish_for_record.py'
READINGS = 'ted_array_msgs/msg/BoardReadings'
TEMPERATURES = 'ted_array_msgs/msg/SegmentTemperatures'
COUNT = 100  # per topic, at 50 Hz: 2 s


def record(*args: str | Path) -> Proc:
    return Proc.python('-m', 'ted_array_driver.tools.record', *map(str, args))


def unique_topics() -> tuple[str, str]:
    tag = uuid.uuid4().hex[:8]
    return f'/readings_{tag}', f'/temperature_{tag}'


def published_count(finished: Finished) -> int:
    match = re.search(r'published (\d+) (\d+) in [\d.]+ s acked=True', finished.stdout)
    assert match, f'publisher failed:\n{finished.stdout}\n{finished.stderr}'
    assert match[1] == match[2]
    return int(match[1])


@dataclass(frozen=True)
class Recording:
    bag: Path
    storage: str
    topics: tuple[str, str]
    published: int
    recorder: Finished


@pytest.fixture(scope='module', params=[('mcap', signal.SIGINT), ('sqlite3', signal.SIGTERM)],
                ids=['mcap-sigint', 'sqlite3-sigterm'])
def recording(request: pytest.FixtureRequest,
              tmp_path_factory: pytest.TempPathFactory) -> Recording:
    storage, stop_signal = request.param
    bag = tmp_path_factory.mktemp(storage) / 'bag'
    topics = unique_topics()
    with Proc.python(str(HELPER), *topics, str(COUNT)) as publisher, \
            record('-o', bag, '-s', storage, '--timeout', '60', *topics) as recorder:
        published = published_count(publisher.wait(timeout_s=90.0))
        # Every message is acknowledged by the recorder's reader: the signal comes after.
        finished = recorder.stop(stop_signal, timeout_s=30.0)
    return Recording(bag, storage, topics, published, finished)


def test_the_recorder_exits_0_and_prints_topic_count_and_type(recording: Recording) -> None:
    assert recording.recorder.returncode == 0, recording.recorder.stderr
    out = recording.recorder.stdout
    assert f'closed bag {recording.bag} ({recording.storage})' in out
    readings, temperatures = recording.topics
    assert re.search(rf'{readings}\s+{COUNT}\s+{COUNT}\s+{READINGS}', out), out
    assert re.search(rf'{temperatures}\s+{COUNT}\s+{COUNT}\s+{TEMPERATURES}', out), out


def test_read_messages_gets_every_published_message_once_in_order(recording: Recording) -> None:
    assert recording.published == COUNT
    readings, temperatures = recording.topics
    got = list(read_messages(recording.bag, recording.topics))
    cycles = [m.message.cycle for m in got if m.topic == readings]
    stamps = [m.message.header.stamp.sec for m in got if m.topic == temperatures]
    assert cycles == list(range(COUNT))
    assert stamps == list(range(COUNT))
    times = [m.timestamp_ns for m in got]
    assert times == sorted(times)
    last = next(m.message for m in reversed(got) if m.topic == temperatures)
    assert len(last.temperature_c) == 96 and last.temperature_c[1] == pytest.approx(COUNT + 19.5)


def test_the_metadata_is_rosbag2_version_9_with_counts_and_qos(recording: Recording) -> None:
    info = yaml.safe_load((recording.bag / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert (info['version'], info['storage_identifier'], info['message_count']) == (
        9, recording.storage, 2 * COUNT)
    store = make_typestore()
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    for topic, msgtype in zip(recording.topics, (READINGS, TEMPERATURES), strict=True):
        meta = topics[topic]['topic_metadata']
        assert topics[topic]['message_count'] == COUNT
        assert (meta['type'], meta['serialization_format']) == (msgtype, 'cdr')
        assert meta['type_description_hash'] == store.hash_rihs01(msgtype)
        assert [q['reliability'] for q in meta['offered_qos_profiles']] == ['reliable']


def test_an_independent_reader_gets_every_message_with_its_ros2msg_definition(
        recording: Recording) -> None:
    if recording.storage == 'mcap':
        check_with_the_mcap_library(recording)
    else:
        check_with_sqlite3(recording)


def check_with_the_mcap_library(recording: Recording) -> None:
    readings, temperatures = recording.topics
    with (recording.bag / 'bag.mcap').open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 2 * COUNT
        assert sorted(c.topic for c in summary.channels.values()) == sorted(recording.topics)
        assert reader.get_header().profile == 'ros2'
        counts: dict[str, int] = {}
        store = get_typestore(Stores.EMPTY)
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and channel.message_encoding == 'cdr'
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == readings:
                assert (schema.name, schema.encoding) == (READINGS, 'ros2msg')
                text = schema.data.decode()
                assert 'float32[] seebeck_v' in text and 'uint8[] valid' in text
                assert 'MSG: std_msgs/Header' in text and 'MSG: builtin_interfaces/Time' in text
            else:
                assert (schema.name, schema.encoding) == (TEMPERATURES, 'ros2msg')
                assert 'float32[] temperature_c' in schema.data.decode()
            if schema.name not in store.fielddefs:
                # The schema alone is enough to decode: no typestore of our own.
                store.register(get_types_from_msg(schema.data.decode(), schema.name))
            decoded = store.deserialize_cdr(message.data, schema.name)
            assert decoded.header.frame_id == 'ted_array'
    assert counts == {readings: COUNT, temperatures: COUNT}


def check_with_sqlite3(recording: Recording) -> None:
    with sqlite3.connect(recording.bag / 'bag.db3') as db:
        definitions = dict(db.execute(
            'SELECT topic_type, encoding || ":" || encoded_message_definition '
            'FROM message_definitions').fetchall())
        counts = dict(db.execute(
            'SELECT topics.name, COUNT(*) FROM messages JOIN topics '
            'ON messages.topic_id = topics.id GROUP BY topics.name').fetchall())
    assert definitions[READINGS].startswith('ros2msg:std_msgs/Header header')
    assert 'float32[] joule_a2' in definitions[READINGS]
    assert 'float32[] temperature_c' in definitions[TEMPERATURES]
    assert counts == dict.fromkeys(recording.topics, COUNT)


# --- a recording cut off by SIGKILL --------------------------------------------------------------


def mcap_has_messages(path: Path) -> bool:
    # The recorder flushes whole chunks (~1 s of messages): a file past its header has some.
    return path.is_file() and path.stat().st_size > 4096


def sqlite3_has_messages(path: Path) -> bool:
    if not path.is_file():
        return False
    try:
        with sqlite3.connect(f'file:{path}?mode=ro', uri=True) as db:
            return db.execute('SELECT COUNT(*) FROM messages').fetchone()[0] > 0
    except sqlite3.Error:
        return False


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_sigkilled_recording_keeps_its_flushed_messages_and_reads_as_incomplete(
        tmp_path: Path, storage: str) -> None:
    bag = tmp_path / 'bag'
    topics = unique_topics()
    storage_file = bag / ('bag.mcap' if storage == 'mcap' else 'bag.db3')
    has_messages = mcap_has_messages if storage == 'mcap' else sqlite3_has_messages
    with Proc.python(str(HELPER), *topics, '1000'), \
            record('-o', bag, '-s', storage, '--timeout', '60', *topics) as recorder:
        assert wait_for(lambda: has_messages(storage_file), timeout_s=60.0), recorder.output()
        killed = recorder.stop(signal.SIGKILL)
    assert killed.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='is incomplete: .* no metadata.yaml'):
        list(read_messages(bag, topics))

    store = make_typestore()
    cycles: list[int] = []
    if storage == 'mcap':
        # No summary and no footer: the streaming reader yields what was flushed, then hits
        # the end of the file where the footer should be.
        with storage_file.open('rb') as stream, pytest.raises(EndOfFile):
            for schema, channel, message in NonSeekingReader(stream).iter_messages(
                    log_time_order=False):
                if channel.topic == topics[0]:
                    assert schema is not None and schema.encoding == 'ros2msg'
                    cycles.append(store.deserialize_cdr(message.data, READINGS).cycle)
    else:
        with sqlite3.connect(storage_file) as db:
            rows = db.execute('SELECT data FROM messages JOIN topics ON topic_id = topics.id '
                              'WHERE topics.name = ? ORDER BY timestamp', (topics[0],))
            cycles = [store.deserialize_cdr(data, READINGS).cycle for (data,) in rows]
    assert cycles and cycles == list(range(len(cycles)))


# --- bad input ---------------------------------------------------------------------------------


def error_lines(finished: Finished) -> list[str]:
    return [line for line in finished.stderr.splitlines() if line.startswith('record: error:')]


@pytest.mark.parametrize(('args', 'says'), [
    (['-s', 'zip', 'readings'], "invalid choice: 'zip'"),
    ([], 'the following arguments are required: TOPIC'),
    (['--timeout', '-1', 'readings'], '--timeout must be a positive number'),
    (['not a topic'], "invalid topic name 'not a topic'"),
    (['readings', '--ros-args', '-r'], 'invalid ROS arguments'),
], ids=['unknown-storage', 'no-topics', 'bad-timeout', 'bad-topic', 'bad-ros-args'])
def test_bad_arguments_exit_2_with_one_line_and_write_nothing(
        tmp_path: Path, args: list[str], says: str) -> None:
    bag = tmp_path / 'bag'
    finished = record('-o', bag, *args).wait(timeout_s=30.0)
    assert finished.returncode == 2
    assert finished.stderr.strip().count('\n') == 0, finished.stderr
    assert says in finished.stderr and error_lines(finished)
    assert 'Traceback' not in finished.stderr
    assert not bag.exists()


def test_an_existing_output_directory_is_refused_and_left_alone(tmp_path: Path) -> None:
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'keep.txt').write_text('mine')
    finished = record('-o', tmp_path / 'bag', 'readings').wait(timeout_s=30.0)
    assert finished.returncode == 2
    assert error_lines(finished) == [
        f'record: error: output {tmp_path / "bag"} exists already; choose a new directory '
        '(a bag is never overwritten)']
    assert [p.name for p in (tmp_path / 'bag').iterdir()] == ['keep.txt']


def test_a_topic_that_never_appears_within_the_timeout_exits_2_and_writes_nothing(
        tmp_path: Path) -> None:
    topic = f'/nobody_publishes_{uuid.uuid4().hex[:8]}'
    finished = record('-o', tmp_path / 'bag', '--timeout', '1', topic).wait(timeout_s=30.0)
    assert finished.returncode == 2
    [line] = error_lines(finished)
    assert line.startswith(f'record: error: no publisher on {topic} within 1 s')
    assert 'Traceback' not in finished.stderr
    assert not (tmp_path / 'bag').exists()


def test_an_interrupt_while_waiting_for_topics_exits_130_and_writes_nothing(
        tmp_path: Path) -> None:
    with record('-o', tmp_path / 'bag', f'/nobody_{uuid.uuid4().hex[:8]}') as recorder:
        assert wait_for(lambda: 'waiting' in recorder.output()[1], timeout_s=30.0)
        finished = recorder.stop(signal.SIGINT)
    assert finished.returncode == 130
    assert 'no bag written' in finished.stderr
    assert not (tmp_path / 'bag').exists()
