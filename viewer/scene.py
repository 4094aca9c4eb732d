"""Foxglove scene entities for what the 3D panel draws besides the sensor data: the world's walls, cylinders
and bounds, and a robot's trajectory. Pure builders over ``foxglove.messages``, frame ``map``."""

from __future__ import annotations

import math
from collections.abc import Sequence

from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

from domain.world import World
from viewer.topics import MAP

OBSTACLE_HEIGHT = 0.25  # m, the walls and cylinders of the shipped arenas (as the simulated camera renders them)
WALL = Color(r=0.55, g=0.55, b=0.6, a=1.0)
BOUNDS = Color(r=0.9, g=0.6, b=0.1, a=1.0)
TRAJECTORY = Color(r=0.1, g=0.6, b=1.0, a=1.0)


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def planar_pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=yaw_quaternion(yaw))


def world_scene(world: World, t: float) -> SceneUpdate:
    """The world as one entity ``world``: walls as boxes, cylinders, the bounds as a line loop on the floor."""
    h = OBSTACLE_HEIGHT
    cubes = [CubePrimitive(pose=planar_pose(b.center[0], b.center[1], math.radians(b.yaw_deg), h / 2),
                           size=Vector3(x=b.size[0], y=b.size[1], z=h), color=WALL) for b in world.walls]
    cylinders = [CylinderPrimitive(pose=planar_pose(c.center[0], c.center[1], z=h / 2),
                                   size=Vector3(x=2 * c.radius, y=2 * c.radius, z=h), bottom_scale=1.0, top_scale=1.0,
                                   color=WALL) for c in world.cylinders]
    b = world.bounds
    corners = [(b.xmin, b.ymin), (b.xmax, b.ymin), (b.xmax, b.ymax), (b.xmin, b.ymax)]
    bounds = LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=planar_pose(0.0, 0.0), thickness=0.01,
                           points=[Point3(x=x, y=y, z=0.001) for x, y in corners], color=BOUNDS)
    entity = SceneEntity(timestamp=Timestamp.from_epoch_secs(t), frame_id=MAP, id="world", cubes=cubes,
                         cylinders=cylinders, lines=[bounds])
    return SceneUpdate(entities=[entity])


def trajectory_scene(entity_id: str, points: Sequence[tuple[float, float]], t: float) -> SceneUpdate:
    """A robot's path as a line strip 1 cm wide just above the floor (entity ``entity_id``)."""
    line = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=planar_pose(0.0, 0.0), thickness=0.01,
                         points=[Point3(x=x, y=y, z=0.002) for x, y in points], color=TRAJECTORY)
    entity = SceneEntity(timestamp=Timestamp.from_epoch_secs(t), frame_id=MAP, id=entity_id, lines=[line])
    return SceneUpdate(entities=[entity])
