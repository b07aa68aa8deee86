"""bagio: MCAP writer with embedded definitions, no-overwrite, AnyReader/rclpy read-back."""
import pathlib

import numpy as np
import pytest
import yaml

from ring_sensor_analysis import bagio

ACCEL = 'ring_sensor_msgs/msg/AccelChunk'


@pytest.fixture(scope='module')
def store():
    return bagio.make_typestore()


def _chunk(store, seq, n=500, rate=10_000.0):
    x = np.sin(np.arange(n) * 0.1 + seq).astype(np.float32)
    hdr = bagio.new_message(store, 'std_msgs/msg/Header',
                            stamp=bagio.stamp_from_ns(store, seq * 50_000_000),
                            frame_id='accel_link')
    return bagio.new_message(store, ACCEL, header=hdr, sequence=seq,
                             first_sample_index=seq * n, sample_rate=rate, x=x)


def _write_bag(path, store, n_msgs=20, compression='none', overwrite=False):
    with bagio.BagWriter(path, typestore=store, compression=compression,
                         overwrite=overwrite) as writer:
        writer.add_topic('/ring/accel', ACCEL, qos=bagio.qos_profile(True, 50))
        for i in range(n_msgs):
            writer.write('/ring/accel', i * 50_000_000, _chunk(store, i))
    return path


def test_typestore_has_every_project_message(store):
    msg_dir = pathlib.Path(__file__).resolve().parents[2] / 'ring_sensor_msgs' / 'msg'
    names = sorted(p.stem for p in msg_dir.glob('*.msg'))
    assert names, 'source tree has no .msg files'
    for name in names:
        assert f'ring_sensor_msgs/msg/{name}' in store.fielddefs
    # the constants of the .msg file are part of the registered type
    assert store.types[ACCEL].AXIS_Z == 2


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_round_trip_mcap_with_embedded_definitions(tmp_path, store, compression):
    bag = _write_bag(tmp_path / 'bag', store, compression=compression)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == 20
    assert (bag / 'bag.mcap').is_file()
    # The definition is inside the MCAP file, so a reader that knows nothing of the
    # project (AnyReader with its default store) can decode the custom type.
    assert b'float32[] x' in (bag / 'bag.mcap').read_bytes() or compression == 'zstd'
    msgs = list(bagio.read_messages(bag))
    assert [m.sequence for _, _, _, m in msgs] == list(range(20))
    first = msgs[3][3]
    assert first.header.frame_id == 'accel_link'
    assert first.first_sample_index == 1500
    np.testing.assert_allclose(first.x, np.sin(np.arange(500) * 0.1 + 3), atol=1e-6)
    assert bagio.bag_topics(bag) == {'/ring/accel': (ACCEL, 20)}


def test_anyreader_registers_types_from_the_bag_itself(tmp_path, store):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    bag = _write_bag(tmp_path / 'bag', store, n_msgs=3)
    plain = get_typestore(Stores.ROS2_JAZZY)          # no ring_sensor_msgs in it
    assert ACCEL not in plain.fielddefs
    with AnyReader([bag], default_typestore=plain) as reader:
        conn = reader.connections[0]
        assert conn.msgtype == ACCEL
        seqs = [reader.deserialize(raw, conn.msgtype).sequence
                for conn, _, raw in reader.messages()]
    assert seqs == [0, 1, 2]


def test_rclpy_deserialize_message_reads_bag_bytes(tmp_path, store):
    rclpy_serialization = pytest.importorskip('rclpy.serialization')
    from ring_sensor_msgs.msg import AccelChunk
    bag = _write_bag(tmp_path / 'bag', store, n_msgs=4)
    out = [rclpy_serialization.deserialize_message(raw, AccelChunk)
           for _, _, _, raw in bagio.read_messages(bag, raw=True)]
    assert [m.sequence for m in out] == [0, 1, 2, 3]
    assert out[2].sample_rate == 10_000.0
    assert len(out[2].x) == 500 and len(out[2].y) == 0


def test_refuses_to_overwrite_existing_bag(tmp_path, store):
    bag = _write_bag(tmp_path / 'bag', store, n_msgs=5)
    before = (bag / 'bag.mcap').read_bytes()
    with pytest.raises(bagio.BagExistsError, match='exists already'):
        _write_bag(bag, store, n_msgs=2)
    assert (bag / 'bag.mcap').read_bytes() == before        # untouched
    _write_bag(bag, store, n_msgs=2, overwrite=True)
    assert bagio.bag_topics(bag)['/ring/accel'][1] == 2


def test_overwrite_never_deletes_a_non_bag_directory(tmp_path, store):
    precious = tmp_path / 'notabag'
    precious.mkdir()
    (precious / 'thesis.txt').write_text('keep me')
    with pytest.raises(bagio.BagExistsError, match='not a rosbag2 directory'):
        _write_bag(precious, store, overwrite=True)
    assert (precious / 'thesis.txt').read_text() == 'keep me'


def test_bad_fields_and_types_are_named(store, tmp_path):
    with pytest.raises(bagio.BagError, match='no field.*velocity'):
        bagio.new_message(store, ACCEL, velocity=1.0)
    with pytest.raises(bagio.BagError, match='unknown message type'):
        bagio.new_message(store, 'nope_msgs/msg/Nothing')
    with bagio.BagWriter(tmp_path / 'b', typestore=store) as writer:
        with pytest.raises(bagio.BagError, match='no definition'):
            writer.add_topic('/x', 'nope_msgs/msg/Nothing')
        with pytest.raises(bagio.BagError, match='not added'):
            writer.write_raw('/y', 0, b'')
    with pytest.raises(ValueError, match='compression'):
        bagio.BagWriter(tmp_path / 'c', compression='lz5')


def test_reading_a_missing_bag_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match='does not exist'):
        list(bagio.read_messages(tmp_path / 'missing'))
