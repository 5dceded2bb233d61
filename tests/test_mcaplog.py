"""MCAP case logs: round trip, jsonschemas, metadata, atomic writes, file layout."""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader

from quadstudy.results import mcaplog
from quadstudy.results.atomic import OutputError
from quadstudy.results.jsonrows import TokenTable, TopicRows, fill_topics
from quadstudy.results.mcaplog import (
    TOPIC_SCHEMAS,
    encode_case_log,
    read_case_log,
    to_trajectory,
    write_case_log,
)
from quadstudy.results.scene import SCENE_TOPICS
from quadstudy.results.trajectory import STATE_NAMES, Trajectory

TOPICS = ("/state", "/reference", "/input", "/solver", "/disturbance")
DEFINITION = {"id": "step_mpc_N10", "controller": {"kind": "mpc", "N": 10}, "Ts": 0.2, "T": 20.0}
VERSIONS = {"quadstudy": "0.1.0", "numpy": np.__version__}


def make_trajectory(samples: int = 101, measurement: bool = True, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    k = np.arange(samples)
    cost = rng.uniform(0.0, 10.0, samples)
    cost[::7] = np.nan  # no V* at those steps
    stage_cost = rng.uniform(0.0, 1.0, samples)
    stage_cost[3::11] = np.inf
    statuses = ("optimal", "optimal_inaccurate", "none", "max_iterations")
    return Trajectory(
        time=k * 0.2,
        state=rng.normal(size=(samples, 12)),
        reference=rng.normal(size=(samples, 4)),
        input=rng.normal(size=(samples, 4)) * 1e-3,
        disturbance=rng.normal(size=(samples, 3)),
        solver_status=[statuses[i % len(statuses)] for i in range(samples)],
        solver_iterations=(k % 13).astype(np.int64),
        solve_time_us=rng.uniform(5.0, 500.0, samples),
        cost=cost,
        qp_solved=k % 3 == 0,
        active_constraints=k % 5,
        stage_cost=stage_cost,
        measurement=rng.normal(size=(samples, 12)) if measurement else None,
        status="ok",
        message="",
    )


def raw_messages(path: Path, scene_topics: bool = False) -> list[tuple[str, object, object]]:
    """(topic, schema, message) in file order, read with the mcap package directly; the Foxglove
    scene's topics (tests/test_scene.py) only when ``scene_topics``."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        return [
            (c.topic, s, m)
            for s, c, m in reader.iter_messages(log_time_order=False)
            if scene_topics or c.topic not in SCENE_TOPICS
        ]


def reject_constant(name: str):
    raise ValueError(f"non-standard JSON constant {name}")


def check_against_schema(message: dict, schema: dict) -> None:
    """The subset of jsonschema the logs use: type, required, additionalProperties, minimum."""
    kinds = {
        "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
        "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
        "boolean": lambda v: isinstance(v, bool),
        "string": lambda v: isinstance(v, str),
        "null": lambda v: v is None,
    }
    assert isinstance(message, dict)
    assert set(schema["required"]) <= set(message)
    assert set(message) <= set(schema["properties"])  # additionalProperties: false
    for name, value in message.items():
        spec = schema["properties"][name]
        types = [spec["type"]] if isinstance(spec["type"], str) else spec["type"]
        assert any(kinds[t](value) for t in types), (name, value, types)
        if "minimum" in spec:
            assert value >= spec["minimum"]


@pytest.fixture
def log_path(tmp_path: Path) -> Path:
    path = tmp_path / "case.mcap"
    write_case_log(path, make_trajectory(), DEFINITION, VERSIONS)
    return path


def test_round_trip_values(log_path: Path):
    traj = make_trajectory()
    log = read_case_log(log_path)
    back = to_trajectory(log)
    for name in ("state", "reference", "input", "disturbance", "measurement", "solve_time_us"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name), err_msg=name)
    np.testing.assert_allclose(back.time, traj.time, rtol=0, atol=1e-9)
    # non-finite V* and stage cost are null in the file and NaN after reading back
    np.testing.assert_array_equal(back.cost, traj.cost)
    assert np.isnan(back.cost[::7]).all()
    expected_stage = np.where(np.isfinite(traj.stage_cost), traj.stage_cost, np.nan)
    np.testing.assert_array_equal(back.stage_cost, expected_stage)
    assert back.solver_status == traj.solver_status
    assert all(isinstance(s, str) for s in back.solver_status)
    np.testing.assert_array_equal(back.solver_iterations, traj.solver_iterations)
    np.testing.assert_array_equal(back.active_constraints, traj.active_constraints)
    np.testing.assert_array_equal(back.qp_solved, traj.qp_solved)
    assert back.solver_iterations.dtype == np.int64 and back.qp_solved.dtype == bool
    assert (back.status, back.message) == ("ok", "")


def test_topics_are_named_field_arrays(log_path: Path):
    traj = make_trajectory()
    log = read_case_log(log_path)
    assert set(log.topics) == set(TOPICS) | {"/measurement"}
    np.testing.assert_array_equal(log.topics["/state"]["z"], traj.state[:, 2])
    np.testing.assert_array_equal(log.topics["/input"]["F3"], traj.input[:, 2])
    np.testing.assert_array_equal(log.topics["/disturbance"]["fy"], traj.disturbance[:, 1])
    np.testing.assert_array_equal(log.topics["/reference"]["psi"], traj.reference[:, 3])
    expected_ns = [int(round(t * 1e9)) for t in traj.time.tolist()]
    for topic, fields in log.topics.items():
        assert set(fields) == set(TOPIC_SCHEMAS[topic]["properties"]) | {"log_time_ns"}
        assert fields["log_time_ns"].tolist() == expected_ns, topic


def test_metadata(log_path: Path):
    log = read_case_log(log_path)
    assert log.definition == DEFINITION
    assert (log.case_id, log.status, log.message) == ("step_mpc_N10", "ok", "")
    assert log.versions == VERSIONS
    with open(log_path, "rb") as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert set(records) == {"case", "versions"}
    assert set(records["case"]) == {"id", "status", "message", "definition"}
    assert json.loads(records["case"]["definition"]) == DEFINITION


def test_case_status_message_and_explicit_id(tmp_path: Path):
    traj = replace(make_trajectory(40), status="diverged", message="|z| > 1e3 at k = 40")
    path = tmp_path / "c.mcap"
    write_case_log(path, traj, {"name": "no id here"}, {}, case_id="chirp_pid")
    log = read_case_log(path)
    assert (log.case_id, log.status, log.message) == ("chirp_pid", "diverged", traj.message)
    assert log.versions == {}
    assert to_trajectory(log).samples == 40


def test_schemas_are_strict_jsonschemas():
    assert set(TOPIC_SCHEMAS) == set(TOPICS) | {"/measurement"}
    for topic, schema in TOPIC_SCHEMAS.items():
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema", topic
        assert schema["type"] == "object"
        assert schema["additionalProperties"] is False
        assert schema["required"] == list(schema["properties"])
        assert all("type" in spec for spec in schema["properties"].values()), topic
    assert list(TOPIC_SCHEMAS["/state"]["properties"]) == list(STATE_NAMES)
    assert list(TOPIC_SCHEMAS["/input"]["properties"]) == ["F1", "F2", "F3", "F4"]
    solver = TOPIC_SCHEMAS["/solver"]["properties"]
    assert solver["cost"]["type"] == ["number", "null"]
    assert solver["iterations"]["type"] == "integer"
    assert solver["qp_solved"]["type"] == "boolean"


def test_every_message_validates_against_its_channel_schema(log_path: Path):
    try:
        import jsonschema
    except ImportError:  # not a dependency: the hand check below covers the subset we use
        jsonschema = None
    messages = raw_messages(log_path)
    assert len(messages) == 101 * 6
    for topic, schema, message in messages:
        assert schema.encoding == "jsonschema"
        file_schema = json.loads(schema.data)
        assert file_schema == TOPIC_SCHEMAS[topic]
        payload = json.loads(message.data, parse_constant=reject_constant)  # no NaN / Infinity
        check_against_schema(payload, file_schema)
        if jsonschema is not None:
            jsonschema.Draft202012Validator(file_schema).validate(payload)
    nulls = [json.loads(m.data)["cost"] for t, _, m in messages if t == "/solver"]
    assert nulls.count(None) == len(range(0, 101, 7))


def test_message_times_order_and_channels(log_path: Path):
    traj = make_trajectory()
    messages = raw_messages(log_path)
    order = ("/state", "/reference", "/input", "/solver", "/disturbance", "/measurement")
    assert [t for t, _, _ in messages] == list(order) * 101
    for i, (_, _, message) in enumerate(messages):
        k = i // len(order)
        assert message.log_time == message.publish_time == int(round(traj.time[k] * 1e9))
        assert message.sequence == k
    with open(log_path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        header = reader.get_header()
    assert header.library.startswith("quadstudy/")
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}
    assert (
        summary.statistics.message_count == 606 + 3 * 101 + 1
    )  # and the scene: 3 topics per sample, paths once
    assert summary.statistics.message_end_time == 20_000_000_000
    assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert len(summary.metadata_indexes) == 2


def test_measurement_topic_only_when_present(tmp_path: Path):
    path = tmp_path / "noiseless.mcap"
    write_case_log(path, make_trajectory(measurement=False), DEFINITION, VERSIONS)
    log = read_case_log(path)
    assert set(log.topics) == set(TOPICS)
    assert to_trajectory(log).measurement is None
    assert {t for t, _, _ in raw_messages(path, scene_topics=True)} == set(TOPICS) | set(SCENE_TOPICS)


def test_empty_failed_case_round_trips(tmp_path: Path):
    traj = replace(make_trajectory(0), status="failed", message="ValueError: bad horizon")
    path = tmp_path / "failed.mcap"
    write_case_log(path, traj, DEFINITION, VERSIONS)
    back = to_trajectory(read_case_log(path))
    assert back.samples == 0 and back.state.shape == (0, 12) and back.measurement.shape == (0, 12)
    assert (back.status, back.message) == ("failed", traj.message)


@pytest.mark.parametrize(
    "field, index",
    [
        ("state", (5, 2)),
        ("input", (0, 3)),
        ("reference", (100, 0)),
        ("disturbance", (7, 1)),
        ("measurement", (9, 11)),
        ("time", (4,)),
        ("solve_time_us", (3,)),
    ],
)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_data_is_refused_and_leaves_the_old_file(tmp_path, field, index, bad):
    path = tmp_path / "case.mcap"
    path.write_bytes(b"previous contents")
    traj = make_trajectory()
    values = np.array(getattr(traj, field), dtype=float)
    values[index] = bad
    with pytest.raises(ValueError, match=field):
        write_case_log(path, replace(traj, **{field: values}), DEFINITION, VERSIONS)
    assert path.read_bytes() == b"previous contents"
    assert os.listdir(tmp_path) == ["case.mcap"]


def test_failure_while_writing_removes_the_temporary_file(tmp_path, monkeypatch):
    path = tmp_path / "case.mcap"
    path.write_bytes(b"previous contents")

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken_fsync)  # wherever the write happens
    with pytest.raises(OutputError, match="case.mcap: disk full"):  # the path and what happened
        write_case_log(path, make_trajectory(), DEFINITION, VERSIONS)
    assert path.read_bytes() == b"previous contents"
    assert os.listdir(tmp_path) == ["case.mcap"]


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path: Path):
    path = tmp_path / "case.mcap"
    path.write_bytes(b"previous contents")
    write_case_log(path, make_trajectory(), DEFINITION, VERSIONS)
    assert os.listdir(tmp_path) == ["case.mcap"]
    assert read_case_log(path).case_id == "step_mpc_N10"


@pytest.mark.parametrize(
    "change, match",
    [
        ({"state": np.zeros((101, 11))}, "state has shape"),
        ({"solver_status": ["optimal"] * 100}, "solver_status"),
        ({"solver_iterations": np.full(101, 1.5)}, "solver_iterations"),
        ({"active_constraints": -np.ones(101, dtype=int)}, "active_constraints"),
        ({"status": "exploded"}, "status"),
        ({"time": np.arange(101)[::-1] * 0.2}, "non-decreasing"),
    ],
)
def test_inconsistent_trajectories_are_refused(tmp_path, change, match):
    with pytest.raises(ValueError, match=match):
        write_case_log(tmp_path / "c.mcap", replace(make_trajectory(), **change), DEFINITION, {})
    assert os.listdir(tmp_path) == []


def test_definition_and_versions_are_checked(tmp_path: Path):
    traj = make_trajectory(3)
    with pytest.raises(ValueError, match="case id"):
        write_case_log(tmp_path / "a.mcap", traj, {"N": 10}, {})
    with pytest.raises(ValueError):  # NaN is not JSON
        write_case_log(tmp_path / "b.mcap", traj, {"id": "a", "q": float("nan")}, {})
    with pytest.raises(TypeError):
        write_case_log(tmp_path / "c.mcap", traj, DEFINITION, {"numpy": (2, 0)})
    assert os.listdir(tmp_path) == []
    # numpy values in a definition are converted
    write_case_log(tmp_path / "d.mcap", traj, {"id": "d", "Q": np.eye(2), "N": np.int64(4)}, {})
    expected = {"id": "d", "Q": [[1, 0], [0, 1]], "N": 4}
    assert read_case_log(tmp_path / "d.mcap").definition == expected


def test_row_template_writes_json_that_reads_back_every_float_exactly():
    names = ("a", "b", "c", "d", "e", "f")
    rows = np.array(
        [[1e-5, 1e300, -0.0, 5e-324, 0.1 + 0.2, 3.0], [-1.5e-300, 2.0**53 + 2, 1 / 3, -7.0, 1e16, 0.0]]
    )
    table = TokenTable()
    topic = TopicRows("/t", mcaplog._row_template(names), table.numbers(rows))
    messages = fill_topics(len(rows), [topic], table)
    for message, row in zip(messages, rows.tolist(), strict=False):
        back = json.loads(message, parse_constant=reject_constant)
        assert list(back) == list(names) and list(back.values()) == row
        assert [math.copysign(1.0, v) for v in back.values()] == [math.copysign(1.0, v) for v in row]


def test_topic_rows_parse_alike_with_or_without_nan_tokens():
    """Rows are parsed by orjson; a log whose rows hold NaN (json's token, which orjson refuses) is
    still read, by json, to the same columns."""
    from quadstudy.results.mcaplog import _decode

    properties = {"cost": {"type": ["number", "null"]}, "step": {"type": "integer"}}
    strict = _decode([b'{"cost":null,"step":0}', b'{"cost":0.1,"step":1}'], properties)
    loose = _decode([b'{"cost":NaN,"step":0}', b'{"cost":0.1,"step":1}'], properties)
    for columns in (strict, loose):
        assert np.isnan(columns["cost"][0]) and columns["cost"][1] == 0.1
        assert columns["step"].tolist() == [0, 1]


def _all_caches(*modules) -> list:
    """The functools caches of ``modules``' functions (their per-process parts of a log)."""
    return [f for m in modules for f in vars(m).values() if callable(getattr(f, "cache_clear", None))]


def _captured_mcap_call(monkeypatch, encode) -> tuple:
    """The arguments ``encode()`` hands ``mcap_bytes``, and the bytes it returns."""
    calls = []
    real = mcaplog.mcap_bytes
    monkeypatch.setattr(mcaplog, "mcap_bytes", lambda *a, **k: calls.append((a, k)) or real(*a, **k))
    data = encode()
    monkeypatch.undo()
    return calls[0], data


def test_a_log_has_the_same_bytes_from_fresh_and_from_warm_per_process_caches():
    """The schema and channel records, the Header, the versions record, the airframe, the sample
    stamps, the message order and the repeated templates are kept per process: a log written from
    them is the log written from scratch, also after logs of other lengths and vehicles."""
    from quadstudy.results import jsonrows, mcapfile, scene

    caches = _all_caches(mcaplog, mcapfile, scene, jsonrows)
    assert len(caches) >= 8
    definition = {**DEFINITION, "parameters": {"mass": 1.5, "arm_length": 0.3}}
    for cache in caches:
        cache.cache_clear()
    fresh = [encode_case_log(make_trajectory(n), definition, VERSIONS) for n in (101, 7)]
    encode_case_log(make_trajectory(50, measurement=False), DEFINITION, {"numpy": "0"})
    warm = [encode_case_log(make_trajectory(n), definition, VERSIONS) for n in (101, 7)]
    assert fresh == warm


def test_messages_handed_over_in_any_order_give_the_same_file(monkeypatch):
    """encode_case_log hands the messages over sample by sample, mcap_bytes sorts them into file order
    (by log time, then channel): handed over channel by channel (the order of the mcap Writer's
    callers) the file is the same, also when samples share a time (then sample order is not file order)."""
    from quadstudy.results.mcapfile import Messages

    repeated = make_trajectory(20)
    repeated.time = np.repeat(np.arange(10) * 0.2, 2)
    for traj in (make_trajectory(30), repeated):
        ((channels, messages, records), kwargs), data = _captured_mcap_call(
            monkeypatch, lambda t=traj: encode_case_log(t, DEFINITION, VERSIONS)
        )
        by_channel = np.argsort(messages.channel, kind="stable")
        reordered = Messages(
            messages.channel[by_channel],
            messages.log_time_ns[by_channel],
            messages.sequence[by_channel],
            [messages.payloads[i] for i in by_channel.tolist()],
        )
        assert mcaplog.mcap_bytes(channels, reordered, records, **kwargs) == data
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    order = [(m.log_time, m.channel_id) for _, _, m in reader.iter_messages(log_time_order=False)]
    assert order == sorted(order)


def test_every_message_is_the_text_orjson_gives_its_object():
    """Filled from templates and number tokens, each message is still exactly orjson's compact JSON of
    what it holds (shortest round-trip floats, fields in schema order): also the scene's."""
    traj = make_trajectory(40)
    traj.solver_status[5] = 'odd, "quoted"\nline é'  # a status is a JSON string, never split apart
    data = encode_case_log(traj, DEFINITION, VERSIONS)
    payloads = [m.data for _, _, m in make_reader(io.BytesIO(data), validate_crcs=True).iter_messages()]
    assert len(payloads) == 40 * 9 + 1  # 6 data topics, 3 scene topics per sample, the paths once
    assert all(orjson.dumps(orjson.loads(p)) == p for p in payloads)
    assert read_case_log(data).topics["/solver"]["status"][5] == traj.solver_status[5]


def test_only_short_repeated_templates_are_kept(monkeypatch):
    """A long case's repeated message templates are built for it, not kept (16 long cases held ~1 GB)."""
    from quadstudy.results import jsonrows

    jsonrows._cached_joined.cache_clear()
    monkeypatch.setattr(jsonrows, "CACHED_TEMPLATE_BYTES", 1000)
    templates = (b'{"a":%s}', b'{"b":%s}')
    assert jsonrows._repeated(templates, 10) == jsonrows._ROW_END.join(templates * 10)
    assert jsonrows._cached_joined.cache_info().currsize == 1
    assert jsonrows._repeated(templates, 1000) == jsonrows._ROW_END.join(templates * 1000)
    assert jsonrows._cached_joined.cache_info().currsize == 1
