"""Issue 27 item 2: a report directory changes all at once, under a lock; a dead run's leftovers are cleaned.

:func:`tiltlog.io.swapdir.replace_directory` on its own (content, modes, links, failures, stale staging, the
lock held by another process and released by its death), then ``tiltlog report`` on top of it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_run import run
from tiltlog.io.swapdir import DirectoryBusy, directory_lock, lock_path, replace_directory

ROOT = Path(__file__).resolve().parent.parent


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file() and not p.is_symlink()}


def _siblings(d: Path) -> list[str]:
    return sorted(p.name for p in d.parent.iterdir() if p.name.startswith(f".{d.name}."))


def _old_report(d: Path) -> dict[str, bytes]:
    """A report directory as an earlier run left it (its files listed in metrics.json), plus a file of the user's."""
    d.mkdir(parents=True)
    (d / "metrics.json").write_text(json.dumps({"files": ["metrics.json", "report.md", "old_delay.png"]}))
    (d / "report.md").write_text("old report\n")
    (d / "old_delay.png").write_bytes(b"old png")
    (d / "notes.txt").write_text("mine\n")
    return _files(d)


def test_a_new_directory_appears_complete_with_the_usual_mode(tmp_path):
    target = tmp_path / "a" / "b" / "rep"
    with replace_directory(target) as st:
        assert st.in_place is None and st.path.parent == target.parent and not target.exists()
        (st.path / "report.md").write_text("new\n")
    assert _files(target) == {"report.md": b"new\n"} and _siblings(target) == []
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o777 & ~umask


def test_owned_files_are_replaced_or_removed_and_the_users_kept_as_they_are(tmp_path):
    target = tmp_path / "rep"
    old = _old_report(target)
    os.chmod(target, 0o750)
    notes_inode = (target / "notes.txt").stat().st_ino
    owned = json.loads(old["metrics.json"])["files"]
    with replace_directory(target, owned=owned) as st:
        (st.path / "report.md").write_text("new\n")
        (st.path / "metrics.json").write_text("{}")
        assert _files(target) == old                           # the old report complete until the swap
    assert _files(target) == {"metrics.json": b"{}", "notes.txt": b"mine\n", "report.md": b"new\n"}
    assert (target / "notes.txt").stat().st_ino == notes_inode  # a hard link: the same file, never copied
    assert target.stat().st_mode & 0o777 == 0o750 and _siblings(target) == []


def test_a_failure_leaves_the_old_directory_and_no_temporaries(tmp_path):
    target = tmp_path / "rep"
    old = _old_report(target)
    with pytest.raises(RuntimeError, match="mid-report"):
        with replace_directory(target, owned=["report.md", "metrics.json", "old_delay.png"]) as st:
            (st.path / "report.md").write_text("half\n")
            raise RuntimeError("mid-report")
    assert _files(target) == old and _siblings(target) == []
    fresh = tmp_path / "x" / "y" / "rep"                      # nothing came of it: the parents it made go too
    with pytest.raises(RuntimeError):
        with replace_directory(fresh):
            raise RuntimeError("nothing written")
    assert not (tmp_path / "x").exists()


def test_a_symlinked_directory_keeps_its_link(tmp_path):
    real = tmp_path / "real"
    _old_report(real)
    os.symlink(real, tmp_path / "link")
    with replace_directory(tmp_path / "link", owned=["report.md"]) as st:
        (st.path / "report.md").write_text("new\n")
    assert (tmp_path / "link").is_symlink() and (real / "report.md").read_text() == "new\n"


def test_a_directory_holding_a_subdirectory_is_renamed_into_one_file_at_a_time(tmp_path):
    target = tmp_path / "rep"
    _old_report(target)
    (target / "data").mkdir()
    (target / "data" / "log.csv").write_text("keep\n")
    with replace_directory(target, owned=["report.md", "metrics.json", "old_delay.png"], last=["report.md"]) as st:
        assert st.in_place == "it holds a directory of yours (data/)" and st.path.parent == target
        (st.path / "report.md").write_text("new\n")
        (st.path / "delay.png").write_bytes(b"png")
    assert _files(target) == {"delay.png": b"png", "notes.txt": b"mine\n", "report.md": b"new\n"}
    assert (target / "data" / "log.csv").read_text() == "keep\n" and sorted(os.listdir(target)) == [
        "data", "delay.png", "notes.txt", "report.md"]


def test_a_dead_runs_leftovers_are_cleaned_and_a_moved_aside_report_comes_back(tmp_path):
    target = tmp_path / "rep"
    old = _old_report(target)
    stale_new = tmp_path / ".rep.tiltlog-new-99999-abc"
    stale_new.mkdir()
    (stale_new / "report.md").write_text("half\n")
    os.rename(target, tmp_path / ".rep.tiltlog-old-99999-def")   # killed between the fallback's two renames
    with replace_directory(target, owned=["report.md"]) as st:
        assert _files(target) == old                             # put back first
        (st.path / "report.md").write_text("new\n")
    assert (target / "report.md").read_text() == "new\n" and _siblings(target) == []


HOLDER = """
import sys, time
from tiltlog.io.swapdir import directory_lock
with directory_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(600)
"""


def _hold(target: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(target)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_the_lock_names_the_other_run_and_dies_with_it(tmp_path):
    target = tmp_path / "rep"
    old = _old_report(target)
    proc = _hold(target)
    try:
        with pytest.raises(DirectoryBusy, match=rf"another tiltlog run \(pid {proc.pid}\) is writing"):
            with replace_directory(target, owned=["report.md"]):
                pass
        assert _files(target) == old
        proc.send_signal(signal.SIGKILL)                       # kill -9: the kernel lets the lock go
        proc.wait(timeout=10)
        assert lock_path(target).exists()                     # the dead run's lock file, unlocked
        with replace_directory(target, owned=["report.md"]) as st:
            (st.path / "report.md").write_text("new\n")
        assert (target / "report.md").read_text() == "new\n" and _siblings(target) == []
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_the_lock_is_reentrant_in_one_process(tmp_path):
    target = tmp_path / "rep"
    with directory_lock(target):
        with replace_directory(target) as st:
            (st.path / "a").write_text("a")
        assert lock_path(target).exists()
    assert not lock_path(target).exists() and (target / "a").read_text() == "a"


# ------------------------------------------------------------------------------ tiltlog report on top of it
@pytest.fixture(scope="module")
def log(tmp_path_factory):
    d = tmp_path_factory.mktemp("repdir")
    run("simulate", "swing", "--duration-s", "30", "--seed", "4", "-o", d / "swing.csv")
    return d / "swing.csv"


def test_a_second_report_into_a_busy_directory_refuses_before_any_work(tmp_path):
    log = tmp_path / "never_read.csv"
    log.write_text("time_s,tilt_deg,gyro_dps\n")   # refused before it is read
    target = tmp_path / "rep"
    old = _old_report(target)
    proc = _hold(target)
    try:
        res = run("report", log, "-o", target, ok=False)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert res.exit_code == 2 and len(lines) == 1 and f"(pid {proc.pid})" in lines[0], res.stderr
        assert _files(target) == old
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.slow
def test_an_internal_error_mid_report_leaves_the_old_report(log, tmp_path, monkeypatch):
    import tiltlog.render.write as write

    target = tmp_path / "rep"
    old = _old_report(target)

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug while writing report.md")

    monkeypatch.setenv("TILTLOG_SERIAL", "1")
    monkeypatch.setattr(write, "render_markdown", broken)
    res = run("report", log, "-o", target, ok=False)
    assert res.exit_code == 3 and "ZeroDivisionError" in res.stderr
    assert _files(target) == old and _siblings(target) == [] and sorted(os.listdir(target)) == sorted(old)


@pytest.mark.slow
def test_two_concurrent_reports_never_mix(log, tmp_path):
    """Two real processes into one directory: one writes, the other refuses naming it; the result is whole."""
    target = tmp_path / "rep"
    code = "import sys; from tiltlog.cli import main; sys.argv[0] = 'tiltlog'; sys.exit(main())"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    first = subprocess.Popen([sys.executable, "-c", code, "report", str(log), "-o", str(target)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    while not lock_path(target).exists() and time.monotonic() < end:
        time.sleep(0.01)
    second = subprocess.run([sys.executable, "-c", code, "report", str(log), "-o", str(target)], env=env,
                            capture_output=True, text=True)
    first.communicate(timeout=120)
    assert first.returncode == 0
    assert second.returncode == 2 and f"(pid {first.pid})" in second.stderr
    metrics = json.loads((target / "metrics.json").read_text())
    assert sorted(os.listdir(target)) == sorted(metrics["files"]) and _siblings(target) == []
