"""A survey's execution: which logs still need analysing, where they run, and the results as they come.

- :func:`plan`: each log's content digest and the key of its result (:meth:`SurveyOptions.key`).
- :class:`Store`: ``survey.jsonl`` in the survey's directory, one JSON line per finished log,
  appended and flushed as each finishes (memory stays bounded however many logs: the parent keeps
  small rows, never an analysis). A survey killed halfway and started again reads it and redoes
  only the logs whose key is not there; a line cut short by the kill is ignored.
- :func:`execute`: the logs' tasks (:func:`~tiltlog.population.row.survey_one`) in this process
  (``jobs=1``), on a local process pool (``jobs>1``: :func:`tiltlog.parallel.worker_pool`, forked,
  BLAS one thread per worker), or on a ``dask.distributed`` cluster (``scheduler=ADDRESS``). Each
  yields ``(task, row, final)`` as tasks finish; a bounded number of tasks is in flight at a time.
- :class:`SurveyResult`: the rows in the order the logs were given, the out-of-family units and
  each figure's summary; ``to_frame()``.

The survey's concurrency is here and in :mod:`tiltlog.distribute`, nowhere else.
"""

from __future__ import annotations

import glob
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

from tiltlog.distribute import run_calls
from tiltlog.errors import TiltlogError
from tiltlog.population.family import FamilyRule, FigureSummary, Outlier, out_of_family
from tiltlog.population.row import ROW_FIELDS, SurveyOptions, SurveyRow, log_digest, survey_one

__all__ = ["LogTask", "Store", "SurveyResult", "Progress", "expand_paths", "plan", "execute", "collect",
           "STORE_NAME"]

#: The resumable store's file name inside the survey's directory.
STORE_NAME = "survey.jsonl"


@dataclass(frozen=True)
class LogTask:
    """One log to survey: its path, its label in the outputs, the key of its result (None: unreadable)."""

    path: str
    label: str
    key: str | None


def expand_paths(items: Sequence[str]) -> list[str]:
    """Logs and glob patterns (``'bench/*.csv'``, ``'fleet/**/*.mcap'``) as paths, in the order given, each once.

    A pattern that matches nothing is an error (a typo would otherwise survey nothing); a name without
    pattern characters is taken as it is (a missing file becomes that log's error row).
    """
    out: list[str] = []
    for item in items:
        if glob.has_magic(item):
            hits = sorted(glob.glob(item, recursive=True))
            if not hits:
                raise TiltlogError(f"no log matches {item!r}")
            out.extend(hits)
        else:
            out.append(item)
    return list(dict.fromkeys(out))


def plan(paths: Sequence[str], options: SurveyOptions) -> list[LogTask]:
    """Each log's task with the key of its result (the log's content digest and the options)."""
    tasks = []
    for p in paths:
        try:
            key = options.key(log_digest(p))
        except OSError:  # missing or unreadable: its task says why, as a row; never reused
            key = None
        tasks.append(LogTask(str(p), str(p), key))
    return tasks


class Store:
    """``survey.jsonl``: one ``{"key": ..., "row": {...}}`` line per finished log (see the module's text)."""

    def __init__(self, directory: str | os.PathLike) -> None:
        self.path = Path(directory) / STORE_NAME
        self.dropped_lines = 0

    def load(self) -> dict[str, dict]:
        """The finished rows by key; lines that do not parse (a line cut by a kill) are counted and skipped."""
        done: dict[str, dict] = {}
        if not self.path.exists():
            return done
        with open(self.path, encoding="utf-8") as f:
            for line in f:
                try:
                    rec = json.loads(line)
                    key, row = rec["key"], rec["row"]
                except (ValueError, KeyError, TypeError):
                    self.dropped_lines += 1
                    continue
                if isinstance(key, str) and isinstance(row, dict):
                    done[key] = row
        return done

    def append(self, key: str | None, row: SurveyRow) -> None:
        """Add one finished row (flushed and synced: a kill after this keeps it). Rows without a key
        (an unreadable log) are not stored: they are redone next time."""
        if key is None:
            return
        line = json.dumps({"key": key, "row": row.to_dict()}, allow_nan=False, default=jsonable) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())


def jsonable(o):
    """``json``'s ``default=`` for the numpy scalars a row may hold."""
    import numpy as np

    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


@dataclass
class Progress:
    """Counts as a survey goes: logs done (this run and reused), failed, and the time left."""

    total: int
    reused: int = 0
    done: int = 0
    failed: int = 0
    started: float = field(default_factory=time.monotonic)

    def add(self, row: SurveyRow) -> None:
        self.done += 1
        if row.error:
            self.failed += 1

    @property
    def finished(self) -> int:
        return self.reused + self.done

    def seconds_left(self) -> float | None:
        """From this run's pace so far (None before the first log has finished)."""
        if self.done == 0:
            return None
        pace = (time.monotonic() - self.started) / self.done
        return pace * (self.total - self.finished)


def execute(tasks: Sequence[LogTask], options: SurveyOptions, *, jobs: int = 1, scheduler: str | None = None,
            say: Callable[[str], None] = lambda _m: None) -> Iterator[tuple[LogTask, SurveyRow, bool]]:
    """Run each task (:func:`tiltlog.distribute.run_calls`: here, on ``jobs`` local workers, or on the Dask
    ``scheduler``), yielding ``(task, row, final)`` as they finish, in any order. ``final`` is False for a
    row that says its worker died (not the log's fault: it is not stored, and a resumed survey redoes it)."""
    calls = [(t.path, options, t.label) for t in tasks]
    for done in run_calls(survey_one, calls, jobs=jobs, scheduler=scheduler, say=say):
        t = tasks[done.index]
        if done.died is not None:
            yield t, SurveyRow(log=t.label, error=f"not analysed: {done.died}"), False
        else:
            yield t, done.value, True


@dataclass(frozen=True, eq=False)
class SurveyResult:
    """A finished survey: one row per log (in the order given), who is out of family, each figure's summary.

    Attributes
    ----------
    rows : tuple of SurveyRow
    outliers : tuple of Outlier
        Every (unit, figure) out of family (:mod:`tiltlog.population.family`).
    summaries : tuple of FigureSummary
    rule : FamilyRule
    reused : int
        Rows taken from an earlier run's store (a resumed survey).
    """

    rows: tuple[SurveyRow, ...]
    outliers: tuple[Outlier, ...]
    summaries: tuple[FigureSummary, ...]
    rule: FamilyRule
    reused: int = 0

    @property
    def failed(self) -> tuple[SurveyRow, ...]:
        return tuple(r for r in self.rows if r.error)

    def out_of_family_logs(self) -> dict[str, list[str]]:
        """Log -> the figures it is out of family for (logs in row order)."""
        out: dict[str, list[str]] = {}
        for o in self.outliers:
            out.setdefault(o.log, []).append(o.figure.column)
        order = {r.log: i for i, r in enumerate(self.rows)}
        return dict(sorted(out.items(), key=lambda kv: order.get(kv[0], len(order))))

    def to_frame(self):
        """One row per log: :data:`~tiltlog.population.row.ROW_FIELDS` and ``out_of_family`` (the figures'
        columns, comma-separated; empty when in family)."""
        import pandas as pd

        ood = self.out_of_family_logs()
        frame = pd.DataFrame([r.to_dict() for r in self.rows], columns=list(ROW_FIELDS))
        frame["out_of_family"] = [",".join(ood.get(r.log, ())) for r in self.rows]
        return frame

    def to_dict(self) -> dict:
        """JSON-able: the rule, each figure's summary, the outliers, and the rows."""
        return {
            "rule": self.rule.describe(),
            "logs": len(self.rows), "failed": len(self.failed), "reused": self.reused,
            "figures": [{"figure": s.figure.column, "n": s.n, "median": s.median, "spread": s.spread,
                         "band": list(s.band), "k": s.k, "min": s.minimum, "max": s.maximum, "judged": s.judged}
                        for s in self.summaries],
            "out_of_family": [{"log": o.log, "figure": o.figure.column, "value": o.value,
                               "interval": None if o.interval is None else list(o.interval),
                               "median": o.median, "band": list(o.band), "z": o.z} for o in self.outliers],
            "rows": [r.to_dict() for r in self.rows],
        }


def collect(tasks: Sequence[LogTask], rows_by_label: dict[str, SurveyRow], rule: FamilyRule = FamilyRule(),
            reused: int = 0) -> SurveyResult:
    """The :class:`SurveyResult` of finished rows, in the tasks' order."""
    rows = tuple(rows_by_label[t.label] for t in tasks if t.label in rows_by_label)
    outliers, summaries = out_of_family([r.to_dict() for r in rows], rule)
    return SurveyResult(rows, tuple(outliers), tuple(summaries), rule, reused)


def run_survey(paths: Iterable[str], options: SurveyOptions, *, jobs: int = 1, scheduler: str | None = None,
               store: Store | None = None, rule: FamilyRule = FamilyRule(),
               on_row: Callable[[LogTask, SurveyRow, Progress], None] | None = None,
               say: Callable[[str], None] = lambda _m: None) -> SurveyResult:
    """Plan, reuse what ``store`` already holds, run the rest (streaming each row into ``store``), collect.

    ``on_row(task, row, progress)`` is called after each log finishes (for a progress bar).
    """
    tasks = plan(list(paths), options)
    done = store.load() if store is not None else {}
    rows: dict[str, SurveyRow] = {}
    todo = []
    for t in tasks:
        if t.key is not None and t.key in done:
            rows[t.label] = SurveyRow.from_dict({**done[t.key], "log": t.label})
        else:
            todo.append(t)
    progress = Progress(total=len(tasks), reused=len(rows))
    for t, row, final in execute(todo, options, jobs=jobs, scheduler=scheduler, say=say):
        if store is not None and final:
            store.append(t.key, row)
        rows[t.label] = row
        progress.add(row)
        if on_row is not None:
            on_row(t, row, progress)
    return collect(tasks, rows, rule, reused=progress.reused)
