"""`saeda session export --format mcap`: Foxglove's schemas in a file mcap's own reader reads,
and the map written beside it imports the file back with the same frames (byte for byte),
the same stamps from the session's start and the same window labels."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_checks import refused, runner
from dataset_helpers import make_session
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from ros_recordings import MAP_TOML, lidar_mm, radar_power, write_ros2_bag

from saeda_collect.cli.main import app
from saeda_collect.labels import LabelRequest, SessionLabels, load_session_labels, set_labels
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.windows import compute_windows

pytestmark = pytest.mark.slow


def labelled_session(tmp_path):
    """A 12 s captured session (three 5 s windows), window 1 relabelled by an annotator."""
    path = make_session(tmp_path / "sessions", "tiles", seconds=12.0)
    set_labels(SessionLabels(path), [LabelRequest("wet_tiles", window=1)], "annotator")
    return path


def imported_session(tmp_path):
    """A session imported from a ROS 2 bag: float32 radar, lidar converted from metres."""
    bag = write_ros2_bag(tmp_path / "bag", "mcap", lidar_mm(6 * 17), radar_power(6 * 8))
    (tmp_path / "map.toml").write_text(MAP_TOML.format(clock="header", radar_shape="61, 96"))
    result = runner.invoke(app, ["session", "import", str(bag), "--map", str(tmp_path / "map.toml"), "--out", str(tmp_path / "sessions")])
    assert result.exit_code == 0, result.output
    return next((tmp_path / "sessions").iterdir())


def round_trip(tmp_path, original):
    out = tmp_path / "export" / "session.mcap"
    out.parent.mkdir()
    result = runner.invoke(app, ["session", "export", str(original), "--format", "mcap", "--out", str(out)])
    assert result.exit_code == 0, result.output
    again = tmp_path / "again"
    result = runner.invoke(app, ["session", "import", str(out), "--map", str(out.with_name("session.map.toml")), "--out", str(again)])
    assert result.exit_code == 0 and "warning" not in result.output, result.output
    return out, next(again.iterdir())


def labels_by_window(path):
    session = Session(path)
    state = load_session_labels(session)
    return [(w.start_s, w.end_s, state.label(w.id)) for w in compute_windows(session, state.window_params)]


@pytest.mark.parametrize("make", [labelled_session, imported_session], ids=["captured", "imported"])
def test_export_then_import_gives_the_same_frames_stamps_and_labels(tmp_path, make):
    original = make(tmp_path)
    _, copy = round_trip(tmp_path, original)
    assert verify(copy) == []
    a, b = Session(original), Session(copy)
    for sensor in a.sensors:
        assert b.frames(sensor).dtype == a.frames(sensor).dtype
        assert b.frames(sensor)[:].tobytes() == a.frames(sensor)[:].tobytes()
        assert np.array_equal(b.stamps_ns(sensor) - b.start_ns, a.stamps_ns(sensor) - a.start_ns)
        stored_a, stored_b = a.info(sensor).to_json(), b.info(sensor).to_json()
        assert {k: stored_b[k] for k in ("units", "invalid_min", "shape")} == {
            k: stored_a.get(k, stored_b[k]) for k in ("units", "invalid_min", "shape")
        }
    assert b.label == a.label and labels_by_window(copy) == labels_by_window(original)
    assert b.record.clock.stop_monotonic_ns - b.start_ns == a.record.clock.stop_monotonic_ns - a.start_ns


def test_the_export_holds_foxglove_images_label_events_and_the_capture_stats(tmp_path):
    original = labelled_session(tmp_path)
    out, _ = round_trip(tmp_path, original)
    with open(out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name if c.schema_id else None for c in summary.channels.values()}
        assert schemas == {
            "/lidar": "foxglove.RawImage",
            "/radar": "foxglove.RawImage",
            "/saeda/labels": "foxglove.Event",
            "/saeda/session": None,
            "/saeda/capture_stats": None,
        }
        decoded = {}
        for _schema, channel, _message, value in reader.iter_decoded_messages(topics=["/lidar", "/saeda/labels"]):
            decoded.setdefault(channel.topic, []).append(value)
        stats = [json.loads(m.data) for _, c, m in reader.iter_messages(topics=["/saeda/capture_stats"])]
    session = Session(original)
    first = decoded["/lidar"][0]
    assert (first.encoding, first.height, first.width) == ("16UC1", 6, 16)
    assert np.frombuffer(first.data, "<u2").reshape(6, 16).tolist() == session.frames("lidar")[0].tolist()
    assert [{kv.key: kv.value for kv in e.metadata}["label"] for e in decoded["/saeda/labels"]] == ["tiles", "wet_tiles", "tiles"]
    stored = session.record.to_json()
    assert stats == [{"stats": stored["stats"], "events": stored["events"]}]


def test_an_existing_output_is_refused(tmp_path):
    original = make_session(tmp_path / "sessions", "tiles", seconds=6.0)
    (tmp_path / "x.mcap").write_bytes(b"keep")
    refused(["session", "export", original, "--out", tmp_path / "x.mcap"], ["x.mcap", "already exists"])
    assert (tmp_path / "x.mcap").read_bytes() == b"keep"
