"""tiltlog.malloc: the command line keeps freed memory for reuse (glibc), and only the command line does."""

import platform
import subprocess
import sys

import pytest

import tiltlog.malloc as malloc

glibc = pytest.mark.skipif(not (sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"),
                           reason="glibc's mallopt only")


@glibc
def test_keep_freed_memory_takes_on_glibc():
    # in a child: the setting is the process's (the test process keeps glibc's defaults)
    out = subprocess.run([sys.executable, "-c", "from tiltlog.malloc import keep_freed_memory as k; print(k())"],
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"


def test_only_the_entry_point_sets_it(monkeypatch):
    calls = []
    monkeypatch.setattr(malloc, "keep_freed_memory", lambda: calls.append(1) or True)
    import tiltlog.cli as cli

    assert calls == []                      # importing the package or the CLI module does not
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert calls == [1]



def test_no_numpy_hugepages_takes_and_obeys_the_environment(monkeypatch):
    switch = malloc._hugepage_switch()
    assert switch is not None                        # the private switch exists in the numpy we support
    before = switch(True)
    try:
        monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
        assert malloc.no_numpy_hugepages() is True
        assert switch(True) is False                 # it was off: the setting took
        monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
        assert malloc.no_numpy_hugepages() is False
        assert switch(True) is True                  # an explicit choice is left alone
    finally:
        switch(before)


def test_the_entry_point_turns_numpy_hugepages_off(monkeypatch):
    calls = []
    monkeypatch.setattr(malloc, "no_numpy_hugepages", lambda: calls.append(1) or True)
    import tiltlog.cli as cli

    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert calls == [1]
