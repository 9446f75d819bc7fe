"""CLI output against golden files (regenerate with scripts/make_golden.sh after a deliberate change)."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from tiltlog.cli import cli

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"


def _run(args):
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.stderr
    return res.stdout


@pytest.mark.parametrize("name", ["swing.csv", "fast.mcap"])
def test_info_text_and_json(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    stem = name.replace(".", "_")
    assert _run(["info", f"sample_logs/{name}"]) == (GOLDEN / f"info_{stem}.txt").read_text()
    got = json.loads(_run(["info", f"sample_logs/{name}", "--json"]))
    assert got == json.loads((GOLDEN / f"info_{stem}.json").read_text())


def test_identify_text(monkeypatch):
    monkeypatch.chdir(ROOT)
    assert _run(["identify", "sample_logs/one_direction.csv"]) == (GOLDEN / "identify_one_direction_csv.txt").read_text()
