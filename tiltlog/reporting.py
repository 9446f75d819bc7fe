"""``tiltlog report`` end to end: read, analyse, draw and write, overlapped on two cores.

Command-level orchestration (like :mod:`tiltlog.regression`, it touches files and filters at
once). Where :func:`tiltlog.parallel.fork_enabled` allows it, the slow steps overlap:

* :class:`LogPrefetch` reads the first log in a child process while the parent imports the
  analysis stack (scipy) and matplotlib, and each next log while the current one is analysed;
* the slowest method (``model``) runs in a child beside the others;
* each figure is drawn in its own (niced) child: those that need only the identification and the
  "before" references (delay, gyro drift, Bode) while the fused methods run, the others
  (comparison, errors) once every method has run.

Children only compute and send back (a :class:`~tiltlog.log.Log`, PNG bytes); the parent writes
every file (atomically, :func:`tiltlog.report.write.write_report`). Without forking, or when a
child fails, the same calls run in the parent: the files are the same either way.

This module imports nothing heavy at import time: the prefetch must fork before scipy and
matplotlib are imported for the reading to overlap with the importing.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Callable, Sequence

from tiltlog.messages import name_once as _name_once, without_name as _without_name
from tiltlog.parallel import ForkedCall

if TYPE_CHECKING:  # not at run time: scipy and matplotlib must not be imported before the first fork
    from tiltlog.log import Log
    from tiltlog.paramset import ParamSet

__all__ = ["LogPrefetch", "run_report"]


class LogPrefetch:
    """Logs read ahead in child processes: the first at once, each next one when its predecessor is taken.

    Parameters
    ----------
    paths : sequence of str
        The logs, in the order :meth:`get` takes them.
    load : callable
        ``load(path) -> Log``; runs in a child (it must not print: the caller prints the log's
        warnings).

    Notes
    -----
    Use it as a context manager (or call :meth:`close`): a read nobody takes is stopped.
    """

    def __init__(self, paths: Sequence[str], load: Callable[[str], Log]) -> None:
        self.paths = list(paths)
        self._load = load
        self._pending: dict[int, ForkedCall] = {}
        self._start(0)

    def _start(self, i: int) -> None:
        if i < len(self.paths) and i not in self._pending:
            self._pending[i] = ForkedCall(self._load, self.paths[i])

    def get(self, i: int) -> Log:
        """The ``i``-th log (waits for its read; starts reading the next one).

        Raises
        ------
        TiltlogError
            What reading the log raised.
        """
        self._start(i)
        log = self._pending.pop(i).result()
        self._start(i + 1)
        return log

    def close(self) -> None:
        """Stop the reads nobody took."""
        for call in self._pending.values():
            call.cancel()
        self._pending.clear()

    def __enter__(self) -> LogPrefetch:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _BackgroundFigures:
    """Figures of each log's analysis, drawn in children as their inputs become ready."""

    def __init__(self) -> None:
        self._calls: dict[int, list[ForkedCall]] = {}

    def start(self, index: int, analysis, keys: Sequence[str], fmt: str = "png") -> None:
        from tiltlog.report.write import render_figures

        # niced: the figures wait for nothing, the analysis of the next methods (or log) is on the critical path
        self._calls.setdefault(index, []).append(ForkedCall(render_figures, analysis, tuple(keys), fmt, nice=19))

    def collect(self, index: int) -> dict[str, bytes]:
        out: dict[str, bytes] = {}
        for call in self._calls.pop(index, []):
            out.update(call.result())
        return out

    def cancel_log(self, index: int) -> None:
        for call in self._calls.pop(index, []):
            call.cancel()

    def cancel(self) -> None:
        for calls in self._calls.values():
            for call in calls:
                call.cancel()
        self._calls.clear()


def run_report(
    logs: LogPrefetch,
    out_dir: str | os.PathLike,
    *,
    paramset: ParamSet | None = None,
    methods: Sequence[str] | None = None,
    skip_s: float = 2.0,
    progress: Callable[[str], None] = lambda message: None,
    warn: Callable[[str], None] = lambda message: None,
    fmt: str = "png",
) -> dict:
    """Analyse every log of ``logs`` and write the report into ``out_dir``; the ``metrics.json`` object.

    Parameters
    ----------
    logs : LogPrefetch
        The logs (labelled by their paths).
    out_dir : str or os.PathLike
        The report directory (created when missing).
    paramset : ParamSet, optional
        From ``--params``; default: identify each log, default parameters.
    methods : sequence of str, optional
        Methods to run (default all), the "before" references ``tilt`` and ``gyro`` first.
    skip_s : float
        Warm-up left out of the errors, seconds.
    fmt : {"png", "svg", "pdf"}
        The figures' format.
    progress, warn : callable
        Receive progress lines and warnings (a log's own warnings, the identification's and the
        gyro checks', an identification failure).

    Returns
    -------
    dict
        The ``metrics.json`` object. A log that cannot be read or analysed (a
        :class:`~tiltlog.errors.TiltlogError`) does not stop the batch: its error goes into
        ``report.md`` and ``metrics.json``'s ``failed`` list, and the others are reported.

    Raises
    ------
    TiltlogError
        When no log at all could be reported (then nothing is written).
    """
    from tiltlog.errors import TiltlogError
    from tiltlog.analysis import analyse
    from tiltlog.filters import METHODS
    from tiltlog.report.write import EARLY_FIGURES, figure_makers, write_report

    methods = tuple(METHODS if methods is None else methods)
    figures = _BackgroundFigures()
    try:
        analyses, labels, failed = [], [], {}
        n = len(logs.paths)
        for i, path in enumerate(logs.paths):
            progress(f"[{i + 1}/{n}] loading {path}")
            try:
                log = logs.get(i)
            except TiltlogError as exc:
                failed[path] = _without_name(path, str(exc))
                if n > 1:  # a single log's error is the command's error
                    warn(f"{_name_once(path, str(exc))} -- left out of the report")
                continue
            for w in log.warnings:
                warn(_name_once(path, w))
            progress(f"[{i + 1}/{n}] identifying and running {len(methods)} methods on {log.n_samples} samples")
            started: set[str] = set()

            def draw_early(partial, i=i, started=started):
                for key in EARLY_FIGURES:
                    if key in figure_makers(partial):
                        figures.start(i, partial, (key,), fmt)
                        started.add(key)

            try:
                analysis = analyse(log, paramset=paramset, methods=methods, skip_s=skip_s, on_partial=draw_early,
                                   background=("model",))
            except TiltlogError as exc:
                figures.cancel_log(i)
                failed[path] = _without_name(path, str(exc))
                if n > 1:  # a single log's error is the command's error
                    warn(f"{_name_once(path, str(exc))} -- left out of the report")
                continue
            for w in analysis.warnings:
                warn(_name_once(path, w))
            if not analysis.recommended and analysis.results:
                warn(_name_once(path, "nothing recommended: " + analysis.reason))
            if analysis.identified is None:
                warn(f"{path}: not identified ({analysis.identify_error}); model skipped, delay-based methods ran "
                     "with N = 0 -- pass --params from a longer log of the same rig")
            for key in figure_makers(analysis):
                if key not in started:
                    figures.start(i, analysis, (key,), fmt)
            analyses.append(analysis)
            labels.append((i, path))
        if not analyses:
            raise TiltlogError(_name_once(*next(iter(failed.items()))) if len(failed) == 1 else
                               f"none of the {n} logs could be reported: "
                               + "; ".join(_name_once(p, m) for p, m in failed.items()))
        rendered = [figures.collect(i) for i, _ in labels]
        return write_report(analyses, [p for _, p in labels], out_dir, progress=progress, rendered=rendered,
                            failed=failed, order=logs.paths, fmt=fmt)
    finally:
        figures.cancel()
