"""ROS 2 message definitions (concatenated ``.msg`` text, as ``ros2 bag`` stores them in MCAP).

Written out here so that tiltlog writes and reads ROS 2 logs without a ROS install.
Field layout follows the ROS 2 Humble interfaces (sensor_msgs, std_msgs,
geometry_msgs, builtin_interfaces).
"""

__all__ = ["IMU", "JOINT_STATE", "FLOAT64"]

_SEP = "=" * 80

_HEADER = """MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id"""

_TIME = """MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

_QUATERNION = """MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

_VECTOR3 = """MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z"""


def _concat(main: str, *deps: str) -> str:
    return "\n".join([main] + [f"{_SEP}\n{d}" for d in deps]) + "\n"


#: sensor_msgs/msg/Imu
IMU = _concat(
    """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance""",
    _HEADER, _TIME, _QUATERNION, _VECTOR3,
)

#: sensor_msgs/msg/JointState
JOINT_STATE = _concat(
    """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort""",
    _HEADER, _TIME,
)

#: std_msgs/msg/Float64
FLOAT64 = _concat("float64 data")
