"""Fuzzing tiltlog's CLI: input mutators and one run with every check (issue 27, item 4).

Shared by the property tests (``tests/test_fuzz_cli.py``, hypothesis draws the choices) and the standalone
campaign (``scripts/fuzz_campaign.py``, a seeded ``random.Random`` draws them): a mutator takes a
:class:`Chooser` and returns the mutated input plus a description of what it did, so a failure is
reproducible from its words.

:func:`run` invokes the CLI in-process (click's CliRunner) with a time budget (``SIGALRM``: a run that takes
longer is a hang) and an address-space limit (``RLIMIT_AS``: an input that asks for gigabytes fails with
"out of memory" instead of taking the machine), and returns every way the run broke the contract: an
exit status other than 0 / 2, a traceback, an error of more than one line, a Python / numpy warning, an input
changed, an output half-written or left behind by a failed run, a temporary left over, a hang, running out
of memory on a small input.
"""

from __future__ import annotations

import hashlib
import math
import os
import resource
import signal
import struct
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, Sequence

from click.testing import CliRunner

from tiltlog.cli import cli

__all__ = ["Chooser", "RandomChooser", "Outcome", "run", "mutate_csv", "mutate_mcap", "mutate_params",
           "mcap_regions", "CSV_TOKENS", "PARAM_VALUES", "leaf_paths"]


class Chooser(Protocol):
    """Where a mutator's choices come from (hypothesis' ``data.draw`` or a seeded ``random.Random``)."""

    def choice(self, seq: Sequence): ...

    def integer(self, lo: int, hi: int) -> int: ...


class RandomChooser:
    """A :class:`Chooser` over ``random.Random(seed)``."""

    def __init__(self, rng) -> None:
        self.rng = rng

    def choice(self, seq):
        return self.rng.choice(list(seq))

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)


# ---- CSV ---------------------------------------------------------------------------------------------------

#: Cell texts a corrupt logger, a spreadsheet or a person write.
CSV_TOKENS = ("", " ", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e308", "-1e308", "1e309",
              "99999999999999999999", "-99999999999999999999", "9" * 400, "1e-320", "-0", "+5", "0x1F", "1_000",
              "1,5", "1.2.3", "abc", "null", "None", "N/A", "TRUE", '"3.5"', "'", '"', "\x00", "١٢٣", "1e", "e5",
              "--1", "9223372036854775808", "-9223372036854775809", "1.7e18", "0", "1e9", "-1e9", "1e20")

_CSV_OPS = ("cell", "time_cell", "delete_row", "duplicate_row", "swap_rows", "truncate", "drop_field", "extra_field",
            "blank_line", "comment_line", "garbage_line", "rename_header", "drop_header", "duplicate_header",
            "scale_time", "offset_time", "reverse_block", "delimiter", "bom", "crlf", "nul", "long_cell")


def mutate_csv(text: str, c: Chooser, n_ops: int | None = None) -> tuple[bytes, list[str]]:
    """``text`` (a CSV log) with 1-3 mutations; returns the bytes and what was done."""
    lines = text.splitlines()
    done: list[str] = []
    for _ in range(n_ops if n_ops is not None else c.integer(1, 3)):
        op = c.choice(_CSV_OPS)
        n = len(lines)
        if n < 2 and op not in ("truncate", "bom", "crlf", "nul"):
            op = "garbage_line"
        r = c.integer(1, max(1, n - 1))
        if op in ("cell", "time_cell", "long_cell"):
            cells = lines[r].split(",")
            col = 0 if op == "time_cell" else c.integer(0, max(0, len(cells) - 1))
            tok = c.choice(CSV_TOKENS) if op != "long_cell" else "9" * c.integer(1000, 200_000)
            if cells:
                cells[col] = tok
            lines[r] = ",".join(cells)
            done.append(f"{op} line {r + 1} col {col} = {tok[:20]!r}{'...' if len(tok) > 20 else ''}")
        elif op == "delete_row":
            del lines[r]
            done.append(f"delete line {r + 1}")
        elif op == "duplicate_row":
            lines.insert(r, lines[r])
            done.append(f"duplicate line {r + 1}")
        elif op == "swap_rows":
            s = c.integer(1, max(1, n - 1))
            lines[r], lines[s] = lines[s], lines[r]
            done.append(f"swap lines {r + 1} and {s + 1}")
        elif op == "reverse_block":
            k = c.integer(2, 200)
            lines[r:r + k] = lines[r:r + k][::-1]
            done.append(f"reverse {k} lines from {r + 1}")
        elif op == "truncate":
            body = "\n".join(lines)
            k = c.integer(0, len(body))
            lines = body[:k].split("\n")
            done.append(f"truncate at char {k}")
        elif op == "drop_field":
            lines[r] = lines[r].rsplit(",", 1)[0]
            done.append(f"drop last field of line {r + 1}")
        elif op == "extra_field":
            lines[r] += "," + c.choice(CSV_TOKENS)
            done.append(f"extra field on line {r + 1}")
        elif op == "blank_line":
            lines.insert(r, "")
            done.append(f"blank line at {r + 1}")
        elif op == "comment_line":
            lines.insert(r, "# " + c.choice(("note", "time_s,tilt_deg", "a,b,c")))
            done.append(f"comment at {r + 1}")
        elif op == "garbage_line":
            lines.insert(r, c.choice(("\x00\x01\x02", "garbage", ",,,,,,,,,,,,", ";;;", "\ufffd\ufffd", "1,2")))
            done.append(f"garbage line at {r + 1}")
        elif op == "rename_header" and lines:
            cols = lines[0].split(",")
            i = c.integer(0, len(cols) - 1)
            cols[i] = c.choice(("", "x", "time_s", "gyro_dps", "tilt_deg", "time_ns", "time_ms", "t", "encoder"))
            lines[0] = ",".join(cols)
            done.append(f"header field {i} = {cols[i]!r}")
        elif op == "drop_header" and lines:
            del lines[0]
            done.append("drop header")
        elif op == "duplicate_header" and lines:
            lines.insert(r, lines[0])
            done.append(f"header repeated at line {r + 1}")
        elif op in ("scale_time", "offset_time"):
            f = c.choice((1e-9, 1e-3, 1e3, 1e6, 1e9, -1.0) if op == "scale_time" else (1.7e9, 1e15, -1e9, 4e18))
            for i in range(1, len(lines)):
                cells = lines[i].split(",")
                try:
                    t = float(cells[0])
                except (ValueError, IndexError):
                    continue
                cells[0] = repr(t * f if op == "scale_time" else t + f)
                lines[i] = ",".join(cells)
            done.append(f"{op} {f:g}")
        elif op == "delimiter":
            lines[r] = lines[r].replace(",", c.choice((";", "\t", " ", ",,")))
            done.append(f"delimiter changed on line {r + 1}")
        elif op == "bom":
            lines[0:1] = ["\ufeff" + (lines[0] if lines else "")]
            done.append("byte-order mark")
        elif op == "crlf":
            lines = [ln + "\r" for ln in lines]
            done.append("CRLF")
        elif op == "nul":
            lines[r] = lines[r][: len(lines[r]) // 2] + "\x00" + lines[r][len(lines[r]) // 2:]
            done.append(f"NUL in line {r + 1}")
    return ("\n".join(lines) + "\n").encode("utf-8", errors="surrogatepass"), done


# ---- MCAP --------------------------------------------------------------------------------------------------

_MAGIC = 8
_FOOTER = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


def mcap_regions(data: bytes) -> dict[str, tuple[int, int]]:
    """Byte ranges of an MCAP file: the magic at either end, the footer, the summary, the data (chunks)."""
    n = len(data)
    foot = n - _MAGIC - _FOOTER
    (summary_start,) = struct.unpack_from("<Q", data, foot + 9)
    data_end = summary_start if 0 < summary_start < foot else foot
    regions = {"head_magic": (0, _MAGIC), "data": (_MAGIC, data_end), "footer": (foot, n - _MAGIC),
               "tail_magic": (n - _MAGIC, n)}
    if 0 < summary_start < foot:
        regions["summary"] = (summary_start, foot)
    return regions


_MCAP_OPS = ("truncate", "flip", "flip", "flip", "zero", "duplicate")


def mutate_mcap(data: bytes, c: Chooser, n_ops: int | None = None) -> tuple[bytes, list[str]]:
    """A real MCAP with 1-3 mutations: truncation, bit flips, zeroed or duplicated bytes in one of its
    regions (:func:`mcap_regions`: magic, footer, summary, the chunks)."""
    regions = mcap_regions(data)
    buf = bytearray(data)
    done: list[str] = []
    for _ in range(n_ops if n_ops is not None else c.integer(1, 3)):
        op = c.choice(_MCAP_OPS)
        if not buf:
            break
        if op == "truncate":
            k = c.integer(0, len(buf) - 1)
            del buf[k:]
            done.append(f"truncate at byte {k}")
            continue
        name = c.choice(sorted(regions))
        lo, hi = regions[name]
        hi = min(hi, len(buf))
        if hi <= lo:
            continue
        at = c.integer(lo, hi - 1)
        if op == "flip":
            bit = c.integer(0, 7)
            buf[at] ^= 1 << bit
            done.append(f"flip bit {bit} of byte {at} ({name})")
        elif op == "zero":
            k = c.integer(1, 256)
            buf[at:at + k] = bytes(len(buf[at:at + k]))
            done.append(f"zero {k} bytes at {at} ({name})")
        else:
            k = c.integer(1, 512)
            buf[at:at] = buf[at:at + k]
            done.append(f"duplicate {k} bytes at {at} ({name})")
    return bytes(buf), done


# ---- params files ------------------------------------------------------------------------------------------

#: Values every field of a params file is tried with: non-finite, huge, tiny, negative, zero, wrong type.
PARAM_VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e20, 1e-300, -1.0, -1e-9, 0.0, 0, 1, 2**63 - 1,
                -(2**63), "a", "", "inf", True, False, [], [1.0, 2.0], [math.nan, math.nan], ["a", "b"], [-1.0, 1.0],
                [1.0], [[1.0]], {"x": 1.0})


def leaf_paths(tables, prefix=()) -> list[tuple[str, ...]]:
    """Every key path of a params file's tables (``("identified", "model", "window_s")``)."""
    out = []
    for k, v in tables.items():
        if isinstance(v, dict):
            out += leaf_paths(v, prefix + (k,))
        else:
            out.append(prefix + (k,))
    return out


def mutate_params(tables: dict, c: Chooser, n_ops: int | None = None) -> tuple[dict | str, list[str]]:
    """A params file's tables with 1-3 mutations (a field set to a :data:`PARAM_VALUES`, a key or table removed,
    an unknown key added), or -- one time in eight -- its TOML text cut or corrupted (returned as text)."""
    import copy

    from toml_any import dumps

    t = copy.deepcopy(tables)
    done: list[str] = []
    for _ in range(n_ops if n_ops is not None else c.integer(1, 3)):
        paths = leaf_paths(t)
        op = c.choice(("set",) * 5 + ("delete", "unknown", "drop_table", "text"))
        if not paths:
            op = "unknown"
        if op == "text":
            text = dumps(t)
            k = c.integer(0, len(text))
            how = c.choice(("cut", "char"))
            text = text[:k] if how == "cut" else text[:k] + c.choice(("=", "[", '"', "\x00", "\n[x", "]")) + text[k:]
            return text, done + [f"TOML text {how} at {k}"]
        if op == "drop_table":
            name = c.choice(sorted(k for k, v in t.items() if isinstance(v, dict)) or ["identified"])
            t.pop(name, None)
            done.append(f"drop [{name}]")
            continue
        path = c.choice(paths)
        d = t
        for k in path[:-1]:
            d = d[k]
        if op == "set":
            v = c.choice(PARAM_VALUES)
            d[path[-1]] = v
            done.append(f"{'.'.join(path)} = {v!r}")
        elif op == "delete":
            d.pop(path[-1], None)
            done.append(f"delete {'.'.join(path)}")
        else:
            d[c.choice(("zzz", "delay_samples", "q_angle_deg2", "model", "kind"))] = c.choice(PARAM_VALUES)
            done.append(f"unknown key in {'.'.join(path[:-1]) or 'top'}")
    return t, done


# ---- one run -----------------------------------------------------------------------------------------------


class Hang(BaseException):
    """Raised by the alarm when a run exceeds its time budget (a BaseException: the CLI's own handlers pass it)."""


@dataclass
class Outcome:
    """What one CLI run did and every rule it broke (``problems`` empty: it kept the contract)."""

    args: list[str]
    exit_code: int | None
    stderr: str
    stdout: str
    seconds: float
    problems: list[str] = field(default_factory=list)

    @property
    def hang(self) -> bool:
        return any(p.startswith("hang") for p in self.problems)


def _digest(paths: Sequence[Path]) -> dict[str, str]:
    out = {}
    for p in paths:
        for f in ([p] if p.is_file() else sorted(x for x in p.rglob("*") if x.is_file()) if p.is_dir() else []):
            out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def _vm_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def run(args: Sequence, inputs: Sequence[Path], outputs: Sequence[Path] = (), budget_s: float = 60.0,
        memory_bytes: int = 3 << 30, workdir: Path | None = None) -> Outcome:
    """Run ``tiltlog ARGS`` in-process and check the contract.

    Parameters
    ----------
    args : sequence
        The command line (``["info", path]``).
    inputs : sequence of Path
        Files / directories that must be byte-for-byte the same afterwards.
    outputs : sequence of Path
        What the command may write: absent after a failure, complete after a success.
    budget_s : float
        Wall-clock seconds before the run counts as a hang.
    memory_bytes : int
        Address space the run may add (beyond what the process has); more is "out of memory".
    workdir : Path, optional
        Directory searched for left-over temporaries (default: the first output's parent).
    """
    args = [str(a) for a in args]
    before = _digest(inputs)
    os.environ.pop("TILTLOG_DEBUG", None)
    old_handler = signal.signal(signal.SIGALRM, _raise_hang)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _vm_bytes() + memory_bytes
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    t0 = time.perf_counter()
    problems: list[str] = []
    exit_code = None
    stderr = stdout = ""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            signal.setitimer(signal.ITIMER_REAL, budget_s)
            try:
                res = CliRunner().invoke(cli, args, catch_exceptions=True)
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        exit_code, stderr, stdout = res.exit_code, res.stderr, res.stdout
        if res.exception is not None and not isinstance(res.exception, SystemExit):
            problems.append(f"exception {type(res.exception).__name__}: {res.exception}")
        problems += [f"warning {w.category.__name__}: {w.message}" for w in caught]
    except Hang:
        problems.append(f"hang (> {budget_s:g} s)")
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, old_handler)
    seconds = time.perf_counter() - t0
    out = Outcome(args, exit_code, stderr, stdout, seconds, problems)
    if out.hang:
        return out
    if exit_code not in (0, 2):
        problems.append(f"exit {exit_code}: {stderr.strip().splitlines()[-1:] or ''}")
    text = stderr + stdout
    if "Traceback" in text:
        problems.append("traceback")
    if "Warning:" in stderr or "RuntimeWarning" in stderr:
        problems.append("a Python warning on stderr")
    if "out of memory" in stderr:
        problems.append("out of memory on a small input")
    errors = [ln for ln in stderr.splitlines() if ln.startswith("tiltlog: error:")]
    if exit_code == 2 and len(errors) != 1:
        problems.append(f"{len(errors)} error lines")
    stray = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("tiltlog:")]
    if stray:
        problems.append(f"stderr line without 'tiltlog:': {stray[0][:80]!r}")
    if any(len(ln) > 2000 for ln in stderr.splitlines()):
        problems.append("a stderr line longer than 2000 characters")
    after = _digest(inputs)
    if after != before:
        problems.append("input changed: " + ", ".join(sorted(k for k in set(before) | set(after)
                                                               if before.get(k) != after.get(k)))[:200])
    for o in outputs:
        if exit_code != 0 and o.exists() and str(o) not in before:
            problems.append(f"failed run left {o.name}")
    dirs = {workdir} if workdir is not None else {o.parent for o in outputs}
    for d in dirs:
        left = [p.name for p in d.rglob("*") if p.name.endswith(".tmp") or ".tiltlog-probe" in p.name]
        if left:
            problems.append(f"temporaries left: {left[:3]}")
    return out


def _raise_hang(signum, frame):
    raise Hang()
