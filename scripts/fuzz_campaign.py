#!/usr/bin/env python3
"""A fault campaign against tiltlog's CLI (issue 27): many more cases than the tests' fuzzing, counted.

Mutated CSV logs, corrupted real MCAPs (ROS 2 CDR / zstd from ``sample_logs``, JSON from ``tiltlog simulate``),
mutated params files and out-of-range option values, through ``info``, ``identify``, ``fuse`` and ``report``
(params also through ``check``'s neighbours: ``export``), each checked as ``tests/fuzz_harness.run`` does: exit
0 or 2, one error line, no Python / numpy warning, inputs unchanged, no output left half-written, no hang within
the budget, no "out of memory" on these small inputs. Seeded (``random.Random(seed)``): the same cases on every
run. Prints one row per input kind and command and the first failures with what was done to the input.

Usage (from the repository, as the tests run)::

    PYTHONPATH=$PWD python scripts/fuzz_campaign.py --seed 27 --csv 300 --mcap 200 --params 300 --options 1

Exit status 1 when any case broke the contract.
"""

from __future__ import annotations

import argparse
import collections
import random
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

import click  # noqa: E402
from fuzz_harness import RandomChooser, mutate_csv, mutate_mcap, mutate_params, run  # noqa: E402
from params_good import GOOD  # noqa: E402
from toml_any import dumps  # noqa: E402

from tiltlog.cli import cli  # noqa: E402
from tiltlog.cli_options import Number  # noqa: E402

#: Option values a person or a script gets wrong.
BAD_VALUES = ("nan", "inf", "-inf", "0", "-1", "1e-300", "1e300", "1e309", "abc", "", "0x10", "1,5", "--", "-0")


def _mix(text: str) -> list[str]:
    out = []
    for part in text.split(","):
        name, _, w = part.partition("=")
        out += [name] * int(w or 1)
    return out


def _command(kind: str, log: Path, work: Path, params: Path | None):
    extra = ["--params", params] if params is not None else []
    if kind == "info":
        return ["info", log], []
    if kind == "identify":
        return ["identify", log, "-o", work / "p.toml", "--json"], [work / "p.toml"]
    if kind == "fuse":
        return (["fuse", log, "--method", "model" if params is not None else "cf", "-o", work / "e.csv", *extra],
                [work / "e.csv"])
    if kind == "export":
        return ["export", "--params", params, "--method", "model", "-o", work / "c"], [work / "c"]
    return ["report", log, "-o", work / "rep", "--methods", "cf,model", *extra], [work / "rep"]


def option_cases(log: Path, params: Path, work: Path) -> list[tuple[str, list, list[Path]]]:
    """Every numeric option of every command with every value of :data:`BAD_VALUES` (the rest of the command
    line valid), and the outputs each may write."""
    out = []
    base_args = {"info": ([log], []), "identify": ([log], []), "fuse": ([log, "--method", "model"], []),
                 "report": ([log, "-o", work / "rep", "--methods", "cf"], [work / "rep"]),
                 "tune": ([log, "--methods", "cf", "-o", work / "t.toml"], [work / "t.toml"]),
                 "check": ([log, "--expected", work / "e.json", "--update"], [work / "e.json"]),
                 "export": (["--params", params, "--method", "cf", "-o", work / "c"], [work / "c"]),
                 "simulate": (["swing", "--duration-s", "12", "-o", work / "s.csv"], [work / "s.csv"])}
    for name, cmd in sorted(cli.commands.items()):
        if name not in base_args:
            continue
        for p in cmd.params:
            if not isinstance(p, click.Option) or p.is_flag:
                continue
            numeric = isinstance(p.type, (Number, click.types.FloatParamType, click.types.IntParamType))
            if not numeric and p.name not in ("delay", "methods"):
                continue
            for v in BAD_VALUES:
                a, outs = base_args[name]
                out.append((name, [name, *a, p.opts[-1], v], outs))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--seed", type=int, default=27)
    ap.add_argument("--csv", type=int, default=300, help="mutated CSV logs")
    ap.add_argument("--mcap", type=int, default=200, help="corrupted MCAPs")
    ap.add_argument("--params", type=int, default=300, help="mutated params files")
    ap.add_argument("--options", type=int, default=1, help="1: every numeric option x every bad value; 0: none")
    ap.add_argument("--mix", default="info=6,identify=2,fuse=1,report=1",
                    help="commands for logs, with weights")
    ap.add_argument("--params-mix", default="fuse=8,report=1,export=1", help="commands for params files")
    ap.add_argument("--budget", type=float, default=180.0, help="seconds before a run counts as a hang")
    ap.add_argument("--show", type=int, default=12, help="failures to print")
    args = ap.parse_args(argv)

    rng = random.Random(args.seed)
    chooser = RandomChooser(rng)
    tmp = Path(tempfile.mkdtemp(prefix="tiltlog-fuzz-"))
    t_start = time.perf_counter()
    rows: dict = collections.defaultdict(collections.Counter)
    failures: list[tuple[str, list[str], object]] = []
    try:
        for name in ("run.csv", "run.mcap"):
            out = run(["simulate", "swing", "--duration-s", "35", "--seed", "11", "-o", tmp / name], inputs=[])
            assert out.exit_code == 0, out.stderr
        csv_text = (tmp / "run.csv").read_text()
        mcaps = {"json": (tmp / "run.mcap").read_bytes(), "ros2": (ROOT / "sample_logs" / "swing.mcap").read_bytes()}

        def one(kind: str, command: str, args_, inputs, outputs, what, work):
            out = run(args_, inputs=inputs, outputs=outputs, budget_s=args.budget, workdir=work)
            r = rows[(kind, command)]
            r["cases"] += 1
            r[f"exit {out.exit_code}"] += 1
            for p in out.problems:
                key = ("hang" if p.startswith("hang") else "input changed" if p.startswith("input changed")
                       else "exit 3" if p.startswith("exit 3") else "warning" if "warning" in p
                       else "left output" if p.startswith(("failed run left", "temporaries")) else "other")
                r[key] += 1
            if out.problems:
                failures.append((f"{kind}/{command}", what, out))
            shutil.rmtree(work, ignore_errors=True)

        mix = _mix(args.mix)
        for i in range(args.csv):
            work = tmp / f"csv{i}"
            work.mkdir()
            blob, what = mutate_csv(csv_text, chooser)
            log = work / "log.csv"
            log.write_bytes(blob)
            command = chooser.choice(mix)
            a, outs = _command(command, log, work, None)
            one("csv", command, a, [log], outs, what, work)
        for i in range(args.mcap):
            work = tmp / f"mcap{i}"
            work.mkdir()
            which = chooser.choice(sorted(mcaps))
            blob, what = mutate_mcap(mcaps[which], chooser)
            log = work / "log.mcap"
            log.write_bytes(blob)
            command = chooser.choice(mix)
            a, outs = _command(command, log, work, None)
            one(f"mcap-{which}", command, a, [log], outs, what, work)
        pmix = _mix(args.params_mix)
        for i in range(args.params):
            work = tmp / f"params{i}"
            work.mkdir()
            mutated, what = mutate_params(GOOD, chooser)
            log = work / "log.csv"
            log.write_text(csv_text)
            p = work / "p.toml"
            p.write_text(mutated if isinstance(mutated, str) else dumps(mutated))
            command = chooser.choice(pmix)
            a, outs = _command(command, log, work, p)
            one("params", command, a, [log, p], outs, what, work)
        if args.options:
            log = tmp / "run.csv"
            good = tmp / "good.toml"
            good.write_text(dumps(GOOD))
            work = tmp / "opt"
            for command, a, outs in option_cases(log, good, work):
                work.mkdir(exist_ok=True)
                one("option", command, a, [log, good], outs, [" ".join(map(str, a[-2:]))], work)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    cols = ["cases", "exit 0", "exit 2", "exit 3", "hang", "input changed", "left output", "warning", "other"]
    print(f"tiltlog fuzz campaign, seed {args.seed}, {time.perf_counter() - t_start:.0f} s\n")
    print("| input | command | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    total: collections.Counter = collections.Counter()
    for (kind, command), r in sorted(rows.items()):
        total.update(r)
        print(f"| {kind} | {command} | " + " | ".join(str(r.get(c, 0)) for c in cols) + " |")
    print("| **all** | | " + " | ".join(f"**{total.get(c, 0)}**" for c in cols) + " |")
    for where, what, out in failures[: args.show]:
        print(f"\n{where}: {'; '.join(what)}\n  {' '.join(out.args)[:200]}\n  problems: {out.problems}\n"
              f"  stderr: {out.stderr.strip()[-300:]}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
