"""Property tests of the CSV reader (hypothesis): however a log is written, the same Log comes out.

Arbitrary clock origin (0 .. 2e9 s) and time unit (s, ms, us, ns), delimiter, decimal mark,
byte-order mark, line ends, a unit row, comment lines and angle units: the Log must equal the one
read from the plain file (1e-9 relative; radians are converted, so not bit for bit).
"""

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tiltlog.io import load_log

N, RATE = 1200, 400.0
_PER = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}


def _data():
    rng = np.random.default_rng(21)
    t_ns = np.arange(N, dtype=np.int64) * 2_500_000 + rng.integers(-200, 201, N) * 1000  # whole us, jittered
    t = t_ns / 1e9
    th = 15 * np.sin(2 * np.pi * 0.7 * t)
    tilt = np.round(np.repeat(th[::6], 6)[:N] + 0.0, 1)
    gyro = np.round(np.gradient(th, t) + rng.normal(0, 0.3, N), 4)
    return t_ns, tilt, gyro, np.round(th, 3)


T_NS, TILT, GYRO, ENC = _data()


def _time_text(ns: int, unit: str) -> str:
    per = _PER[unit]
    sign = "-" if ns < 0 else ""
    q, r = divmod(abs(ns), per)
    digits = {"s": 6, "ms": 3, "us": 0, "ns": 0}[unit]  # stamps are whole microseconds: exact in every unit
    frac = f"{r:0{len(str(per)) - 1}d}"[:digits] if digits else ""
    return f"{sign}{q}.{frac}" if frac else f"{sign}{q}"


def _write(path: Path, *, offset_ns=0, unit="s", sep=",", decimal=".", bom=False, crlf=False, unit_row=False,
           rad=False, comments=False) -> Path:
    name = f"time_{unit}" if not unit_row else "time"
    head = sep.join([name, "tilt", "gyro", "encoder"]) if unit_row else sep.join(
        [name, "tilt_rad" if rad else "tilt_deg", "gyro_rad_s" if rad else "gyro_dps", "encoder_deg"])
    lines = ["# written by a property test"] if comments else []
    lines.append(head)
    if unit_row:
        lines.append(sep.join([unit, "rad" if rad else "deg", "rad/s" if rad else "deg/s", "deg"]))
    tilt, gyro = (np.deg2rad(TILT), np.deg2rad(GYRO)) if rad else (TILT, GYRO)
    for i, (ns, a, g, e) in enumerate(zip(T_NS.tolist(), tilt.tolist(), gyro.tolist(), ENC.tolist())):
        cells = [_time_text(ns + offset_ns, unit)] + [repr(float(v)) for v in (a, g, e)]
        lines.append(sep.join(c.replace(".", decimal) for c in cells))
        if comments and i == N // 2:
            lines.append("# a note in the middle")
    text = ("\r\n" if crlf else "\n").join(lines) + ("\r\n" if crlf else "\n")
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


with tempfile.TemporaryDirectory() as _d:
    REFERENCE = load_log(_write(Path(_d) / "plain.csv"))


layouts = st.fixed_dictionaries({
    "offset_ns": st.one_of(st.just(0), st.integers(0, 2 * 10**18).map(lambda x: x - x % 1000)),
    "unit": st.sampled_from(["s", "ms", "us", "ns"]),
    "sep": st.sampled_from([",", ";", "\t"]),
    "comma": st.booleans(),
    "bom": st.booleans(),
    "crlf": st.booleans(),
    "unit_row": st.booleans(),
    "rad": st.booleans(),
    "comments": st.booleans(),
})


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(layouts)
def test_any_layout_and_origin_reads_as_the_plain_file(lay):
    comma = lay.pop("comma") and lay["sep"] != ","
    with tempfile.TemporaryDirectory() as d:
        log = load_log(_write(Path(d) / "x.csv", decimal="," if comma else ".", **lay))
    ref = REFERENCE
    assert log.n_samples == ref.n_samples and log.sample_rate_hz == ref.sample_rate_hz
    np.testing.assert_array_equal(log.t_s, ref.t_s)
    np.testing.assert_array_equal(log.tilt_new, ref.tilt_new)
    for name in ("tilt_deg", "gyro_dps", "encoder_deg"):
        np.testing.assert_allclose(getattr(log, name), getattr(ref, name), rtol=1e-9, atol=1e-9, err_msg=name)
    assert [i.held_fraction for i in log.channels.values()] == [i.held_fraction for i in ref.channels.values()]
    assert not any("taken to be" in w for w in log.warnings) or not lay["unit_row"]
