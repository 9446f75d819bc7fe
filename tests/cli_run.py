"""The CLI as the tests call it: ``run(*args)`` through click's CliRunner, exit 0 asserted unless ``ok=False``."""

from click.testing import CliRunner

from tiltlog.cli import cli


def run(*args, ok=True):
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    if ok:
        assert res.exit_code == 0, res.output + res.stderr
    return res
