"""Many logs of one kind of rig at once: one row of figures per log, and who is out of family.

A sensor maker's end-of-line bench or a robot fleet's nightly bags are a *population*: the
question is how its figures spread and which units stand out, not one report per log.

- :mod:`.row`: one log -> one :class:`~.row.SurveyRow` (identification with its 90 % intervals, the
  gyro's checks, tilt noise, the recommended method's errors, the findings); a log that cannot be
  read or analysed is a row with its error. :func:`~.row.survey_one` is the task every executor
  runs; :class:`~.row.SurveyOptions` are the options it runs with (hashable, picklable).
- :mod:`.family`: the out-of-family rule (median +- k scaled MAD, and an interval that misses the
  population's band) over the rows.
- :mod:`.run`: the executors (in this process, a local process pool, a ``dask.distributed``
  cluster), the resumable store (``survey.jsonl``, results keyed by the log's content and the
  options) and :class:`~.run.SurveyResult`.

The concurrency lives in :mod:`.run` only: the per-log task is an ordinary pure call.
"""

from tiltlog.population.family import FIGURES, FamilyRule, Outlier, out_of_family
from tiltlog.population.row import SurveyOptions, SurveyRow, log_digest, survey_one

__all__ = ["FIGURES", "FamilyRule", "Outlier", "out_of_family", "SurveyOptions", "SurveyRow", "log_digest",
           "survey_one"]
