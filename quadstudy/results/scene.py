"""Foxglove 3-D scene messages of a case log: where the body is, which way it points, both paths,
and the rotor thrusts, in Foxglove's well-known schemas (JSON, validated by the official
jsonschemas vendored in ``quadstudy/foxglove/schemas``).

Frames (z up, SPEC section 1; metres and radians):

- ``world``: the model's inertial frame, z pointing up (altitude), x and y as the state's x, y.
- ``body``: origin at the vehicle's position (x, y, z); axes rotated by R_ZYX(phi, theta, psi)
  (eq. 2.10, body to world), so body z is the thrust direction. Rotors, from the torque equations
  (SPEC section 1: ``pdot = l (F2 - F4) / I``, ``qdot = l (F1 - F3) / I``), sit at F1 (-l, 0, 0),
  F2 (0, l, 0), F3 (l, 0, 0), F4 (0, -l, 0) in body coordinates.

Topics (``SCENE_TOPICS``): ``/tf`` (``foxglove.FrameTransform`` world -> body) and ``/body/pose``
(``foxglove.PoseInFrame`` of the body in world) at every sample; ``/scene/paths``
(``foxglove.SceneUpdate``, one message at the first sample: the reference path and the flown path
as line strips in world, shown for the whole replay); ``/scene/airframe`` (``foxglove.SceneUpdate``
at every sample: the two arms and one arrow per rotor in body, the arrow's length the rotor's
total thrust F_i + m g/4 at ``arm_length`` per hover thrust, pointing down when it is negative).
"""

from __future__ import annotations

import functools
import json
from importlib.resources import files

import numpy as np
import orjson

from quadstudy.results.jsonrows import TokenTable, TopicRows, fill_lists

SCHEMA_DIR = files("quadstudy") / "foxglove" / "schemas"
WORLD, BODY = "world", "body"
SCENE_TOPICS = {
    "/tf": "foxglove.FrameTransform",
    "/body/pose": "foxglove.PoseInFrame",
    "/scene/paths": "foxglove.SceneUpdate",
    "/scene/airframe": "foxglove.SceneUpdate",
}
#: rotor i's position in body coordinates, in arm lengths (see the module docstring).
ROTOR_POSITIONS = ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0))
REFERENCE_COLOR = {"r": 0.85, "g": 0.85, "b": 0.85, "a": 1.0}
FLOWN_COLOR = {"r": 0.12, "g": 0.47, "b": 0.71, "a": 1.0}
THRUST_COLOR = {"r": 1.0, "g": 0.5, "b": 0.05, "a": 1.0}
ARM_COLOR = {"r": 0.3, "g": 0.3, "b": 0.3, "a": 1.0}
_UP = (0.0, -(0.5**0.5), 0.0, 0.5**0.5)  # rotates an arrow's +x onto +z (about y by -90 degrees)
_DOWN = (0.0, 0.5**0.5, 0.0, 0.5**0.5)
NS_PER_S = 1_000_000_000
_SLOT = "@@slot@@"  # a value's place in a message template, filled by ``jsonrows``


@functools.cache
def schema_text(title: str) -> str:
    """The vendored jsonschema text of the well-known message ``title`` (e.g. foxglove.PoseInFrame)."""
    return (SCHEMA_DIR / f"{title}.json").read_text(encoding="utf-8")


@functools.cache
def schema_data(title: str) -> bytes:
    """The schema data a log holds for ``title``: the vendored jsonschema as compact JSON (the same
    schema in 43% of the vendored file's 50 kB for SceneUpdate)."""
    return json.dumps(json.loads(schema_text(title)), separators=(",", ":"), ensure_ascii=False).encode()


def quaternions_zyx(angles: np.ndarray) -> np.ndarray:
    """(K, 4) unit quaternions (x, y, z, w) of R_ZYX(phi, theta, psi) = Rz(psi) Ry(theta) Rx(phi)
    (eq. 2.10) for (K, 3) angles (phi, theta, psi) in rad."""
    half = 0.5 * np.asarray(angles, dtype=float)
    (cf, ct, cp), (sf, st, sp) = np.cos(half).T, np.sin(half).T
    a, b, c, d = sf * ct, cf * st, cf * ct, sf * st  # the shared first products (same order, same bits)
    quaternions = np.empty((len(half), 4))
    quaternions[:, 0] = a * cp - b * sp
    quaternions[:, 1] = b * cp + a * sp
    quaternions[:, 2] = c * sp - d * cp
    quaternions[:, 3] = c * cp + d * sp
    return quaternions


def _template(message: dict) -> bytes:
    """A bytes %-template of ``message`` as compact JSON, each ``_SLOT`` value a %s slot."""
    text = json.dumps(message, separators=(",", ":")).replace("%", "%%")
    return text.replace(f'"{_SLOT}"', "%s").encode()


def _time(sec=_SLOT, nsec=_SLOT) -> dict:
    return {"sec": sec, "nsec": nsec}


def _xyz(x=_SLOT, y=_SLOT, z=_SLOT) -> dict:
    return {"x": x, "y": y, "z": z}


def _quaternion(x=_SLOT, y=_SLOT, z=_SLOT, w=_SLOT) -> dict:
    return {"x": x, "y": y, "z": z, "w": w}


TRANSFORM = _template(
    {
        "timestamp": _time(),
        "parent_frame_id": WORLD,
        "child_frame_id": BODY,
        "translation": _xyz(),
        "rotation": _quaternion(),
    }
)
POSE = _template(
    {"timestamp": _time(), "frame_id": WORLD, "pose": {"position": _xyz(), "orientation": _quaternion()}}
)


def _entity(frame: str, entity_id: str, timestamp: dict, frame_locked: bool, **primitives) -> dict:
    kinds = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
    return {
        "timestamp": timestamp,
        "frame_id": frame,
        "id": entity_id,
        "lifetime": _time(0, 0),
        "frame_locked": frame_locked,
        "metadata": [],
        **{kind: primitives.get(kind, []) for kind in kinds},
    }


def _line(points: list[dict] | str, color: dict, thickness: float, line_type: int = 0) -> dict:
    """A LinePrimitive (type 0 line strip, 2 line list), thickness in pixels."""
    return {
        "type": line_type,
        "pose": {"position": _xyz(0.0, 0.0, 0.0), "orientation": _quaternion(0.0, 0.0, 0.0, 1.0)},
        "thickness": thickness,
        "scale_invariant": True,
        "points": points,
        "color": color,
        "colors": [],
        "indices": [],
    }


def _point_list(positions: np.ndarray) -> list[dict]:
    return [_xyz(*row) for row in np.asarray(positions, dtype=float).tolist()]


POINT = _template(_xyz())  # a point of a line: x, y, z slots
#: ``/scene/paths``: per entity (reference, flown) its stamp (sec, nsec) and its points (a JSON list).
PATHS = _template(
    {
        "deletions": [],
        "entities": [
            _entity(WORLD, "reference_path", _time(), False, lines=[_line(_SLOT, REFERENCE_COLOR, 2.0)]),
            _entity(WORLD, "flown_path", _time(), False, lines=[_line(_SLOT, FLOWN_COLOR, 3.0)]),
        ],
    }
)


#: a thrust arrow's orientation (JSON text): up for a positive thrust, down for a negative one.
_ARROW_ORIENTATIONS = tuple(orjson.dumps(_quaternion(*q)) for q in (_UP, _DOWN))


def _stamps(t_ns: np.ndarray) -> np.ndarray:
    """(K, 2) int64 (sec, nsec) of log times in ns."""
    return np.column_stack(np.divmod(np.asarray(t_ns, dtype=np.int64).reshape(-1), NS_PER_S))


def sample_topics(
    t_ns: np.ndarray,
    position: np.ndarray,
    angles: np.ndarray,
    inputs: np.ndarray,
    arm_length: float,
    hover_thrust: float,
    table: TokenTable,
) -> list[TopicRows]:
    """The scene's topics with a message per sample (``/tf``, ``/body/pose``, ``/scene/airframe``)
    from (K,) log times (ns), the (K, 3) token indices in ``table`` of the body's position (the
    state's x, y, z as its ``/state`` messages hold them), (K, 3) angles (phi, theta, psi) and (K, 4)
    rotor thrust deviations u (N), all finite; their other tokens are added to ``table``:

    - ``/tf`` world -> body and ``/body/pose`` (the body's pose in world): the position and the
      angles as a quaternion (the same tokens for both);
    - ``/scene/airframe``: the arms and the four thrust arrows, their lengths
      (F_i + hover_thrust) * arm_length / hover_thrust (m).
    """
    thrust = np.asarray(inputs, dtype=float) + hover_thrust
    lengths = np.abs(thrust) * (arm_length / hover_thrust)
    stamps = table.numbers(_stamps(t_ns))
    numbers = table.numbers(np.concatenate((quaternions_zyx(angles), lengths), axis=1))
    pose = np.concatenate((stamps, position, numbers[:, :4]), axis=1)
    airframe = np.empty((len(thrust), 10), dtype=np.int64)  # stamp, then per rotor orientation, length
    airframe[:, :2], airframe[:, 3::2] = stamps, numbers[:, 4:]
    airframe[:, 2::2] = table.texts(_ARROW_ORIENTATIONS)[(thrust < 0.0).view(np.int8)]
    return [
        TopicRows("/tf", TRANSFORM, pose),
        TopicRows("/body/pose", POSE, pose),
        TopicRows("/scene/airframe", _airframe_template(float(arm_length)), airframe),
    ]


def paths_message(first_ns: int, reference: np.ndarray, flown: np.ndarray, table: TokenTable) -> bytes:
    """``/scene/paths``: the reference and flown positions as two world line strips, stamped with
    the first sample's log time (ns), from the (K, 3) token indices in ``table`` of the positions (m)."""
    stamp = [orjson.dumps(part) for part in divmod(first_ns, NS_PER_S)]
    reference_points, flown_points = fill_lists(POINT, (reference, flown), table)
    return PATHS % (*stamp, reference_points, *stamp, flown_points)


@functools.cache
def _airframe_template(arm_length: float) -> bytes:
    """The airframe entity with, per rotor, its arrow's orientation (a slot for a whole quaternion,
    ``_ARROW_ORIENTATIONS``) and shaft length."""
    arrows = [
        {
            "pose": {"position": _xyz(*(arm_length * c for c in corner)), "orientation": _SLOT},
            "shaft_length": _SLOT,
            "shaft_diameter": 0.08 * arm_length,
            "head_length": 0.25 * arm_length,
            "head_diameter": 0.2 * arm_length,
            "color": THRUST_COLOR,
        }
        for corner in ROTOR_POSITIONS
    ]
    arms = _line(
        _point_list(arm_length * np.array(ROTOR_POSITIONS)[[0, 2, 1, 3]]), ARM_COLOR, 4.0, line_type=2
    )
    return _template(
        {"deletions": [], "entities": [_entity(BODY, "airframe", _time(), True, arrows=arrows, lines=[arms])]}
    )
