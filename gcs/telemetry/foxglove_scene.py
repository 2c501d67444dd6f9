"""Foxglove channels of a mission: the 3-D scene, the box's frame and one JSON channel per telemetry key.

Shared by the live view (`catenary monitor --foxglove`, gcs.telemetry.foxglove_live) and the run's
MCAP file (gcs.report.mcap_log), so both carry the same topics and schemas. The inputs are the
telemetry documents of docs/telemetry.md (checked ones, for the live view), never raw bytes.

The scene is in the frame ``world`` = {W} of docs/frames.md: x north (out of the plane), y east,
z up, in metres; the box turns by theta about +x. The box is a cube at its pose, each cable a line
from its robot's front vehicle along its contact edge under the box to the back one (vehicles 1 and
3 are robot 1's, 2 and 4 robot 2's; 1 and 2 fly north of the box), each vehicle a small sphere.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from gcs.core.control.vehicles import ROBOT_OF_VEHICLE
from gcs.telemetry import schema

FRAME = "world"
BOX_FRAME = "box"
SCENE_TOPIC = "/scene"
TF_TOPIC = "/tf"
VEHICLE_SIZE_M = 0.25  # sphere diameter: a small quadrotor at the scale of a 1 x 1.5 m box
CABLE_THICKNESS_M = 0.02
_BOX_RGBA = (0.85, 0.6, 0.25, 0.8)
_CABLE_RGBA = ((0.1, 0.45, 0.9, 1.0), (0.9, 0.2, 0.2, 1.0))  # robot 1 blue, robot 2 red
_VEHICLE_RGBA = (0.2, 0.2, 0.2, 1.0)

# Field types of gcs.telemetry.schema -> JSON schema (a plot panel reads the numbers from these).
_JSON_TYPES = {
    "num": {"type": "number"},
    "int": {"type": "integer"},
    "str": {"type": "string"},
    "bool": {"type": "boolean"},
    "vec": {"type": "array", "items": {"type": ["number", "null"]}},
    "list": {"type": "array"},
    "dict": {"type": "object"},
}


def topic(key: str) -> str:
    """'box/state' -> '/box/state' (the Zenoh key relative to the mission, as a Foxglove topic)."""
    return "/" + key


def json_schema(key: str) -> dict:
    """A JSON schema of the documents of ``key`` (envelope and fields; none required, so a reduced
    document, e.g. a simulated vehicle without link telemetry, still fits)."""
    fields = {**schema.ENVELOPE, **schema.ENVELOPE_OPTIONAL, **schema.SCHEMA.get(schema.generic(key), {})}
    props = {}
    for name, kind in fields.items():
        t = dict(_JSON_TYPES[kind.rstrip("?")])
        if kind.endswith("?"):
            t["type"] = [t["type"], "null"]
        props[name] = t
    return {"type": "object", "title": key, "properties": props}


@dataclass(frozen=True)
class BoxGeometry:
    """What the scene needs of the box and cables (m): the box's size (depth along north), the
    contacts in {B} to draw until the estimates give them, and each robot's vehicles' distance beyond
    the edge's ends (front vehicles 1, 2 north of the box, back vehicles 3, 4 south; [cables])."""

    width_m: float = 1.0
    height_m: float = 1.5
    depth_m: float = 1.0
    p1_B_m: tuple[float, float] = (0.5, -0.75)
    p2_B_m: tuple[float, float] = (-0.5, -0.75)
    x_offset_m: tuple[float, float] = (0.0, 0.25)

    @classmethod
    def of(cls, cfg) -> BoxGeometry:
        """From an ExperimentConfig: the box's size, and the contacts the controller believes."""
        depth = cfg.plant.box_depth_m if cfg.plant is not None else cls.depth_m
        offsets = tuple(cfg.cables.x_offset_m) if cfg.cables is not None else cls.x_offset_m
        return cls(cfg.box.width_m, cfg.box.height_m, depth, tuple(cfg.model.p1_B_m), tuple(cfg.model.p2_B_m), offsets)

    def home_north_m(self, n: int) -> float:
        """Vehicle n's north when the plan began: out_of_plane_m is measured from there."""
        x = 0.5 * self.depth_m + self.x_offset_m[ROBOT_OF_VEHICLE[n - 1]]
        return x if n <= 2 else -x


def _finite(*xs) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def _point(doc: dict, key: str = "p_W_m") -> tuple[float, float, float] | None:
    """(north, east, up) of a document with p_W_m = [y, z] and out_of_plane_m (north), or None."""
    p = doc.get(key)
    if not isinstance(p, list) or len(p) < 2 or not _finite(p[0], p[1]):
        return None
    north = doc.get("out_of_plane_m")
    return (float(north) if _finite(north) else 0.0, float(p[0]), float(p[1]))


class SceneState:
    """The latest box, vehicles and contacts from telemetry documents; ``update`` returns a new
    SceneUpdate when the box moved (its documents set the scene's pace), else None."""

    def __init__(self, geometry: BoxGeometry = BoxGeometry()):
        self.geometry = geometry
        self.box: tuple[tuple[float, float, float], float] | None = None  # (north, y, z), theta
        self.vehicles: dict[int, tuple[float, float, float]] = {}
        self.contacts = [geometry.p1_B_m, geometry.p2_B_m]

    def update(self, key: str, doc: dict):
        if key == "box/state":
            p, theta = _point(doc), doc.get("theta_rad")
            if p is None or not _finite(theta):
                return None
            self.box = (p, float(theta))
            return self.scene(doc.get("t_s"))
        if key.startswith("vehicle/") and key.endswith("/state"):
            n, p = doc.get("n"), _point(doc)
            if n in range(1, len(ROBOT_OF_VEHICLE) + 1) and key == f"vehicle/{n}/state" and p is not None:
                self.vehicles[n] = (p[0] + self.geometry.home_north_m(n), p[1], p[2])
        elif key == "estimates":
            for i, k in enumerate(("p1_B_m", "p2_B_m")):
                c = doc.get(k)
                if isinstance(c, list) and len(c) == 2 and _finite(*c):
                    self.contacts[i] = (float(c[0]), float(c[1]))
        return None

    def edge_W(self, i: int) -> list[tuple[float, float, float]]:
        """Cable i's (0, 1) contact edge in {W}, north end first: the box's position plus R(theta) p_i,
        at either end of the box's depth."""
        (north, y, z), th = self.box
        cy, cz = self.contacts[i]
        c, s = math.cos(th), math.sin(th)
        ey, ez = y + c * cy - s * cz, z + s * cy + c * cz
        half = 0.5 * self.geometry.depth_m
        return [(north + half, ey, ez), (north - half, ey, ez)]

    def box_transform(self, t_s):
        """The box's frame ``box`` (origin at its centre of mass, x north, y, z along {B}) in ``world``:
        a 3-D panel can follow the box with it."""
        from foxglove.messages import FrameTransform, Quaternion, Vector3

        (north, y, z), th = self.box
        return FrameTransform(
            timestamp=timestamp(t_s),
            parent_frame_id=FRAME,
            child_frame_id=BOX_FRAME,
            translation=Vector3(x=north, y=y, z=z),
            rotation=Quaternion(x=math.sin(th / 2), y=0.0, z=0.0, w=math.cos(th / 2)),
        )

    def scene(self, t_s):
        from foxglove.messages import (
            Color,
            CubePrimitive,
            LinePrimitive,
            LinePrimitiveLineType,
            Point3,
            Pose,
            Quaternion,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            Vector3,
        )

        stamp = timestamp(t_s)
        (north, y, z), th = self.box
        g = self.geometry
        box = SceneEntity(
            timestamp=stamp,
            frame_id=FRAME,
            id="box",
            cubes=[
                CubePrimitive(
                    pose=Pose(
                        position=Vector3(x=north, y=y, z=z),
                        orientation=Quaternion(x=math.sin(th / 2), y=0.0, z=0.0, w=math.cos(th / 2)),
                    ),
                    size=Vector3(x=g.depth_m, y=g.width_m, z=g.height_m),
                    color=Color(**dict(zip("rgba", _BOX_RGBA))),
                )
            ],
        )
        entities = [box]
        for i in (0, 1):
            front, back = (
                self.vehicles.get(n) for n in sorted(n for n in (1, 2, 3, 4) if ROBOT_OF_VEHICLE[n - 1] == i)
            )
            if front is None or back is None:
                continue
            points = [front, *self.edge_W(i), back]
            entities.append(
                SceneEntity(
                    timestamp=stamp,
                    frame_id=FRAME,
                    id=f"cable{i + 1}",
                    lines=[
                        LinePrimitive(
                            type=LinePrimitiveLineType.LineStrip,
                            thickness=CABLE_THICKNESS_M,
                            points=[Point3(x=a, y=b, z=c) for a, b, c in points],
                            color=Color(**dict(zip("rgba", _CABLE_RGBA[i]))),
                        )
                    ],
                )
            )
        for n, (a, b, c) in sorted(self.vehicles.items()):
            entities.append(
                SceneEntity(
                    timestamp=stamp,
                    frame_id=FRAME,
                    id=f"vehicle{n}",
                    spheres=[
                        SpherePrimitive(
                            pose=Pose(position=Vector3(x=a, y=b, z=c), orientation=Quaternion(w=1.0)),
                            size=Vector3(x=VEHICLE_SIZE_M, y=VEHICLE_SIZE_M, z=VEHICLE_SIZE_M / 2),
                            color=Color(**dict(zip("rgba", _VEHICLE_RGBA))),
                        )
                    ],
                )
            )
        return SceneUpdate(entities=entities)


def log_time_ns(t_s) -> int:
    """The box clock (s) as a log time (ns); not finite or negative: 0."""
    return int(round(t_s * 1e9)) if _finite(t_s) and t_s >= 0 else 0


def timestamp(t_s):
    from foxglove.messages import Timestamp

    ns = log_time_ns(t_s)
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class FoxgloveChannels:
    """The mission's channels on one foxglove Context (a server's or an MCAP writer's): /scene and a
    JSON channel per telemetry key, created as keys first appear (documented keys only)."""

    def __init__(self, context, geometry: BoxGeometry = BoxGeometry()):
        from foxglove import Channel
        from foxglove.channels import FrameTransformChannel, SceneUpdateChannel

        self._channel = Channel
        self.context = context
        self.state = SceneState(geometry)
        self.scene = SceneUpdateChannel(SCENE_TOPIC, context=context)
        self.tf = FrameTransformChannel(TF_TOPIC, context=context)
        self._json: dict = {}
        self.logged = 0

    def log(self, key: str, doc: dict) -> None:
        """Log one (checked) document of ``key`` at its box time, and the scene if the box moved."""
        ch = self._json.get(key)
        if ch is None:
            if schema.generic(key) not in schema.SCHEMA:
                return
            ch = self._json[key] = self._channel(topic(key), schema=json_schema(key), context=self.context)
        t = log_time_ns(doc.get("t_s"))
        ch.log(json.dumps(doc, separators=(",", ":")).encode(), log_time=t)
        self.logged += 1
        update = self.state.update(key, doc)
        if update is not None:
            self.scene.log(update, log_time=t)
            self.tf.log(self.state.box_transform(doc.get("t_s")), log_time=t)
