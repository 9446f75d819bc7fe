"""Orientation angles derived from a quaternion field, as PlotJuggler derives them.

A field path ending in ``roll``, ``pitch`` or ``yaw`` (radians) -- or ``roll_deg``, ``pitch_deg``,
``yaw_deg`` (degrees), PlotJuggler's newer names -- below a quaternion (a message part with fields
``x, y, z, w``: ``sensor_msgs/msg/Imu.orientation``, ``geometry_msgs/msg/QuaternionStamped.quaternion``,
``geometry_msgs/msg/PoseStamped.pose.orientation``, a bare ``geometry_msgs/msg/Quaternion``) is the
Tait-Bryan angle of that rotation: the quaternion normalised, then

* roll  = atan2(2 (w x + y z), 1 - 2 (x² + y²))   (about x)
* pitch = asin(2 (w y - z x)), ±90° where |.| >= 1  (about y)
* yaw   = atan2(2 (w z + x y), 1 - 2 (y² + z²))   (about z)

(the z-y'-x'' convention of ROS ``tf2::getRPY`` and PlotJuggler's quaternion parser).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DERIVED", "COMPONENTS", "derived_unit", "euler_from_quaternion", "is_quaternion"]

#: Derived field name -> (angle, unit).
DERIVED = {"roll": ("roll", "rad"), "pitch": ("pitch", "rad"), "yaw": ("yaw", "rad"),
           "roll_deg": ("roll", "deg"), "pitch_deg": ("pitch", "deg"), "yaw_deg": ("yaw", "deg")}
#: The quaternion's fields, in the order :func:`euler_from_quaternion` takes them.
COMPONENTS = ("x", "y", "z", "w")
#: The angle a raw component is mostly about (for the warning that suggests the derived field).
ANGLE_OF_COMPONENT = {"x": "roll", "y": "pitch", "z": "yaw", "w": "pitch"}


def derived_unit(name: str) -> str | None:
    """The unit of a derived field name (``"rad"`` / ``"deg"``), None when ``name`` is not one."""
    hit = DERIVED.get(name)
    return None if hit is None else hit[1]


def is_quaternion(obj) -> bool:
    """True for a decoded message part with exactly the fields x, y, z, w (object or dict)."""
    keys = obj.keys() if isinstance(obj, dict) else getattr(obj, "__slots__", ())
    return set(keys) == set(COMPONENTS)


def euler_from_quaternion(x, y, z, w, angle: str) -> np.ndarray:
    """The ``angle`` (``"roll"``, ``"pitch"`` or ``"yaw"``) of quaternions, radians, shape of the inputs.

    Parameters
    ----------
    x, y, z, w : array_like
        Quaternion components (not necessarily of unit norm; a zero quaternion gives NaN).
    angle : str
    """
    q = np.stack([np.asarray(c, dtype=np.float64) for c in (x, y, z, w)])
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.sqrt((q * q).sum(axis=0))
    x, y, z, w = q
    if angle == "roll":
        return np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    if angle == "pitch":
        return np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    if angle == "yaw":
        return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    raise ValueError(f"angle {angle!r}: roll, pitch or yaw")
