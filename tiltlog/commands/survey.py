"""``tiltlog survey`` end to end: many logs, one row each, who is out of family.

Check the outputs against every input before any work; plan (each log's content digest); run what
an earlier run of the same survey has not finished (:mod:`tiltlog.population.run`: in this
process, on local workers, or on a Dask cluster), each row streamed into ``survey.jsonl`` as it
finishes, a progress bar on stderr; then write ``survey.csv``, ``survey.parquet``, ``survey.json``,
``survey.md`` and ``survey.png``, each atomically.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import Sequence

import click

__all__ = ["survey_command", "SURVEY_FILES"]

#: What a survey writes into its directory (besides the resumable store ``survey.jsonl``).
SURVEY_FILES = ("survey.csv", "survey.parquet", "survey.json", "survey.md", "survey.png")


class _Bar:
    """Progress on stderr: one line redrawn in place on a terminal, else a plain line per finished log."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.drawn = False

    def __call__(self, task, row, progress) -> None:
        from tiltlog.render.survey_text import progress_line

        if self.tty:
            click.echo("\r\x1b[2K" + progress_line(progress, row), err=True, nl=False)
            self.drawn = True
        else:
            click.echo("tiltlog: survey " + progress_line(progress, row), err=True)

    def close(self) -> None:
        if self.drawn:
            click.echo("", err=True)
            self.drawn = False


def _parquet_bytes(frame) -> bytes | None:
    try:
        import pyarrow  # noqa: F401  (pandas' Parquet engine)
    except ImportError:
        return None
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    return buf.getvalue()


def survey_command(log_items: Sequence[str], load, out_dir: str, *, params_path: str | None = None,
                   methods: Sequence[str] | None = None, skip_s: float | None = None, jobs: int | None = None,
                   scheduler: str | None = None) -> None:
    """Survey ``log_items`` (paths and glob patterns) into ``out_dir``.

    Raises
    ------
    TiltlogError
        Before any work: no log, an output over an input, an unreadable params file, an unreachable
        scheduler. After the survey (its files written): when some logs could not be analysed
        (their errors are rows), so that a script notices.
    """
    from tiltlog.commands.session import check_outputs, output, progress, read_paramset, warn
    from tiltlog.errors import TiltlogError
    from tiltlog.io.atomic import atomic_write
    from tiltlog.parallel import usable_cpus
    from tiltlog.population.row import SurveyOptions
    from tiltlog.population.run import STORE_NAME, Store, expand_paths, run_survey

    paths = expand_paths(list(log_items))
    if not paths:
        raise TiltlogError("no log to survey: give LOG files, bag directories or glob patterns ('bench/*.csv')")
    check_outputs([*paths, params_path], output(out_dir, is_dir=True, members=(*SURVEY_FILES, STORE_NAME)))
    read_paramset(params_path)  # a bad file fails here, in one line, not once per log
    options = SurveyOptions.with_params(params_path, map_items=tuple(load.map_items), unit_items=tuple(load.unit_items),
                                        rate_hz=load.rate_hz, time_source=load.time_source, decimal=load.decimal,
                                        methods=None if methods is None else tuple(methods), skip_s=skip_s)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out)
    n_jobs = usable_cpus() if jobs is None else jobs
    bar = _Bar()
    try:
        result = run_survey(paths, options, jobs=n_jobs, scheduler=scheduler, store=store, on_row=bar,
                            say=lambda m: progress(f"survey: {m}"))
    finally:
        bar.close()
    if store.dropped_lines:
        warn(f"{store.path}: {store.dropped_lines} unreadable line(s) of an earlier run skipped (those logs were redone)")
    _write(result, out, params_path, atomic_write, warn)
    from tiltlog.render.survey_text import survey_summary

    for line in survey_summary(result):
        click.echo(line)
    click.echo(f"survey written to {out}/ (survey.md, survey.csv, survey.png)")
    if result.failed:
        n = len(result.failed)
        raise TiltlogError(f"{n} of {len(result.rows)} logs could not be analysed; their errors are rows of "
                           f"{out / 'survey.csv'} and {out / 'survey.md'}")


def _write(result, out: Path, params_path, atomic_write, warn) -> None:
    import json

    from tiltlog.population.run import jsonable
    from tiltlog.render.survey_figures import plot_survey
    from tiltlog.render.survey_text import survey_markdown
    from tiltlog.render.write import render_figure

    frame = result.to_frame()
    with atomic_write(out / "survey.csv") as f:
        frame.to_csv(f, index=False, lineterminator="\n")
    pq = _parquet_bytes(frame)
    if pq is None:
        warn("survey.parquet not written: pandas needs pyarrow for Parquet (pip install 'tiltlog[parquet]')")
    else:
        with atomic_write(out / "survey.parquet", "wb") as f:
            f.write(pq)
    with atomic_write(out / "survey.json") as f:
        json.dump(result.to_dict(), f, indent=1, allow_nan=False, default=jsonable)
        f.write("\n")
    fig = plot_survey(result)
    if fig is not None:
        png = render_figure(fig, "png")
        with atomic_write(out / "survey.png", "wb") as f:
            f.write(png)
    with atomic_write(out / "survey.md") as f:
        f.write(survey_markdown(result, params=params_path, figure="survey.png" if fig is not None else None))

