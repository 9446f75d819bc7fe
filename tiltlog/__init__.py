"""tiltlog: delay/bandwidth identification and delay-compensating fusion for tilt-sensor logs.

From Python: :func:`load` a log, :func:`identify` its tilt sensor, :func:`fuse` one method,
:func:`analyse` every method, :func:`tune` their parameters; each result has ``to_frame()``
(pandas) and ``to_dict()`` (JSON-able). See :mod:`tiltlog.api`.
"""

import sys
import types

from tiltlog.api import IdentifyResult, TuneReport, analyse, fuse, identify, load, survey, tune
from tiltlog.errors import TiltlogError
from tiltlog.log import ChannelInfo, Gap, Log, RawChannel

__all__ = [
    "ChannelInfo", "Gap", "Log", "RawChannel", "TiltlogError", "__version__",
    "load", "identify", "fuse", "analyse", "tune", "survey", "IdentifyResult", "TuneReport",
]

from tiltlog._version import __version__


class _Package(types.ModuleType):
    """Keeps the API function ``tiltlog.tune`` when the submodule ``tiltlog.tune`` is imported.

    (Importing a submodule binds it as an attribute of its package, which would shadow the
    function; ``from tiltlog.tune import ...`` still finds the module in ``sys.modules``.)
    """

    def __setattr__(self, name, value):
        if name in _API_NAMES and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


_API_NAMES = frozenset({"load", "identify", "fuse", "analyse", "tune", "survey"})
sys.modules[__name__].__class__ = _Package
