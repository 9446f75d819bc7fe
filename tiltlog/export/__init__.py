"""``tiltlog export``: the tuned filter as plain C99 for the microcontroller, equal to the replay.

:mod:`~tiltlog.export.build` resolves the parameters and assembles the files;
:mod:`~tiltlog.export.inputs_c` and :mod:`~tiltlog.export.filters_c` hold the C of each stage, written
from the per-sample references (:mod:`tiltlog.filters.reference`,
:mod:`tiltlog.filters.reference_inputs`); :mod:`~tiltlog.export.cgen` the C text helpers.
"""

from tiltlog.export.build import DEFAULT_PREFIX, EXPORTABLE, NO_RAIL_WARNING, ExportedFilter, export_filter, write_export

__all__ = ["DEFAULT_PREFIX", "EXPORTABLE", "NO_RAIL_WARNING", "ExportedFilter", "export_filter", "write_export"]
