"""``tiltlog report`` end to end: read, analyse, draw and write -- with the figures drawn in a worker pool.

Command-level orchestration (like :mod:`tiltlog.commands.check`, it touches files and filters at
once). The domain runs sequentially: each log is read and analysed here
(:func:`tiltlog.analysis.analyse`). Concurrency stays at this edge: once a log's analysis exists, its
figures -- independent pure calls, :func:`tiltlog.render.write.render_figures` -- are handed to a
standard pool (:func:`tiltlog.parallel.worker_pool`: fork start method, so the workers inherit the
analysis instead of unpickling it; BLAS limited to one thread in each worker) and are drawn while
the next log is read and analysed here. Only the figures' bytes come back; this process writes
every file (atomically, :func:`tiltlog.render.write.write_report`).

Without a pool (one CPU, no ``fork``: said on stderr; ``TILTLOG_SERIAL=1``: silently) or when a
worker dies (said on stderr), the figures are drawn here instead. The files are the same either way.
A log that cannot be read or analysed does not stop the batch (see :func:`run_report`).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Callable, Sequence

from tiltlog.defaults import DEFAULT_SKIP_S
from tiltlog.messages import name_once as _name_once, without_name as _without_name
from tiltlog.parallel import worker_pool

if TYPE_CHECKING:
    from tiltlog.log import Log
    from tiltlog.paramset import ParamSet

__all__ = ["run_report", "report_command"]

#: The analyses the figure workers draw from: set before a pool forks, read in the workers.
_ANALYSES: dict[int, object] = {}


def _draw(index: int, key: str, fmt: str) -> dict[str, bytes]:
    """In a worker: one figure of the ``index``-th log's analysis, as ``fmt`` bytes."""
    from tiltlog.render.write import render_figures

    return render_figures(_ANALYSES[index], (key,), fmt)


def _import_figure_modules() -> None:
    """matplotlib and the figure modules, imported here so that the forked workers inherit them."""
    import importlib

    for name in ("tiltlog.render.write", "tiltlog.render.bode_plot"):  # figures, markdown, matplotlib
        importlib.import_module(name)


class _Figures:
    """Figures of each log's analysis, drawn by a fork pool started once that analysis exists."""

    def __init__(self, warn: Callable[[str], None]) -> None:
        self._warn = warn
        self._pools: dict[int, object] = {}
        self._futures: dict[int, list[Future]] = {}
        self._serial = False
        self._importing: threading.Thread | None = None

    def preimport(self) -> None:
        """Import the figure modules in a thread while this process analyses the first log.

        The analysis leaves the second CPU mostly idle; without this every forked worker imports
        matplotlib itself (about a second) before it draws. Joined before any fork.
        """
        if self._importing is None and os.environ.get("TILTLOG_SERIAL") != "1":
            self._importing = threading.Thread(target=_import_figure_modules, name="tiltlog-import", daemon=True)
            self._importing.start()

    def _joined(self) -> None:
        if self._importing is not None:
            self._importing.join()

    def start(self, index: int, analysis, fmt: str) -> None:
        """Hand the figures of ``analysis`` (the ``index``-th log's) to a new pool, unless there is none."""
        from tiltlog.render.write import figure_makers

        self._joined()  # never fork while a thread imports
        if self._serial:
            return
        keys = list(figure_makers(analysis))
        _ANALYSES[index] = analysis
        # niced: nothing waits for the figures before the last log is analysed here
        pool, why = worker_pool(len(keys), nice=10)
        if pool is None:
            self._fall_back(why)
            return
        self._pools[index] = pool
        self._futures[index] = [pool.submit(_draw, index, k, fmt) for k in keys]
        # no shutdown(wait=False) here: it would drop the pool's manager thread, and close()'s
        # shutdown(wait=True) could then return before the workers are reaped

    def collect(self, index: int) -> dict[str, bytes]:
        """The bytes of the ``index``-th log's figures (``{}``: draw them here)."""
        out: dict[str, bytes] = {}
        try:
            for fut in self._futures.pop(index, []):
                out.update(fut.result())
        except BrokenProcessPool:
            self._fall_back("a figure worker died")
            return {}
        finally:
            self._close_pool(index)
        return out

    def _close_pool(self, index: int) -> None:
        pool = self._pools.pop(index, None)
        if pool is not None:        # joins the workers (they are idle once their figures are drawn)
            pool.shutdown(wait=True, cancel_futures=True)

    def _fall_back(self, why: str | None) -> None:
        if why is not None and not self._serial:
            self._warn(f"figures drawn in this process ({why})")
        self._serial = True

    def close(self) -> None:
        self._joined()
        for index in list(self._pools):
            self._close_pool(index)
        self._futures.clear()
        _ANALYSES.clear()


def run_report(
    paths: Sequence[str],
    load: Callable[[str], Log],
    out_dir: str | os.PathLike,
    *,
    paramset: ParamSet | None = None,
    methods: Sequence[str] | None = None,
    skip_s: float = DEFAULT_SKIP_S,
    progress: Callable[[str], None] = lambda message: None,
    warn: Callable[[str], None] = lambda message: None,
    fmt: str = "png",
) -> dict:
    """Analyse every log of ``paths`` and write the report into ``out_dir``; the ``metrics.json`` object.

    Parameters
    ----------
    paths : sequence of str
        The logs (their labels in the report).
    load : callable
        ``load(path) -> Log`` (it must not print: the log's warnings go to ``warn``).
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
        gyro checks', an identification failure, figures drawn here because no worker pool could
        be used).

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
    from tiltlog.analysis import analyse
    from tiltlog.errors import TiltlogError
    from tiltlog.filters import METHODS

    methods = tuple(METHODS if methods is None else methods)
    figures = _Figures(warn)
    try:
        analyses, labels, failed = [], [], {}
        n = len(paths)
        for i, path in enumerate(paths):
            progress(f"[{i + 1}/{n}] loading {path}")
            try:
                log = load(path)
                figures.preimport()
                for w in log.warnings:
                    warn(_name_once(path, w))
                progress(f"[{i + 1}/{n}] identifying and running {len(methods)} methods on {log.n_samples} samples")
                analysis = analyse(log, paramset=paramset, methods=methods, skip_s=skip_s)
            except TiltlogError as exc:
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
            analyses.append(analysis)
            labels.append((i, path))
            figures.start(i, analysis, fmt)
        if not analyses:
            raise TiltlogError(_name_once(*next(iter(failed.items()))) if len(failed) == 1 else
                               f"none of the {n} logs could be reported: "
                               + "; ".join(_name_once(p, m) for p, m in failed.items()))
        rendered = [figures.collect(i) for i, _ in labels]
        from tiltlog.render.write import write_report  # matplotlib: imported by figures.preimport meanwhile

        return write_report(analyses, [p for _, p in labels], out_dir, progress=progress, rendered=rendered,
                            failed=failed, order=list(paths), fmt=fmt)
    finally:
        figures.close()


def report_command(log_paths: Sequence[str], load, out_dir: str, *, params_path: str | None = None,
                   methods: Sequence[str] | None = None, skip_s: float = DEFAULT_SKIP_S, fmt: str = "png") -> None:
    """What the CLI calls: the outputs checked, :func:`run_report`, one line per log on stdout.

    Parameters
    ----------
    log_paths : sequence of str
        The logs.
    load : tiltlog.commands.session.Loader
        The command's channel options.
    out_dir : str
        The report directory.
    params_path : str, optional
        A params file (default: identify each log, default parameters).
    methods, skip_s, fmt
        As :func:`run_report`.

    Raises
    ------
    TiltlogError
        When a log could not be reported (the others are, and its error is in ``report.md``).
    """
    import functools

    import click

    from tiltlog.commands.session import check_outputs, output, progress, read_paramset, warn
    from tiltlog.errors import TiltlogError
    from tiltlog.render.report_text import format_report_summary
    from tiltlog.render.layout import report_members

    check_outputs([*log_paths, params_path], output(out_dir, is_dir=True, members=report_members(out_dir, log_paths)))
    paramset = read_paramset(params_path)
    metrics = run_report(log_paths, functools.partial(load, quiet=True), out_dir, paramset=paramset, methods=methods,
                         skip_s=skip_s, progress=progress, warn=warn, fmt=fmt)
    click.echo(format_report_summary(metrics, out_dir))
    failed = metrics.get("failed", [])
    if failed:
        raise TiltlogError(f"{len(failed)} of {len(log_paths)} logs could not be reported ("
                           + ", ".join(f["log"] for f in failed) + "); their errors are in report.md")
