"""Wall kinematics and the closest-point geometry of analytic walls (float64 positions).

Each wall is a :class:`WallShape` row of the model's wall table: its kind (the geometry class's
``kind`` in :mod:`warpdem.walls`) and the row that class packs (``device_row``). One device
distance function per geometry; :func:`wall_distance` dispatches on the kind.
"""

from __future__ import annotations

import math
import warp as wp

from . import walls

wp.set_module_options({"enable_backward": False})

__all__ = ["NEVER", "WallMotion", "WallShape", "cylinder_distance", "device_time", "move_wall", "plane_distance", "plate_distance",
           "wall_distance", "wall_motion", "wall_origin_at", "wall_table"]

PLANE = wp.constant(walls.PLANE)
CYLINDER = wp.constant(walls.CYLINDER)
PLATE = wp.constant(walls.PLATE)

#: s: the device's "never" for a wall's start or stop time (inf - inf would make the displacement NaN)
NEVER = 1e300


def device_time(t: float) -> float:
    """A wall's start or stop time (s) as the device stores it: ``inf`` becomes :data:`NEVER`."""
    return t if math.isfinite(t) else NEVER


@wp.struct
class WallShape:
    """A wall's geometry on the device: ``kind`` (a geometry's code), ``axis`` (unit vector: a plane's
    normal, a tube's axis, a plate's top normal) and ``size`` (m: a tube's radius, height and thickness;
    a plate's radius and thickness; unused by a plane)."""

    kind: wp.int32
    axis: wp.vec3d
    size: wp.vec3d


def wall_table(geometries, device) -> wp.array:
    """The device wall table: one :class:`WallShape` per geometry, packed by its ``device_row``."""
    rows = []
    for g in geometries:
        axis, size = g.device_row()
        row = WallShape()
        row.kind = g.kind
        row.axis = wp.vec3d(*axis)
        row.size = wp.vec3d(*size)
        rows.append(row)
    if not rows:
        return wp.zeros(0, dtype=WallShape, device=device)
    return wp.array(rows, dtype=WallShape, device=device)


@wp.struct
class WallMotion:
    """How every wall moves: from ``origin0`` (m) with ``velocity`` (m/s) inside [``start``, ``stop``) (s),
    one entry a wall of the batch (:func:`wall_motion` gathers the model's and the state's arrays)."""

    origin0: wp.array(dtype=wp.vec3d)
    velocity: wp.array(dtype=wp.vec3d)
    start: wp.array(dtype=wp.float64)
    stop: wp.array(dtype=wp.float64)


def wall_motion(model, state) -> WallMotion:
    """The batch's wall motion (the model's initial poses and velocities, the state's start and stop
    times, which the host may change), as one kernel argument."""
    motion = WallMotion()
    motion.origin0 = model.wall_origin0
    motion.velocity = model.wall_velocity0
    motion.start = state.wall_start
    motion.stop = state.wall_stop
    return motion


@wp.func
def wall_origin_at(w: wp.int32, step: wp.int32, dt: wp.float64, motion: WallMotion):
    """Wall ``w``'s reference point (m) at t = step * dt: its ``origin0`` moved with its velocity for the
    part of [start, stop) before t. :func:`move_wall` stores it; a kernel that runs while the stored pose
    is being moved on computes it with this instead (the same bits)."""
    t = wp.float64(step) * dt
    moving = wp.min(wp.max(t - motion.start[w], wp.float64(0.0)), motion.stop[w] - motion.start[w])
    return motion.origin0[w] + motion.velocity[w] * moving


@wp.func
def move_wall(w: wp.int32, step: wp.int32, dt: wp.float64, motion: WallMotion, origin: wp.array(dtype=wp.vec3d),
              origin_velocity: wp.array(dtype=wp.vec3f)):
    """Pose and velocity of wall ``w`` at t = step * dt into ``origin`` (m) and ``origin_velocity`` (m/s):
    it moves with its velocity inside [start, stop)."""
    t = wp.float64(step) * dt
    origin[w] = wall_origin_at(w, step, dt, motion)
    if t >= motion.start[w] and t < motion.stop[w]:
        origin_velocity[w] = wp.vec3f(motion.velocity[w])
    else:
        origin_velocity[w] = wp.vec3f(0.0, 0.0, 0.0)


@wp.func
def plane_distance(x: wp.vec3d, point: wp.vec3d, normal: wp.vec3d):
    """Unit normal from the plane towards x and the signed distance of x from the plane (m)."""
    return wp.vec3f(normal), wp.float32(wp.dot(x - point, normal))


@wp.func
def any_perpendicular(a: wp.vec3d):
    b = wp.vec3d(1.0, 0.0, 0.0)
    if wp.abs(a[0]) > wp.float64(0.9):
        b = wp.vec3d(0.0, 1.0, 0.0)
    return wp.normalize(b - a * wp.dot(a, b))


@wp.func
def axial_coordinates(x: wp.vec3d, base: wp.vec3d, axis: wp.vec3d):
    """x's height along the axis from ``base`` (m), its distance from the axis (m) and the unit radial
    direction (any perpendicular to the axis on it)."""
    rel = x - base
    z = wp.dot(rel, axis)
    radial = rel - axis * z
    rho = wp.length(radial)
    e = any_perpendicular(axis)
    if rho > wp.float64(1e-12):
        e = radial / rho
    return z, rho, e


@wp.func
def cylinder_distance(x: wp.vec3d, base: wp.vec3d, axis: wp.vec3d, radius: wp.float64, height: wp.float64,
                      thickness: wp.float64):
    """Unit normal from the tube wall's closest point towards x, and the distance (m, < 0 inside the wall).

    In the plane through the axis the wall is the rectangle [radius, radius + thickness] x [0, height]
    in (rho, z); the closest point of that rectangle gives faces, rims and rim edges alike.
    """
    z, rho, e = axial_coordinates(x, base, axis)
    r_in = radius
    r_out = radius + thickness
    c_rho = wp.clamp(rho, r_in, r_out)
    c_z = wp.clamp(z, wp.float64(0.0), height)
    d_rho = rho - c_rho
    d_z = z - c_z
    dist = wp.sqrt(d_rho * d_rho + d_z * d_z)
    n = wp.vec3d(0.0, 0.0, 0.0)
    if dist > wp.float64(0.0):
        n = (e * d_rho + axis * d_z) / dist
    else:
        # centre inside the wall material: leave through the nearest face
        depth = rho - r_in
        n = -e
        if r_out - rho < depth:
            depth = r_out - rho
            n = e
        if z < depth:
            depth = z
            n = -axis
        if height - z < depth:
            depth = height - z
            n = axis
        dist = -depth
    return wp.vec3f(n), wp.float32(dist)


@wp.func
def plate_distance(x: wp.vec3d, top: wp.vec3d, axis: wp.vec3d, radius: wp.float64, thickness: wp.float64):
    """Unit normal from the round plate's closest point towards x, and the distance (m, < 0 inside it).

    In the plane through the axis the plate is the rectangle [0, radius] x [-thickness, 0] in (rho, z),
    ``top`` the centre of its top face: the closest point gives the top, the rim's edges, the rim and
    the bottom alike.
    """
    z, rho, e = axial_coordinates(x, top, axis)
    d_rho = wp.max(rho - radius, wp.float64(0.0))
    d_z = z - wp.clamp(z, -thickness, wp.float64(0.0))
    dist = wp.sqrt(d_rho * d_rho + d_z * d_z)
    n = wp.vec3d(0.0, 0.0, 0.0)
    if dist > wp.float64(0.0):
        n = (e * d_rho + axis * d_z) / dist
    else:
        # centre inside the plate: leave through the nearest face
        depth = -z
        n = axis
        if radius - rho < depth:
            depth = radius - rho
            n = e
        if z + thickness < depth:
            depth = z + thickness
            n = -axis
        dist = -depth
    return wp.vec3f(n), wp.float32(dist)


@wp.func
def wall_distance(shape: WallShape, x: wp.vec3d, origin: wp.vec3d):
    """Unit normal from the wall towards x and the signed distance of x from the wall (m)."""
    if shape.kind == PLANE:
        return plane_distance(x, origin, shape.axis)
    if shape.kind == PLATE:
        return plate_distance(x, origin, shape.axis, shape.size[0], shape.size[1])
    return cylinder_distance(x, origin, shape.axis, shape.size[0], shape.size[1], shape.size[2])
