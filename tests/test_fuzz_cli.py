"""Exit 3 only for bugs, proven by fuzzing (issue 27, item 4): seeded, time-bounded hypothesis property tests
through the CLI.

Mutated CSV logs (cells and layouts), real MCAPs written with the ``mcap`` library (``sample_logs/*.mcap``,
ROS 2 CDR in zstd chunks, and a JSON one from ``tiltlog simulate``) truncated or with bits flipped in their
chunks, summary, footer or magic, and params files with every field mutated (non-finite, huge, negative,
wrong type), run through ``info``, ``identify``, ``fuse`` and ``report``. Every run must exit 0 or 2 with at most
one error line, print no Python / numpy warning, leave every input as it was and no output half-written
(:func:`fuzz_harness.run` checks all of it, within a time budget and an address-space limit).

``derandomize=True``: the examples are a fixed function of the test, the same on every run. The default run
tries a few examples per input kind (``info`` and ``fuse`` with a params file, under a second each); the
``slow``-marked variants try many more, through every command. ``scripts/fuzz_campaign.py`` runs a larger
campaign and prints the counts.
"""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from fuzz_harness import mutate_csv, mutate_mcap, mutate_params, run
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from params_good import GOOD

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


class _Draw:
    """A fuzz_harness.Chooser over hypothesis' ``data.draw``."""

    def __init__(self, data) -> None:
        self.data = data

    def choice(self, seq):
        return self.data.draw(st.sampled_from(list(seq)))

    def integer(self, lo, hi):
        return self.data.draw(st.integers(lo, hi))


def _settings(n: int):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A 35 s simulated swing as CSV and as JSON MCAP (just long enough to identify), and the ROS 2 sample."""
    d = tmp_path_factory.mktemp("fuzzbase")
    for name in ("run.csv", "run.mcap"):
        out = run(["simulate", "swing", "--duration-s", "35", "--seed", "11", "-o", d / name], inputs=[])
        assert out.exit_code == 0 and not out.problems, out
    return {"csv": (d / "run.csv").read_text(), "mcap_json": (d / "run.mcap").read_bytes(),
            "mcap_ros2": (SAMPLES / "swing.mcap").read_bytes()}


def _assert_kept(out) -> None:
    assert not out.problems, f"{out.args}: {out.problems}\nstderr: {out.stderr[-600:]}"


def _command(kind: str, log: Path, work: Path, params: Path | None = None) -> tuple[list, list[Path]]:
    """The command line for ``kind`` on ``log`` and the outputs it may write."""
    extra = ["--params", params] if params is not None else []
    if kind == "info":
        return ["info", log], []
    if kind == "identify":
        return ["identify", log, "-o", work / "p.toml", "--json"], [work / "p.toml"]
    if kind == "fuse":
        return ["fuse", log, "--method", "model" if params is not None else "cf", "-o", work / "e.csv", *extra], \
            [work / "e.csv"]
    return ["report", log, "-o", work / "rep", "--methods", "cf,model", *extra], [work / "rep"]


def _assert_complete(out, outputs: list[Path]) -> None:
    """A run that succeeded wrote whole files (parse them)."""
    if out.exit_code != 0:
        return
    for o in outputs:
        if o.suffix == ".csv":
            assert len(pd.read_csv(o)) > 0
        elif o.suffix == ".toml":
            tomllib.loads(o.read_text())
        elif o.name == "rep":
            json.loads((o / "metrics.json").read_text())
            assert (o / "report.md").read_text().startswith("#")


def _fuzz_csv(base, tmp_path_factory, data, kind: str) -> None:
    blob, what = mutate_csv(base["csv"], _Draw(data))
    work = tmp_path_factory.mktemp("csv")
    log = work / "log.csv"
    log.write_bytes(blob)
    args, outputs = _command(kind, log, work)
    out = run(args, inputs=[log], outputs=outputs, budget_s=120)
    _assert_kept(out)
    _assert_complete(out, outputs)
    shutil.rmtree(work)


def _fuzz_mcap(base, tmp_path_factory, data, kind: str) -> None:
    which = data.draw(st.sampled_from(["mcap_json", "mcap_ros2"]))
    blob, what = mutate_mcap(base[which], _Draw(data))
    work = tmp_path_factory.mktemp("mcap")
    log = work / "log.mcap"
    log.write_bytes(blob)
    args, outputs = _command(kind, log, work)
    out = run(args, inputs=[log], outputs=outputs, budget_s=120)
    _assert_kept(out)
    _assert_complete(out, outputs)
    shutil.rmtree(work)


def _fuzz_params(base, tmp_path_factory, data, kind: str) -> None:
    from toml_any import dumps

    mutated, what = mutate_params(GOOD, _Draw(data))
    work = tmp_path_factory.mktemp("params")
    log = work / "log.csv"
    log.write_text(base["csv"])
    params = work / "p.toml"
    params.write_text(mutated if isinstance(mutated, str) else dumps(mutated))
    args, outputs = _command(kind, log, work, params)
    out = run(args, inputs=[log, params], outputs=outputs, budget_s=120)
    _assert_kept(out)
    _assert_complete(out, outputs)
    shutil.rmtree(work)


# The default run: a few examples each, info and fuse (fast).

@_settings(12)
@given(data=st.data())
def test_fuzz_csv_info(base, tmp_path_factory, data):
    _fuzz_csv(base, tmp_path_factory, data, "info")


@_settings(6)
@given(data=st.data())
def test_fuzz_mcap_info(base, tmp_path_factory, data):
    _fuzz_mcap(base, tmp_path_factory, data, "info")


@_settings(10)
@given(data=st.data())
def test_fuzz_params_fuse(base, tmp_path_factory, data):
    _fuzz_params(base, tmp_path_factory, data, "fuse")


# The slow variants: many more examples, every command.

@pytest.mark.slow
@pytest.mark.parametrize("kind,n", [("info", 150), ("identify", 25), ("fuse", 25), ("report", 10)])
def test_fuzz_csv_slow(base, tmp_path_factory, kind, n):
    @_settings(n)
    @given(data=st.data())
    def check(data):
        _fuzz_csv(base, tmp_path_factory, data, kind)
    check()


@pytest.mark.slow
@pytest.mark.parametrize("kind,n", [("info", 100), ("identify", 20), ("fuse", 20), ("report", 8)])
def test_fuzz_mcap_slow(base, tmp_path_factory, kind, n):
    @_settings(n)
    @given(data=st.data())
    def check(data):
        _fuzz_mcap(base, tmp_path_factory, data, kind)
    check()


@pytest.mark.slow
@pytest.mark.parametrize("kind,n", [("fuse", 150), ("report", 10)])
def test_fuzz_params_slow(base, tmp_path_factory, kind, n):
    @_settings(n)
    @given(data=st.data())
    def check(data):
        _fuzz_params(base, tmp_path_factory, data, kind)
    check()
