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

from quadstudy.results.jsonrows import fill_rows, json_rows, number_tokens, side_by_side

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
_UP_TEXT, _DOWN_TEXT = (np.array(number_tokens(np.array(q)), dtype=object) for q in (_UP, _DOWN))
_SLOT = "@@slot@@"  # a number's place in a message template, filled by ``jsonrows.json_rows``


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
    return np.column_stack(
        (
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
            cf * ct * cp + sf * st * sp,
        )
    )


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


def _line(points: list[dict], color: dict, thickness: float, line_type: int = 0) -> dict:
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


def _stamps(t_ns: list[int]) -> np.ndarray:
    """(K, 2) int64 (sec, nsec) of log times in ns."""
    return np.column_stack(np.divmod(np.asarray(t_ns, dtype=np.int64).reshape(-1), 1_000_000_000))


def transform_messages(t_ns: list[int], state: np.ndarray) -> list[bytes]:
    """``/tf``: world -> body per sample from (K, 12) states (position x, y, z; angles phi, theta, psi)."""
    return _pose_rows(TRANSFORM, t_ns, state)


def pose_messages(t_ns: list[int], state: np.ndarray) -> list[bytes]:
    """``/body/pose``: the body's pose in world per sample."""
    return _pose_rows(POSE, t_ns, state)


def _pose_rows(template: bytes, t_ns: list[int], state: np.ndarray) -> list[bytes]:
    state = np.asarray(state, dtype=float)
    return json_rows(
        template, _stamps(t_ns), np.column_stack((state[:, 0:3], quaternions_zyx(state[:, 3:6])))
    )


def paths_message(t0_ns: int, reference: np.ndarray, flown: np.ndarray) -> bytes:
    """``/scene/paths``: the (K, 3) reference and flown positions (m) as two world line strips."""
    stamp = _time(*_stamps([t0_ns])[0].tolist())
    entities = [
        _entity(
            WORLD, "reference_path", stamp, False, lines=[_line(_point_list(reference), REFERENCE_COLOR, 2.0)]
        ),
        _entity(WORLD, "flown_path", stamp, False, lines=[_line(_point_list(flown), FLOWN_COLOR, 3.0)]),
    ]
    return orjson.dumps({"deletions": [], "entities": entities})


@functools.cache
def _airframe_template(arm_length: float) -> bytes:
    """The airframe entity with, per rotor, its arrow's orientation (4 slots) and shaft length."""
    arrows = [
        {
            "pose": {"position": _xyz(*(arm_length * c for c in corner)), "orientation": _quaternion()},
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


def airframe_messages(
    t_ns: list[int], inputs: np.ndarray, arm_length: float, hover_thrust: float
) -> list[bytes]:
    """``/scene/airframe``: per sample the arms and the four thrust arrows from (K, 4) rotor thrust
    deviations u (N), their lengths (F_i + hover_thrust) * arm_length / hover_thrust (m)."""
    thrust = np.asarray(inputs, dtype=float) + hover_thrust
    lengths = np.abs(thrust) * (arm_length / hover_thrust)
    orientation = np.where((thrust >= 0.0)[:, :, None], _UP_TEXT, _DOWN_TEXT)  # (K, 4, 4) tokens
    length_text = np.array(number_tokens(lengths), dtype=object).reshape(len(thrust), 4, 1)
    rotors = np.concatenate((orientation, length_text), axis=2)
    tokens = side_by_side(len(thrust), number_tokens(_stamps(t_ns)), rotors)
    return fill_rows(_airframe_template(float(arm_length)), len(thrust), tokens)
