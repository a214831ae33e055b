"""A multirotor moved by a velocity command, as AirSim's ``moveByVelocity``.

The vehicle tracks the commanded velocity with a first-order lag of time constant ``tau`` (s), which a
velocity-controlled quadrotor shows to a good approximation; its yaw turns toward the direction of travel
at a bounded rate, so the forward camera looks where the drone flies. The motion is integrated in closed
form, so any step length gives the exact first-order response:

    v(t + h) = v_cmd + (v(t) - v_cmd) exp(-h / tau)
    x(t + h) = x(t) + v_cmd h + (v(t) - v_cmd) tau (1 - exp(-h / tau))
"""

from __future__ import annotations

import math

DRONE_RADIUS = 0.3  # m, the collision sphere
BODY_RGBA = (0.15, 0.15, 0.18, 1.0)
ROTOR_RGBA = (0.85, 0.85, 0.90, 1.0)


def track_velocity(position, velocity, v_cmd, h: float, tau: float) -> tuple[list[float], list[float]]:
    """One exact step of the first-order velocity lag; returns ``(new_position, new_velocity)`` as lists.

    ``position``, ``velocity``, ``v_cmd``: sequences of 3 floats (m, m/s); ``h``: step (s) >= 0;
    ``tau``: lag (s) > 0. Plain-float math: it runs several times per control step.
    """
    decay = math.exp(-h / tau)
    gain = tau * (1.0 - decay)
    new_pos, new_vel = [], []
    for x, v, c in zip(position, velocity, v_cmd):
        dv = float(v) - float(c)
        new_pos.append(float(x) + float(c) * h + dv * gain)
        new_vel.append(float(c) + dv * decay)
    return new_pos, new_vel


def turn_toward(yaw: float, velocity, h: float, max_rate: float, min_speed: float = 0.3) -> float:
    """Turn ``yaw`` toward the horizontal direction of ``velocity`` by at most ``max_rate * h`` (rad).

    Below ``min_speed`` (m/s) the heading is kept: a hovering drone has no direction of travel.
    Returns the new yaw in [-pi, pi).
    """
    vx, vy = float(velocity[0]), float(velocity[1])
    if math.hypot(vx, vy) < min_speed:
        return yaw
    err = (math.atan2(vy, vx) - yaw + math.pi) % (2 * math.pi) - math.pi
    step = max(-max_rate * h, min(max_rate * h, err))
    return (yaw + step + math.pi) % (2 * math.pi) - math.pi


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a rotation by ``yaw`` about z."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def build_drone(client, position) -> int:
    """Create the drone body in ``client``: a collision sphere of ``DRONE_RADIUS``, a flat body and four
    rotor discs as visuals. It has mass so that pybullet reports its contacts with the static forest; it is
    moved kinematically (``resetBasePositionAndOrientation``), never by ``stepSimulation``."""
    p = client
    col = p.createCollisionShape(p.GEOM_SPHERE, radius=DRONE_RADIUS)
    arm = 0.18
    shapes = [p.GEOM_BOX] + [p.GEOM_CYLINDER] * 4
    vis = p.createVisualShapeArray(
        shapeTypes=shapes,
        halfExtents=[[0.12, 0.12, 0.04]] + [[0, 0, 0]] * 4,
        radii=[0] + [0.1] * 4,
        lengths=[0] + [0.02] * 4,
        rgbaColors=[BODY_RGBA] + [ROTOR_RGBA] * 4,
        visualFramePositions=[[0, 0, 0], [arm, arm, 0.05], [arm, -arm, 0.05], [-arm, arm, 0.05], [-arm, -arm, 0.05]],
    )
    return p.createMultiBody(1.0, col, vis, list(map(float, position)))
