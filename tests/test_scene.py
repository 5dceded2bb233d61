"""The Foxglove 3-D scene in every case log: transforms and poses equal /state, every message
validates against Foxglove's official jsonschema, the airframe and paths are the logged data; and the
bulk MCAP writer's files read back through the chunk indexes as through a plain stream."""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from quadstudy.results import mcapfile, scene
from quadstudy.results.mcaplog import encode_case_log, read_case_log, to_trajectory, write_case_log
from quadstudy.results.scene import BODY, ROTOR_POSITIONS, SCENE_TOPICS, WORLD
from quadstudy.results.trajectory import Trajectory
from quadstudy.run.runner import run_study
from quadstudy.study.definition import load_study
from quadstudy.vehicle.model import rotation_zyx
from quadstudy.vehicle.params import QuadParams

# A short nonlinear flight along the 3-D path, so the attitude is far from level at times.
STUDY = """
study: fly
base:
  duration: 4.0
  plant: nonlinear
  parameters: {mass: 2.0}
  reference: {kind: path3d}
  controller: {kind: mpc, horizon: 5}
"""


@pytest.fixture(scope="module")
def flown(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("scene")
    (root / "fly.yaml").write_text(STUDY)
    run_study(load_study(root / "fly.yaml"), root / "results")
    (log,) = (root / "results" / "fly").glob("*.mcap")
    return log


def scene_messages(path: Path) -> dict[str, list]:
    """topic -> [(schema, message, decoded JSON)] of the scene topics, in file order."""
    found: dict[str, list] = {topic: [] for topic in SCENE_TOPICS}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(topics=list(SCENE_TOPICS)):
            found[channel.topic].append((schema, message, json.loads(message.data)))
    return found


def rotation(q: dict) -> np.ndarray:
    """The rotation matrix of a unit quaternion {x, y, z, w}."""
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler_zyx(matrix: np.ndarray) -> np.ndarray:
    """(phi, theta, psi) of R_ZYX for |theta| < pi / 2."""
    return np.array(
        [
            np.arctan2(matrix[2, 1], matrix[2, 2]),
            -np.arcsin(matrix[2, 0]),
            np.arctan2(matrix[1, 0], matrix[0, 0]),
        ]
    )


def test_transforms_and_poses_equal_the_state_at_every_sample(flown):
    state = read_case_log(flown).topics["/state"]
    messages = scene_messages(flown)
    samples = len(state["x"])
    assert np.abs(state["phi"]).max() > 0.05 and np.abs(state["theta"]).max() > 0.05  # a real attitude
    for topic in ("/tf", "/body/pose"):
        assert len(messages[topic]) == samples
        for k, (_, message, body) in enumerate(messages[topic]):
            assert message.log_time == state["log_time_ns"][k]
            assert body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"] == message.log_time
            if topic == "/tf":
                assert (body["parent_frame_id"], body["child_frame_id"]) == (WORLD, BODY)
                position, orientation = body["translation"], body["rotation"]
            else:
                assert body["frame_id"] == WORLD
                position, orientation = body["pose"]["position"], body["pose"]["orientation"]
            assert [position[a] for a in "xyz"] == [state[a][k] for a in "xyz"]  # the logged floats, exactly
            angles = np.array([state[a][k] for a in ("phi", "theta", "psi")])
            np.testing.assert_allclose(rotation(orientation), rotation_zyx(*angles), atol=1e-12)
            np.testing.assert_allclose(euler_zyx(rotation(orientation)), angles, atol=1e-12)


def test_every_scene_message_validates_against_the_official_jsonschema(flown):
    for topic, entries in scene_messages(flown).items():
        assert entries, topic
        for schema, _, body in entries:
            vendored = json.loads(scene.schema_text(SCENE_TOPICS[topic]))
            assert (schema.name, schema.encoding) == (SCENE_TOPICS[topic], "jsonschema")
            assert json.loads(schema.data) == vendored
            jsonschema.Draft7Validator(vendored).validate(body)  # no $schema: draft-07, as Foxglove reads it


def test_paths_are_the_logged_reference_and_flown_positions(flown):
    topics = read_case_log(flown).topics
    (entry,) = scene_messages(flown)["/scene/paths"]
    entities = {entity["id"]: entity for entity in entry[2]["entities"]}
    assert entry[1].log_time == 0 and set(entities) == {"reference_path", "flown_path"}
    for entity_id, topic in (("reference_path", "/reference"), ("flown_path", "/state")):
        (line,) = entities[entity_id]["lines"]
        assert entities[entity_id]["frame_id"] == WORLD
        points = np.array([[p[a] for a in "xyz"] for p in line["points"]])
        np.testing.assert_array_equal(points, np.column_stack([topics[topic][a] for a in "xyz"]))


def test_thrust_arrows_sit_on_the_rotors_and_scale_with_the_total_thrust(flown):
    topics = read_case_log(flown).topics
    vehicle = QuadParams(mass=2.0)
    hover, arm = vehicle.hover_thrust_per_rotor, vehicle.arm_length
    entries = scene_messages(flown)["/scene/airframe"]
    for k, (_, _, body) in enumerate(entries):
        (entity,) = body["entities"]
        assert (entity["frame_id"], entity["frame_locked"]) == (BODY, True)
        for i, arrow in enumerate(entity["arrows"]):
            thrust = topics["/input"][f"F{i + 1}"][k] + hover
            np.testing.assert_allclose(arrow["shaft_length"], abs(thrust) * arm / hover, rtol=1e-12)
            position = arrow["pose"]["position"]
            assert [position[a] for a in "xyz"] == [arm * c for c in ROTOR_POSITIONS[i]]
            tip = rotation(arrow["pose"]["orientation"]) @ [1.0, 0.0, 0.0]  # arrows point along their x
            np.testing.assert_allclose(tip, [0.0, 0.0, np.sign(thrust)], atol=1e-12)


def test_a_log_rewritten_from_its_definition_keeps_the_vehicle_that_flew(flown, tmp_path):
    """The airframe comes from the definition's resolved parameters (mass 2 kg here), not from Table 1."""
    log = read_case_log(flown)
    copy = tmp_path / "copy.mcap"
    write_case_log(copy, to_trajectory(log), log.definition, log.versions)
    airframe = [body for _, _, body in scene_messages(flown)["/scene/airframe"]]
    assert [body for _, _, body in scene_messages(copy)["/scene/airframe"]] == airframe


def test_the_torque_equations_place_the_rotors():
    """SPEC section 1: roll torque l (F2 - F4), pitch torque l (F1 - F3): r x [0, 0, F]."""
    for i, position in enumerate(ROTOR_POSITIONS):
        torque = np.cross(position, [0.0, 0.0, 1.0])  # per newton of F_i, in arm lengths
        assert torque[0] == {1: 1.0, 3: -1.0}.get(i, 0.0) and torque[1] == {0: 1.0, 2: -1.0}.get(i, 0.0)


def _trajectory(samples: int) -> Trajectory:
    rng = np.random.default_rng(1)
    return Trajectory(
        time=np.arange(samples) * 0.05,
        state=rng.normal(size=(samples, 12)),
        reference=rng.normal(size=(samples, 4)),
        input=rng.normal(size=(samples, 4)),
        disturbance=np.zeros((samples, 3)),
        solver_status=["optimal"] * samples,
        solver_iterations=np.ones(samples, dtype=int),
        solve_time_us=np.ones(samples),
        cost=np.ones(samples),
        qp_solved=np.ones(samples, dtype=bool),
        active_constraints=np.zeros(samples, dtype=int),
        stage_cost=np.ones(samples),
    )


def test_a_file_of_many_chunks_reads_back_through_its_indexes_as_through_a_stream(tmp_path):
    path = tmp_path / "long.mcap"
    path.write_bytes(
        mcapfile.mcap_bytes(
            (
                mcapfile.ChannelDefinition("/a", "a", "jsonschema", b"{}", "json"),
                mcapfile.ChannelDefinition("/b", "b", "jsonschema", b"{}", "json"),
            ),
            mcapfile.Messages(  # channel by channel: the file has them in log-time order
                np.array([1, 1, 1, 1, 2]),
                np.array([0, 5, 5, 9, 5]),
                np.array([0, 1, 2, 3, 0]),
                [b'{"v":%d}' % i for i in range(4)] + [b"{}"],
            ),
            {"m": {"k": "v"}},
            library="test",
            chunk_size=60,
        )
    )
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        indexed = [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]
        summary = reader.get_summary()
    assert indexed == [
        ("/a", 0, 0, b'{"v":0}'),
        ("/a", 5, 1, b'{"v":1}'),
        ("/a", 5, 2, b'{"v":2}'),
        ("/b", 5, 0, b"{}"),
        ("/a", 9, 3, b'{"v":3}'),
    ]
    assert len(summary.chunk_indexes) > 1 and summary.statistics.message_count == 5
    with open(path, "rb") as stream:
        streamed = [
            (r.channel_id, r.log_time, r.sequence, r.data)
            for r in StreamReader(stream).records
            if isinstance(r, Message)
        ]
    assert [(("/a", "/b")[c - 1], t, s, d) for c, t, s, d in streamed] == indexed


def test_a_long_case_log_spans_chunks_and_reads_back(tmp_path):
    write_case_log(tmp_path / "case.mcap", _trajectory(2000), {"id": "long"}, {})
    with open(tmp_path / "case.mcap", "rb") as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) > 1
    back = read_case_log(tmp_path / "case.mcap").topics["/state"]
    np.testing.assert_array_equal(back["x"], _trajectory(2000).state[:, 0])


def test_a_case_without_samples_has_the_scene_channels_and_no_scene_message():
    data = encode_case_log(replace(_trajectory(0), status="failed", message="boom"), {"id": "none"}, {})
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert set(SCENE_TOPICS) <= {c.topic for c in summary.channels.values()}
    assert summary.statistics.message_count == 0


@pytest.mark.parametrize(
    "ids, times, match",
    [
        ([1, 2], [0, 1], "not one of the 1 channels"),
        ([0], [0], "not one of"),
        ([-1], [0], "not one of"),
        ([1, 1], [0], "differ in length"),
    ],
)
def test_messages_of_no_channel_or_of_unequal_lengths_are_refused(ids, times, match):
    channel = mcapfile.ChannelDefinition("/a", "a", "jsonschema", b"{}", "json")
    messages = mcapfile.Messages(np.array(ids), np.array(times), np.zeros(len(ids), int), [b"{}"] * len(ids))
    with pytest.raises(ValueError, match=match):
        mcapfile.mcap_bytes((channel,), messages, {}, library="test")
