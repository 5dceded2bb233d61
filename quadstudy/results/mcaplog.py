"""MCAP case logs laid out for Foxglove: one file per case, JSON messages, a jsonschema per channel.

Layout of one file:

- Channels with message encoding ``json`` and schema encoding ``jsonschema`` (draft 2020-12, every
  property typed, all required, no additional properties; ``TOPIC_SCHEMAS``), flat named scalars:
  ``/state`` (``STATE_NAMES``), ``/reference`` (``OUTPUT_NAMES``), ``/input`` (``INPUT_NAMES``, N),
  ``/solver`` (status, iterations, solve_time_us, cost = V* or null, qp_solved, active_constraints,
  stage_cost or null), ``/disturbance`` (``FORCE_NAMES``, N), and ``/measurement``
  (``STATE_NAMES``) only when the case has a measurement.
- Foxglove's 3-D scene on its own topics in Foxglove's well-known schemas (``scene.SCENE_TOPICS``:
  ``/tf``, ``/body/pose``, ``/scene/airframe`` per sample, ``/scene/paths`` once; frames in
  ``scene``'s docstring), their schemas the official jsonschemas. ``read_case_log`` skips them.
- One message per topic per sample, in time order, per sample the topics in ``TOPIC_ORDER``;
  ``log_time = publish_time = int(round(t_k * 1e9))`` (simulation time in ns), ``sequence = k``.
- Metadata ``case``: ``id``, ``status``, ``message`` and ``definition`` (the resolved case as JSON
  text), plus ``solver`` (the QP backend's effective settings as JSON text) when the case used one;
  metadata ``versions``: package name -> version string.
- zstd-compressed chunks; summary, statistics and chunk/message/metadata indexes (the ``mcap``
  Writer's defaults, written in one pass by ``mcapfile.mcap_bytes``) plus the data-section CRC.

The JSON never holds NaN or Infinity: a non-finite V* or stage cost is written as null (read back as
NaN); a non-finite value anywhere else raises ValueError before anything is written. Files are
written atomically (``atomic.write_atomic``: temporary file in the same directory, fsync, ``os.replace``).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.writer import LIBRARY_IDENTIFIER

from quadstudy import __version__
from quadstudy.results import scene
from quadstudy.results.atomic import write_atomic
from quadstudy.results.jsonrows import TokenTable, TopicRows, fill_topics
from quadstudy.results.mcapfile import ChannelDefinition, Messages, mcap_bytes
from quadstudy.results.mcapscan import DamagedLog, Scan, scan
from quadstudy.results.trajectory import (
    CASE_STATUSES,
    FORCE_NAMES,
    INPUT_NAMES,
    OUTPUT_NAMES,
    STATE_NAMES,
    Trajectory,
)
from quadstudy.vehicle.params import ParameterOverrides, QuadParams

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
TOPIC_ORDER = ("/state", "/reference", "/input", "/solver", "/disturbance", "/measurement")
TIME_FIELD = "log_time_ns"  # the extra array read_case_log adds to every topic

_NUMBER = {"type": "number"}
_NULLABLE = {"type": ["number", "null"]}
_COUNT = {"type": "integer", "minimum": 0}
_STATE_UNITS = ("m",) * 3 + ("rad",) * 3 + ("m/s",) * 3 + ("rad/s",) * 3
_OUTPUT_UNITS = ("m", "m", "m", "rad")


def _object_schema(title: str, description: str, properties: dict[str, dict]) -> dict:
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


def _numbers(names: tuple[str, ...], units: tuple[str, ...]) -> dict[str, dict]:
    return {name: {**_NUMBER, "description": unit} for name, unit in zip(names, units, strict=False)}


#: topic -> jsonschema of its messages (also the schema data written into the file).
TOPIC_SCHEMAS: dict[str, dict] = {
    "/state": _object_schema("quadstudy.State", "True plant state x_k.", _numbers(STATE_NAMES, _STATE_UNITS)),
    "/reference": _object_schema(
        "quadstudy.Reference", "Output reference at t_k.", _numbers(OUTPUT_NAMES, _OUTPUT_UNITS)
    ),
    "/input": _object_schema(
        "quadstudy.Input",
        "Rotor thrust deviations from hover u_k, held over [t_k, t_k+1).",
        _numbers(INPUT_NAMES, ("N",) * len(INPUT_NAMES)),
    ),
    "/solver": _object_schema(
        "quadstudy.Solver",
        "The controller's step k.",
        {
            "status": {"type": "string", "description": "backend status, 'none' without a QP"},
            "iterations": {**_COUNT, "description": "QP iterations"},
            "solve_time_us": {**_NUMBER, "description": "wall time of update + solve (us)"},
            "cost": {**_NULLABLE, "description": "optimal MPC cost V*(k); null without one"},
            "qp_solved": {"type": "boolean", "description": "the QP solver ran"},
            "active_constraints": {**_COUNT, "description": "active inequality rows"},
            "stage_cost": {**_NULLABLE, "description": "l(x_k, u_k); null without one"},
        },
    ),
    "/disturbance": _object_schema(
        "quadstudy.Disturbance",
        "World-frame external force over [t_k, t_k+1).",
        _numbers(FORCE_NAMES, ("N",) * len(FORCE_NAMES)),
    ),
    "/measurement": _object_schema(
        "quadstudy.Measurement",
        "The state the controller saw (with noise).",
        _numbers(STATE_NAMES, _STATE_UNITS),
    ),
}


@dataclass
class CaseLog:
    """A case log read back: metadata and, per topic, one array per field.

    topics: topic -> field -> (K,) array; numbers float64 (null -> NaN), integers int64, booleans
    bool, strings str; plus ``log_time_ns`` (int64) per topic. E.g. ``log.topics["/state"]["z"]``.
    """

    definition: dict
    case_id: str
    status: str
    message: str
    versions: dict[str, str]
    topics: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    solver_settings: dict = field(default_factory=dict)


# ---------------------------------------------------------------- writing


def write_case_log(
    path: Path,
    trajectory: Trajectory,
    definition: dict,
    versions: dict[str, str],
    *,
    case_id: str | None = None,
    extra_metadata: dict[str, dict[str, str]] | None = None,
) -> None:
    """Write one case's MCAP log at ``path``, atomically (see the module docstring for the layout).

    definition: the full resolved case definition (JSON-serialisable; numpy scalars and arrays are
    converted). case_id: the ``id`` metadata; default ``definition["id"]``.
    versions: package name -> version string. extra_metadata: further metadata records (name ->
    str -> str), written after ``case`` and ``versions``. The 3-D airframe (arm length, hover thrust
    m g / 4) is the plant's vehicle: the definition's resolved ``parameters`` (Table 1 without them).
    Raises ValueError (nothing written, an existing ``path`` untouched) on non-finite data,
    inconsistent shapes, an unknown status, a missing case id or a definition that is not JSON
    (TypeError for a non-string version). Any failure while writing removes the temporary file.
    """
    data = encode_case_log(trajectory, definition, versions, case_id=case_id, extra_metadata=extra_metadata)
    write_atomic(path, data)


def encode_case_log(
    trajectory: Trajectory,
    definition: dict,
    versions: dict[str, str],
    *,
    case_id: str | None = None,
    extra_metadata: dict[str, dict[str, str]] | None = None,
) -> bytes:
    """The bytes of the MCAP log ``write_case_log`` writes (same arguments, same errors), for a
    process that computes a case while another one writes the file."""
    table = TokenTable()
    t_ns, topics = _data_topics(trajectory, table)
    records = {
        "case": _case_metadata(trajectory, definition, case_id),
        "versions": _versions_metadata(versions),
    }
    for name, record in (extra_metadata or {}).items():
        if name in records:
            raise ValueError(f"metadata record {name!r} is written by write_case_log itself")
        records[name] = _versions_metadata(record)
    arm_length, hover_thrust = _airframe(definition)
    state, reference = topics[0].index, topics[1].index  # /state, /reference: x, y, z first
    angles = np.asarray(trajectory.state, dtype=float)[:, 3:6]  # checked finite, as the input
    topics += scene.sample_topics(
        t_ns, state[:, :3], angles, trajectory.input, arm_length, hover_thrust, table
    )
    layout = _layout(tuple(topic.topic for topic in topics))
    payloads = fill_topics(len(t_ns), topics, table)
    if len(t_ns):  # /scene/paths: one message, at the first sample
        paths = scene.paths_message(int(t_ns[0]), reference[:, :3], state[:, :3], table)
        payloads.insert(layout.paths_at, paths)
    ids, sequences = _order(layout, len(t_ns))
    return mcap_bytes(
        layout.channels, Messages(ids, t_ns[sequences], sequences, payloads), records, library=_library()
    )


@functools.cache
def _library() -> str:
    return f"quadstudy/{__version__} (results/mcapfile.py, {LIBRARY_IDENTIFIER} records)"


@dataclass(frozen=True, eq=False)  # one per set of topics (``_layout``): hashed by identity
class _Layout:
    """The channels of a log (ids 1, 2, ... in this order) and where its messages go: per sample, a
    message of each topic with one per sample, ``/scene/paths``' one message in the first sample's."""

    channels: tuple[ChannelDefinition, ...]
    row_ids: tuple[int, ...]  # channel id of each topic with a message per sample
    paths_id: int  # the channel of ``/scene/paths``
    paths_at: int  # its message's place among the first sample's (ordered by channel id)


@functools.cache
def _layout(sample_topics: tuple[str, ...]) -> _Layout:
    """The layout of a log whose topics with a message per sample are ``sample_topics`` (the data
    topics, then the scene's): the data topics, then ``scene.SCENE_TOPICS`` in its order."""
    topics = [topic for topic in sample_topics if topic not in scene.SCENE_TOPICS] + list(scene.SCENE_TOPICS)
    channels = tuple(_channel(topic) for topic in topics)
    row_ids = tuple(topics.index(topic) + 1 for topic in sample_topics)
    paths_id = topics.index("/scene/paths") + 1
    return _Layout(channels, row_ids, paths_id, sum(i < paths_id for i in row_ids))


def _channel(topic: str) -> ChannelDefinition:
    if topic in scene.SCENE_TOPICS:
        title = scene.SCENE_TOPICS[topic]
        return ChannelDefinition(topic, title, "jsonschema", scene.schema_data(title), "json")
    return ChannelDefinition(topic, TOPIC_SCHEMAS[topic]["title"], "jsonschema", _schema_data(topic), "json")


@functools.lru_cache(maxsize=64)
def _order(layout: _Layout, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(M,) channel ids and sequence numbers (= sample k) of a log's messages sample by sample (file
    order when the times increase: ``mcap_bytes`` sorts them otherwise), read-only."""
    ids = np.tile(np.array(layout.row_ids, dtype=np.int64), samples)
    sequences = np.repeat(np.arange(samples, dtype=np.int64), len(layout.row_ids))
    if samples:
        ids = np.insert(ids, layout.paths_at, layout.paths_id)
        sequences = np.insert(sequences, layout.paths_at, 0)
    ids.flags.writeable = sequences.flags.writeable = False
    return ids, sequences


@functools.cache
def _schema_data(topic: str) -> bytes:
    return json.dumps(TOPIC_SCHEMAS[topic], separators=(",", ":"), ensure_ascii=False).encode()


def _airframe(definition: dict) -> tuple[float, float]:
    """The arm length (m) and hover thrust per rotor m g / 4 (N) of the vehicle that flew: the
    definition's resolved ``parameters`` on Table 1 (ValueError if invalid), once per process for
    each set of parameters that is JSON."""
    parameters = definition.get("parameters") or {}
    try:
        key = orjson.dumps(parameters, option=orjson.OPT_SORT_KEYS)
    except TypeError:  # not JSON (numpy values): validated as it is
        return _geometry(ParameterOverrides.model_validate(parameters).parameters())
    return _airframe_of(key)


@functools.lru_cache(maxsize=64)
def _airframe_of(parameters: bytes) -> tuple[float, float]:
    return _geometry(ParameterOverrides.model_validate(orjson.loads(parameters)).parameters())


def _geometry(vehicle: QuadParams) -> tuple[float, float]:
    return vehicle.arm_length, vehicle.hover_thrust_per_rotor


def _data_topics(traj: Trajectory, table: TokenTable) -> tuple[np.ndarray, list[TopicRows]]:
    """Validate the trajectory; its (K,) log times (int64 ns) and its data topics in ``TOPIC_ORDER``,
    their tokens added to ``table``."""
    time = _finite("time", traj.time, (None,))
    samples = len(time)
    if np.any(time[1:] < time[:-1]) or (samples and time[0] < 0):
        raise ValueError("trajectory.time must be non-negative and non-decreasing")
    t_ns = np.round(time * 1e9).astype(np.int64)  # rounds half to even, as Python's round
    floats = _float_arrays(traj, samples)
    solver = _solver_fields(traj, samples, table)
    index, columns = _float_tokens(floats, samples, table)
    blocks = {topic: index[:, columns[topic[1:]]] for topic in _FIELDS if topic[1:] in floats}
    solver_floats = index[:, columns["solve_time_us"].start : columns["stage_cost"].stop]
    blocks["/solver"] = _solver_index(solver, solver_floats)
    return t_ns, [
        TopicRows(topic, _row_template(_FIELDS[topic]), blocks[topic]) for topic in _FIELDS if topic in blocks
    ]


#: data topic -> its messages' fields in their order (topics in ``TOPIC_ORDER``), each a float of the
#: trajectory's array of the topic's name, but ``/solver``'s.
_FIELDS = {
    "/state": STATE_NAMES,
    "/reference": OUTPUT_NAMES,
    "/input": INPUT_NAMES,
    "/solver": tuple(TOPIC_SCHEMAS["/solver"]["properties"]),
    "/disturbance": FORCE_NAMES,
    "/measurement": STATE_NAMES,
}
_NULLABLE_FLOATS = ("cost", "stage_cost")  # no value: null
_NULL = b"null"


def _float_arrays(traj: Trajectory, samples: int) -> dict[str, np.ndarray]:
    """The trajectory's float arrays of the data topics, shapes checked, in message order per topic;
    solve time, cost and stage cost (K,) and adjacent, the others (K, n)."""
    floats = {
        name: _array(name, getattr(traj, name), (samples, len(_FIELDS[f"/{name}"])), float)
        for name in ("state", "reference", "input")
    }
    for name in ("solve_time_us", *_NULLABLE_FLOATS):
        floats[name] = _array(name, getattr(traj, name), (samples,), float)
    floats["disturbance"] = _array("disturbance", traj.disturbance, (samples, len(FORCE_NAMES)), float)
    if traj.measurement is not None:
        floats["measurement"] = _array("measurement", traj.measurement, (samples, len(STATE_NAMES)), float)
    return floats


def _float_tokens(
    floats: dict[str, np.ndarray], samples: int, table: TokenTable
) -> tuple[np.ndarray, dict[str, slice]]:
    """(K, n) token indices of every float side by side, written in one orjson call (a missing cost
    null), and each array's columns among them. ValueError naming the first non-finite entry of the
    first array holding one (``_finite``), the costs aside."""
    columns, blocks, start = {}, [], 0
    for name, array in floats.items():
        width = 1 if array.ndim == 1 else array.shape[1]
        columns[name], start = slice(start, start + width), start + width
        blocks.append(array.reshape(samples, width))
    numbers = np.concatenate(blocks, axis=1)
    finite = np.isfinite(numbers)
    nullable = slice(columns[_NULLABLE_FLOATS[0]].start, columns[_NULLABLE_FLOATS[-1]].stop)
    missing = ~finite[:, nullable]
    finite[:, nullable] = True
    if not finite.all():
        for name, array in floats.items():
            if name not in _NULLABLE_FLOATS:
                _finite(name, array, array.shape)
    index = table.numbers(numbers)
    if missing.any():
        index[:, nullable][missing] = table.texts([_NULL])[0]
    return index, columns


@functools.cache
def _row_template(names: tuple[str, ...]) -> bytes:
    """b'{"x":%s,"y":%s,...}' for plain identifier names (no JSON escaping needed), filled by
    ``jsonrows.fill_topics``."""
    if not all(name.isidentifier() and name.isascii() for name in names):
        raise ValueError(f"field names must be ASCII identifiers: {names}")
    return ("{" + ",".join(f'"{name}":%s' for name in names) + "}").encode()


class _SolverIndex(NamedTuple):
    """Token indices (``TokenTable``) of the ``/solver`` fields that are not floats: (K,) each."""

    status: np.ndarray
    iterations: np.ndarray
    qp_solved: np.ndarray
    active_constraints: np.ndarray


def _solver_index(solver: _SolverIndex, floats: np.ndarray) -> np.ndarray:
    """(K, 7) ``/solver`` token indices in its fields' order, from ``_solver_fields`` and the (K, 3)
    indices of solve time, cost and stage cost."""
    return np.column_stack(
        (
            solver.status,
            solver.iterations,
            floats[:, :2],  # solve_time_us, cost
            solver.qp_solved,
            solver.active_constraints,
            floats[:, 2:],  # stage_cost
        )
    )


def _solver_fields(traj: Trajectory, samples: int, table: TokenTable) -> _SolverIndex:
    """The ``/solver`` fields that are not floats, checked (JSON strings of the statuses,
    non-negative integers of the iterations and active constraints, booleans of qp_solved), their
    tokens added to ``table``."""
    status = list(traj.solver_status)
    if len(status) != samples or not all(isinstance(s, str) for s in status):
        raise ValueError(f"trajectory.solver_status must be {samples} strings")
    names = dict.fromkeys(status)  # each status once, in order of first appearance
    texts = table.texts([orjson.dumps(name) for name in names])  # JSON strings: may hold commas
    codes = dict(zip(names, texts.tolist(), strict=True))
    counts = np.empty((samples, 2), dtype=np.int64)
    counts[:, 0] = _counts("solver_iterations", traj.solver_iterations, samples)
    solved = _booleans("qp_solved", traj.qp_solved, samples)
    counts[:, 1] = _counts("active_constraints", traj.active_constraints, samples)
    count_index = table.numbers(counts)
    return _SolverIndex(
        np.fromiter(map(codes.__getitem__, status), dtype=np.int64, count=samples),
        count_index[:, 0],
        table.numbers(solved),
        count_index[:, 1],
    )


def _array(name: str, value: Any, shape: tuple, dtype=None) -> np.ndarray:
    """``value`` as an array of ``shape`` (None: any length); ValueError otherwise."""
    array = np.asarray(value, dtype=dtype)
    if array.ndim != len(shape) or any(n not in (None, m) for n, m in zip(shape, array.shape, strict=False)):
        raise ValueError(f"trajectory.{name} has shape {array.shape}, expected {shape}")
    return array


def _finite(name: str, value: Any, shape: tuple) -> np.ndarray:
    """The float64 array; ValueError on the first non-finite entry."""
    array = _array(name, value, shape, dtype=float)
    bad = ~np.isfinite(array)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"trajectory.{name}{list(where)} = {array[where]}: an MCAP log holds finite data only"
        )
    return array


def _counts(name: str, value: Any, samples: int) -> np.ndarray:
    """(K,) int64 of non-negative integers (ValueError otherwise)."""
    array = _array(name, value, (samples,))
    kind = array.dtype.kind
    integral = kind in "iu" or (kind == "f" and np.isfinite(array).all() and (array == np.round(array)).all())
    if not integral or (array < 0).any():
        raise ValueError(f"trajectory.{name} must hold non-negative integers")
    return array.astype(np.int64)


def _booleans(name: str, value: Any, samples: int) -> np.ndarray:
    """(K,) bool (ValueError unless booleans or 0/1)."""
    array = _array(name, value, (samples,))
    if array.dtype.kind != "b" and not np.isin(array, (0, 1)).all():
        raise ValueError(f"trajectory.{name} must hold booleans")
    return array.astype(bool)


def _case_metadata(traj: Trajectory, definition: dict, case_id: str | None) -> dict[str, str]:
    if case_id is None:
        case_id = definition.get("id") if isinstance(definition, dict) else None
    if not isinstance(case_id, str) or not case_id:
        raise ValueError("the case id is missing: pass case_id= or give definition an 'id' string")
    if traj.status not in CASE_STATUSES:
        raise ValueError(f"trajectory.status {traj.status!r} is not one of {CASE_STATUSES}")
    text = json.dumps(definition, allow_nan=False, ensure_ascii=False, default=_json_default)
    metadata = {"id": case_id, "status": traj.status, "message": str(traj.message), "definition": text}
    if traj.solver_settings:
        metadata["solver"] = json.dumps(
            traj.solver_settings, allow_nan=False, ensure_ascii=False, default=_json_default
        )
    return metadata


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"case definition value {value!r} ({type(value).__name__}) is not JSON")


def _versions_metadata(versions: dict[str, str]) -> dict[str, str]:
    """A metadata record as MCAP wants it: str -> str (TypeError otherwise)."""
    for name, version in versions.items():
        if not isinstance(name, str) or not isinstance(version, str):
            raise TypeError(f"metadata must map str -> str, got {name!r}: {version!r}")
    return dict(versions)


# ---------------------------------------------------------------- reading


def _readable(read: Callable) -> Callable:
    """``read``, with whatever the mcap reader raises on bytes that are not a whole MCAP file
    (``InvalidMagic``, ``EndOfFile``, a record length beyond the limit, a zstd error, ...) turned into
    a ValueError naming the file; a file that cannot be opened stays an OSError."""

    @functools.wraps(read)
    def checked(path, *args, **kwargs):
        try:
            return read(path, *args, **kwargs)
        except DamagedLog as damage:
            where = "<log>" if isinstance(path, bytes) else path
            raise ValueError(f"{where}: not a readable MCAP case log ({damage})") from None
        except (ValueError, OSError):
            raise
        except Exception as error:  # noqa: BLE001 - damaged bytes meet the reader in many places
            where = "<log>" if isinstance(path, bytes) else path
            raise ValueError(
                f"{where}: not a readable MCAP case log ({type(error).__name__}: {error})"
            ) from None

    return checked


@_readable
def read_case_log(path: Path | bytes) -> CaseLog:
    """Read a log written by ``write_case_log`` (every CRC checked: ``mcapscan.scan``), from its file or
    from the bytes ``encode_case_log`` made (then messages name it ``<log>``), every topic but the
    Foxglove scene's (``scene.SCENE_TOPICS``, drawn by Foxglove, not data of the case).

    Field types come from each channel's schema in the file, so the file is self-describing.
    Raises ValueError when the file is damaged, or the summary or the ``case``/``versions``
    metadata is missing.
    """
    if isinstance(path, bytes):
        return case_log(scan(path), "<log>")
    return case_log(scan(Path(path).read_bytes()), path)


def case_log(found: Scan, path: Path | str) -> CaseLog:
    """The ``CaseLog`` of a file already scanned (``read_case_log``); ``path`` names it in errors."""
    if found.message_count is None:
        raise ValueError(f"{path}: MCAP file without a summary section")
    for name in ("case", "versions"):
        if name not in found.metadata:
            raise ValueError(f"{path}: no {name!r} metadata record")
    topics = {}
    for channel_id, (topic, schema_id) in found.channels.items():
        if topic in scene.SCENE_TOPICS:
            continue
        schema = found.schemas.get(schema_id)
        times, payloads = found.messages.get(channel_id, ([], []))
        topics[topic] = _decode(payloads, _schema_properties(schema[2]) if schema is not None else {})
        topics[topic][TIME_FIELD] = np.array(times, dtype=np.int64)
    case = found.metadata["case"]
    return CaseLog(
        definition=json.loads(case["definition"]),
        case_id=case["id"],
        status=case["status"],
        message=case["message"],
        versions=dict(found.metadata["versions"]),
        topics=topics,
        solver_settings=json.loads(case.get("solver", "{}")),
    )


@functools.lru_cache(maxsize=64)
def _schema_properties(data: bytes) -> dict[str, dict]:
    return json.loads(data)["properties"]


@_readable
def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The metadata records of a log (name -> str -> str), read through the summary's index without
    decoding any message. Raises ValueError for a file without a summary (not written by
    ``write_case_log``, which always writes one) or a damaged one."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        if reader.get_summary() is None:
            raise ValueError(f"{path}: MCAP file without a summary section")
        return {record.name: dict(record.metadata) for record in reader.iter_metadata()}


def _decode(payloads: list[bytes], properties: dict[str, dict]) -> dict[str, np.ndarray]:
    messages = _parse(b"[" + b",".join(payloads) + b"]")  # one parse for the topic's messages
    names = list(properties) or (list(messages[0]) if messages else [])
    return {
        name: _column([m[name] for m in messages], properties.get(name, {}).get("type")) for name in names
    }


def _parse(text: bytes) -> Any:
    """JSON ``text`` by orjson (several times faster than json), or by json when orjson refuses it: a
    log written before the rows were orjson's may hold NaN or Infinity, which only json reads."""
    try:
        return orjson.loads(text)
    except orjson.JSONDecodeError:
        return json.loads(text)


def _column(values: list, json_type: str | list | None) -> np.ndarray:
    types = {json_type} if isinstance(json_type, str) else set(json_type or ())
    if "number" in types:
        return np.array([math.nan if v is None else v for v in values], dtype=float)
    if "integer" in types:
        return np.array(values, dtype=np.int64)
    if "boolean" in types:
        return np.array(values, dtype=bool)
    if "string" in types:
        return np.array(values, dtype=str)
    return np.array(values)


def logged_times(time: np.ndarray) -> np.ndarray:
    """(K,) sample times (s) as ``to_trajectory`` gives them back from a log: round(t 1e9) ns / 1e9,
    which can differ from t in its last bit."""
    return np.round(np.asarray(time, dtype=float) * 1e9) / 1e9


def to_trajectory(log: CaseLog) -> Trajectory:
    """Rebuild the Trajectory from a log (null cost -> NaN), so metrics need the MCAP file only.

    time is log_time / 1e9, exact to the nanosecond. Raises ValueError when topics disagree on the
    sample times.
    """
    state = log.topics["/state"]
    t_ns = state[TIME_FIELD]
    for topic, fields in log.topics.items():
        if not np.array_equal(fields[TIME_FIELD], t_ns):
            raise ValueError(f"topic {topic} does not have the sample times of /state")
    solver = log.topics["/solver"]
    measurement = log.topics.get("/measurement")
    return Trajectory(
        time=t_ns / 1e9,
        state=_stack(state, STATE_NAMES),
        reference=_stack(log.topics["/reference"], OUTPUT_NAMES),
        input=_stack(log.topics["/input"], INPUT_NAMES),
        disturbance=_stack(log.topics["/disturbance"], FORCE_NAMES),
        measurement=None if measurement is None else _stack(measurement, STATE_NAMES),
        solver_status=solver["status"].tolist(),
        solver_iterations=solver["iterations"],
        solve_time_us=solver["solve_time_us"],
        cost=solver["cost"],
        qp_solved=solver["qp_solved"],
        active_constraints=solver["active_constraints"],
        stage_cost=solver["stage_cost"],
        status=log.status,
        message=log.message,
    )


def _stack(fields: dict[str, np.ndarray], names: tuple[str, ...]) -> np.ndarray:
    return np.stack([np.asarray(fields[name], dtype=float) for name in names], axis=1)
