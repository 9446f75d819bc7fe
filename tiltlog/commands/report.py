"""``tiltlog report`` end to end: read, analyse, draw and write -- with the figures drawn in a worker pool.

Command-level orchestration (like :mod:`tiltlog.commands.check`, it touches files and filters at
once). The domain runs sequentially: each log is read and analysed here
(:func:`tiltlog.analysis.analyse`). Concurrency stays at this edge, in a standard pool
(:func:`tiltlog.parallel.worker_pool`: fork start method, BLAS limited to one thread in each
worker, niced) forked before the first log is read, while this process is small; the workers
import matplotlib and the figure modules while this process imports the analysis and reads the
log, and this process never imports matplotlib. Each figure goes to them as its spec
(:func:`tiltlog.render.figure_data.figure_specs`: decimated lines and labels, pickled in a
millisecond, where the log's arrays would be hundreds of MB): the figures that need only the
identification and the "before" references (:data:`~tiltlog.render.figure_data.EARLY_FIGURES`) as soon as
those exist, drawn while the fused methods run here; the others once the log's analysis exists,
drawn while the next log is read and analysed. Only the figures' bytes come back; this process
writes every file (atomically, :func:`tiltlog.render.write.write_report`).

``report.html``'s series (:func:`tiltlog.render.html.log_series`: numpy only) are packed here right after
a log's figure specs are sent, so the packing runs while the workers draw.

Without a pool (one CPU, no ``fork``: said on stderr; ``TILTLOG_SERIAL=1``: silently) or when a
worker dies (said on stderr), the figures are drawn here instead. The files are the same either way.
A log that cannot be read or analysed does not stop the batch (see :func:`run_report`).
"""

from __future__ import annotations

import os
from concurrent.futures import CancelledError, Future
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from tiltlog.defaults import DEFAULT_SKIP_S
from tiltlog.messages import name_once as _name_once, without_name as _without_name
from tiltlog.parallel import terminate_pool, worker_pool
from tiltlog.render.layout import FIGURE_KEYS

if TYPE_CHECKING:
    from tiltlog.log import Log
    from tiltlog.paramset import ParamSet

__all__ = ["run_report", "report_command"]


def _import_figure_modules() -> None:
    """In a worker as it starts: matplotlib and the figure modules, before its first figure."""
    import importlib

    for name in ("tiltlog.render.write", "tiltlog.render.figures", "tiltlog.render.bode_plot"):
        importlib.import_module(name)


def _draw(key: str, data, fmt: str) -> dict[str, bytes]:
    """In a worker: figure ``key`` drawn from its spec, as ``fmt`` bytes."""
    from tiltlog.render import write

    return {key: write.render_spec(key, data, fmt)}


class _Figures:
    """The figures of each log's analysis, drawn by a fork pool started before the first log is read."""

    def __init__(self, warn: Callable[[str], None], fmt: str) -> None:
        self._warn = warn
        self._fmt = fmt
        self._pool = None
        self._futures: dict[int, list[Future]] = {}
        self._sent: dict[int, set[str]] = {}
        self._said = False

    @property
    def drawing(self) -> bool:
        """True while a pool draws the figures (False: they are drawn in this process, when written)."""
        return self._pool is not None

    def start(self) -> None:
        """Fork the workers now (a fork pool forks them all at its first task), or say why there are none."""
        pool, why = worker_pool(len(FIGURE_KEYS), nice=10, prepare=_import_figure_modules)
        if pool is None:
            self._fall_back(why)
            return
        self._pool = pool
        try:
            pool.submit(int)                 # a task that draws nothing: it forks the workers now
        except (BrokenProcessPool, RuntimeError, OSError) as exc:
            self._fall_back(f"no worker pool ({exc})")

    def _submit(self, index: int, key: str, data) -> None:
        try:
            fut = self._pool.submit(_draw, key, data, self._fmt)
        except (BrokenProcessPool, RuntimeError):
            self._fall_back("a figure worker died")
            return
        self._futures.setdefault(index, []).append(fut)
        self._sent.setdefault(index, set()).add(key)

    def send(self, index: int, specs: Mapping[str, object]) -> None:
        """Hand the ``index``-th log's figure specs (key -> spec) to the pool (:meth:`sent` says which went)."""
        for key, data in specs.items():
            if self._pool is None:
                return
            self._submit(index, key, data)

    def sent(self, index: int) -> set[str]:
        """The figure keys of the ``index``-th log handed to the pool so far."""
        return set(self._sent.get(index, ()))

    def collect(self, index: int) -> dict[str, bytes]:
        """The bytes of the ``index``-th log's figures drawn by the pool (those missing: draw them here)."""
        out: dict[str, bytes] = {}
        try:
            for fut in self._futures.pop(index, []):
                out.update(fut.result())
        except (BrokenProcessPool, CancelledError):
            self._fall_back("a figure worker died")
            return {}
        return out

    def _fall_back(self, why: str | None) -> None:
        if why is not None and not self._said:   # once: every later log's figures are drawn here too
            self._warn(f"figures drawn in this process ({why})")
            self._said = True
        self._close_pool()

    def _close_pool(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:        # joins the workers (idle once their figures are drawn)
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        self._close_pool()
        self._futures.clear()

    def abort(self) -> None:
        """An interrupt or an error: the workers stopped now, their figures dropped."""
        pool, self._pool = self._pool, None
        if pool is not None:
            terminate_pool(pool)
        self._futures.clear()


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
    html: bool = True,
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
    html : bool
        Also write ``report.html`` (:mod:`tiltlog.render.html`).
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
    from tiltlog.errors import TiltlogError
    from tiltlog.methods import METHODS

    methods = tuple(METHODS if methods is None else methods)
    figures = _Figures(warn, fmt)
    try:
        figures.start()                      # before the analysis is imported and any log read
        from tiltlog.render.figure_data import EARLY_FIGURES, figure_keys, figure_specs  # numpy only

        analyses, labels, failed, packed = [], [], {}, []
        n = len(paths)
        for i, path in enumerate(paths):
            progress(f"[{i + 1}/{n}] loading {path}")

            def early(part, i=i):
                if figures.drawing:
                    figures.send(i, figure_specs(part, EARLY_FIGURES))

            try:
                log = load(path)
                from tiltlog.analysis import analyse  # scipy: once a log is read (a bad file fails sooner)

                for w in log.warnings:
                    warn(_name_once(path, w))
                progress(f"[{i + 1}/{n}] identifying and running {len(methods)} methods on {log.n_samples} samples")
                analysis = analyse(log, paramset=paramset, methods=methods, skip_s=skip_s, on_references=early)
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
            for key in [k for k in figure_keys(analysis) if k not in figures.sent(i)]:
                if figures.drawing:              # each as soon as its spec is built: the pool starts on it
                    figures.send(i, figure_specs(analysis, (key,)))
            if html:                             # the page's series, packed here while the workers draw
                from tiltlog.render.html import log_series  # numpy only
                from tiltlog.render.html_data import BUDGET_BYTES

                packed.append(log_series(analysis, budget_bytes=BUDGET_BYTES // n))  # the page's bound, shared
        if not analyses:
            raise TiltlogError(_name_once(*next(iter(failed.items()))) if len(failed) == 1 else
                               f"none of the {n} logs could be reported: "
                               + "; ".join(_name_once(p, m) for p, m in failed.items()))
        rendered = [figures.collect(i) for i, _ in labels]
        from tiltlog.render.write import write_report  # matplotlib only for a figure not drawn by the pool

        return write_report(analyses, [p for _, p in labels], out_dir, progress=progress, rendered=rendered,
                            failed=failed, order=list(paths), fmt=fmt, html=html, packed=packed if html else None,
                            warn=warn)
    except BaseException:
        figures.abort()
        raise
    finally:
        figures.close()


def report_command(log_paths: Sequence[str], load, out_dir: str, *, params_path: str | None = None,
                   methods: Sequence[str] | None = None, skip_s: float = DEFAULT_SKIP_S, fmt: str = "png",
                   html: bool = True) -> None:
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
    methods, skip_s, fmt, html
        As :func:`run_report`.

    Raises
    ------
    TiltlogError
        When a log could not be reported (the others are, and its error is in ``report.md``).
    """
    import functools

    import click

    from tiltlog.commands.session import SESSION, check_outputs, output, progress, read_paramset, warn
    from tiltlog.errors import TiltlogError
    from tiltlog.io.swapdir import directory_lock
    from tiltlog.render.report_text import format_report_summary
    from tiltlog.render.layout import report_members

    check_outputs([*log_paths, params_path], output(out_dir, is_dir=True, members=report_members(out_dir, log_paths)))
    with directory_lock(out_dir):    # a second run into out_dir refuses now, before any work
        paramset = read_paramset(params_path)
        try:
            metrics = run_report(log_paths, functools.partial(load, quiet=True), out_dir, paramset=paramset,
                                 methods=methods, skip_s=skip_s, progress=progress, warn=warn, fmt=fmt, html=html)
        finally:
            if len(log_paths) > 1:
                SESSION.current = None  # a batch's error line is the batch's, not named after its last log
    click.echo(format_report_summary(metrics, out_dir))
    failed = metrics.get("failed", [])
    if failed:
        raise TiltlogError(f"{len(failed)} of {len(log_paths)} logs could not be reported ("
                           + ", ".join(f["log"] for f in failed) + "); their errors are in report.md")
