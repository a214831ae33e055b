"""A multirotor moved by a velocity command, as AirSim's ``moveByVelocity``.

The vehicle tracks the commanded velocity with a first-order lag of time constant ``tau`` (s), which a
velocity-controlled quadrotor shows to a good approximation; its yaw turns toward the direction of travel
at a bounded rate, so the forward camera looks where the drone flies. The motion is integrated in closed
form, so any step length gives the exact first-order response:

    v(t + h) = v_cmd + (v(t) - v_cmd) exp(-h / tau)
    x(t + h) = x(t) + v_cmd h + (v(t) - v_cmd) tau (1 - exp(-h / tau))
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DRONE_RADIUS = 0.3  # m, the collision sphere
BODY_RGBA = (0.15, 0.15, 0.18, 1.0)
ROTOR_RGBA = (0.85, 0.85, 0.90, 1.0)


@dataclass
class DroneState:
    """Position (3,) m, velocity (3,) m/s, yaw (rad, 0 = east, counter-clockwise)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0


def track_velocity(
    position: np.ndarray, velocity: np.ndarray, v_cmd: np.ndarray, h: float, tau: float
) -> tuple[np.ndarray, np.ndarray]:
    """One exact step of the first-order velocity lag; returns ``(new_position, new_velocity)``.

    ``position``, ``velocity``, ``v_cmd``: (3,) arrays (m, m/s); ``h``: step (s) >= 0; ``tau``: lag (s) > 0.
    """
    decay = np.exp(-h / tau)
    dv = velocity - v_cmd
    return position + v_cmd * h + dv * tau * (1.0 - decay), v_cmd + dv * decay


def turn_toward(yaw: float, velocity: np.ndarray, h: float, max_rate: float, min_speed: float = 0.3) -> float:
    """Turn ``yaw`` toward the horizontal direction of ``velocity`` by at most ``max_rate * h`` (rad).

    Below ``min_speed`` (m/s) the heading is kept: a hovering drone has no direction of travel.
    """
    if np.hypot(velocity[0], velocity[1]) < min_speed:
        return yaw
    target = np.arctan2(velocity[1], velocity[0])
    err = (target - yaw + np.pi) % (2 * np.pi) - np.pi
    step = np.clip(err, -max_rate * h, max_rate * h)
    return float((yaw + step + np.pi) % (2 * np.pi) - np.pi)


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
