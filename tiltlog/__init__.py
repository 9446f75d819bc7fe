"""tiltlog: delay/bandwidth identification and delay-compensating fusion for tilt-sensor logs."""

from tiltlog.errors import TiltlogError
from tiltlog.log import ChannelInfo, Gap, Log, RawChannel

__all__ = ["ChannelInfo", "Gap", "Log", "RawChannel", "TiltlogError", "__version__"]

__version__ = "0.1.0"
