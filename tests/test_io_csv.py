"""CSV reader: units, names, delimiters, comments, wrap-around, and every bad input."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from test_io_helpers import make_raw, sha256, theta_deg
from tiltlog.log import TimeSource
from tiltlog.errors import ChannelNotFound, LogFormatError, LogTooShort
from tiltlog.io import load_log, read_channels
from tiltlog.io.spec import parse_spec
from tiltlog.io.writers import write_channels


def dense_rows(n=1500, rate=500.0, seed=0):
    """Dense rows (t_s, tilt, gyro, encoder) at one rate."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    th = theta_deg(t)
    return t, np.round(np.repeat(th[::7], 7)[:n], 1), np.gradient(th, t) + rng.normal(0, 0.2, n), th


def write_text(path, header, cols, fmt="{!r}", sep=",", pre="", post=""):
    cols = [np.asarray(c).tolist() for c in cols]
    lines = [header] + [sep.join(fmt.format(v) for v in row) for row in zip(*cols)]
    path.write_text(pre + "\n".join(lines) + "\n" + post)
    return path


@pytest.fixture
def good(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    return write_text(tmp_path / "good.csv", "time_s,tilt_deg,gyro_dps,encoder_deg", [t, tilt, gyro, enc])


# ---------------------------------------------------------------- variants
@pytest.mark.parametrize("name,scale,unit", [("time_ms", 1e3, "ms"), ("t_us", 1e6, "us"), ("timestamp_ns", 1e9, "ns")])
def test_integer_time_columns_with_unit_suffix(tmp_path, name, scale, unit):
    t, tilt, gyro, enc = dense_rows()
    ti = np.round(t * scale).astype(np.int64)
    p = write_text(tmp_path / "a.csv", f"{name},tilt,gyro,enc", [ti, tilt, gyro, enc])
    log = load_log(p)
    assert log.sample_rate_hz == 500.0
    assert log.time_source == TimeSource("column", name, unit)
    assert str(log.time_source) == f"column {name!r} ({unit})"
    assert_allclose(log.gyro_dps, gyro, rtol=1e-15)
    assert log.warnings == ()


def test_time_unit_inferred_from_median_step_and_overridden(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    p = write_text(tmp_path / "a.csv", "t,tilt,gyro", [np.round(t * 1e3).astype(int), tilt, gyro])
    log = load_log(p)
    assert log.sample_rate_hz == 500.0
    assert log.time_source.inferred_step is not None and "inferred" in str(log.time_source)
    assert any("taken to be in ms" in w for w in log.warnings)
    with pytest.raises(LogTooShort, match="0.003 s"):  # --unit wins: 1500 samples 2 us apart
        load_log(p, parse_spec([], ["time=us"]))


def test_renamed_columns_via_map_and_sign_flip(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    p = write_text(tmp_path / "a.csv", "stamp,pitch,rate_y,ref", [t, tilt, -np.deg2rad(gyro), enc])
    with pytest.raises(ChannelNotFound, match="no time column.*'stamp', 'pitch', 'rate_y', 'ref'"):
        load_log(p)
    spec = parse_spec(["time=stamp", "tilt=pitch", "gyro=rate_y", "encoder=ref"], ["gyro=-rad/s"])
    log = load_log(p, spec)
    assert_allclose(log.gyro_dps, gyro, rtol=1e-12)
    assert log.channels["gyro"].unit == "-rad/s"
    assert log.channels["gyro"].source == "column 'rate_y'"
    assert_allclose(log.encoder_deg, enc, rtol=0)


def test_units_from_suffixes(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    p = write_text(tmp_path / "a.csv", "Time,TILT_rad,gyro_rad_s,enc_deg",
                   [t, np.deg2rad(tilt), np.deg2rad(gyro), enc])
    log = load_log(p)
    assert_allclose(log.tilt_deg, tilt, rtol=1e-12)
    assert_allclose(log.gyro_dps, gyro, rtol=1e-12)
    assert (log.channels["tilt"].unit, log.channels["gyro"].unit) == ("rad", "rad/s")


def test_microsecond_counter_wrap_is_unwrapped(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    us = (2**32 - 1_000_000 + np.round(t * 1e6).astype(np.int64)) % 2**32  # wraps after 1 s
    assert (np.diff(us) < 0).sum() == 1
    p = write_text(tmp_path / "a.csv", "t_us,tilt,gyro", [us, tilt, gyro])
    log = load_log(p)
    assert any("wrapped 1 time" in w and "unwrapped" in w for w in log.warnings)
    assert log.n_samples == t.size
    assert not log.gaps
    assert_allclose(log.gyro_dps, gyro, rtol=1e-15)


@pytest.mark.parametrize("sep", [";", "\t"])
def test_semicolon_and_tab_delimiters(tmp_path, good, sep):
    t, tilt, gyro, enc = dense_rows()
    p = write_text(tmp_path / "a.csv", sep.join(["time_s", "tilt_deg", "gyro_dps", "encoder_deg"]),
                   [t, tilt, gyro, enc], sep=sep)
    a, b = load_log(p), load_log(good)
    assert_allclose(a.gyro_dps, b.gyro_dps, rtol=0)
    assert_allclose(a.encoder_deg, b.encoder_deg, rtol=0)


def test_comment_lines_and_blank_lines(tmp_path, good):
    t, tilt, gyro, enc = dense_rows()
    lines = ["# recorded on the bench", "# gyro: MLX90609", "", "time_s,tilt_deg,gyro_dps,encoder_deg"]
    for i, row in enumerate(zip(t.tolist(), tilt.tolist(), gyro.tolist(), enc.tolist())):
        if i == 700:
            lines += ["# operator bumped the table", ""]
        lines.append(",".join(repr(v) for v in row))
    p = tmp_path / "c.csv"
    p.write_text("\n".join(lines) + "\n")
    a, b = load_log(p), load_log(good)
    assert a.n_samples == b.n_samples
    assert_allclose(a.gyro_dps, b.gyro_dps, rtol=0)


def test_sparse_multirate_csv_and_held_tilt(tmp_path):
    raw = make_raw(seed=1, dur_s=4.0)
    p = tmp_path / "s.csv"
    write_channels(p, raw, "csv")
    lines = p.read_text().splitlines()
    assert lines[0] == "time_s,tilt_deg,gyro_dps,encoder_deg,truth_deg"
    assert lines[2].startswith("0.001,,,")
    chans, _, warns = read_channels(p)
    assert warns == []
    for c in raw:
        assert_allclose(chans[c].t_s, raw[c].t_s, rtol=0)
        assert_allclose(chans[c].values, raw[c].values, rtol=0)


def test_dense_log_with_held_tilt_marks_only_new_samples(tmp_path):
    t, tilt, gyro, enc = dense_rows(n=2000)  # tilt held for 7 samples of a 500 Hz log
    p = write_text(tmp_path / "a.csv", "time_s,tilt_deg,gyro_dps", [t, tilt, gyro])
    log = load_log(p)
    info = log.channels["tilt"]
    assert info.held_fraction > 0.8
    assert info.update_rate_hz == pytest.approx(500 / 7, rel=0.02)
    assert log.tilt_new.sum() == pytest.approx(2000 / 7, abs=2)


# ---------------------------------------------------------------- bad input
def test_empty_file(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("")
    with pytest.raises(LogFormatError, match=r"e\.csv: empty file"):
        load_log(p)


def test_header_only(tmp_path):
    p = tmp_path / "h.csv"
    p.write_text("# comment\ntime_s,tilt_deg,gyro_dps\n")
    with pytest.raises(LogFormatError, match=r"h\.csv: header only.*line 2"):
        load_log(p)


def test_required_channel_missing_lists_columns(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    p = write_text(tmp_path / "m.csv", "time_s,tilt_deg,encoder_deg,temp_c", [t, tilt, enc, enc])
    with pytest.raises(ChannelNotFound, match=r"no gyro column; columns are 'time_s', 'tilt_deg', 'encoder_deg', 'temp_c'"):
        load_log(p)


def test_binary_file_is_not_a_csv(tmp_path):
    p = tmp_path / "b.csv"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes() + b"\x00")
    with pytest.raises(LogFormatError, match=r"b\.csv: binary data, not a CSV"):
        load_log(p)


def test_text_in_numeric_column_names_line_and_column(tmp_path, good):
    lines = good.read_text().splitlines()
    fields = lines[41].split(",")
    fields[2] = "ERR"
    lines[41] = ",".join(fields)
    p = tmp_path / "x.csv"
    p.write_text("# a comment first\n" + "\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"x\.csv: line 43, column 'gyro_dps': 'ERR' is not a number"):
        load_log(p)


def test_time_going_backwards_is_an_error_with_line(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    t2 = t.copy()
    t2[800:] -= 1.0  # clock reset
    p = write_text(tmp_path / "b.csv", "time_s,tilt_deg,gyro_dps", [t2, tilt, gyro])
    with pytest.raises(LogFormatError, match=r"time goes backwards in column 'time_s' at line 802"):
        load_log(p)


def test_isolated_backward_sample_is_dropped_with_warning(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    t2 = t.copy()
    t2[500] = t[498]  # one sample with a stale time
    p = write_text(tmp_path / "b.csv", "time_s,tilt_deg,gyro_dps", [t2, tilt, gyro])
    before = sha256(p)
    log = load_log(p)
    assert any("dropped 1 isolated sample" in w and "line 502" in w for w in log.warnings)
    assert log.channels["gyro"].n_samples == t.size - 1
    assert sha256(p) == before


def test_duplicate_timestamps_keep_the_first(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    rows = [t, tilt, gyro]
    dup = [np.insert(a, 300, a[299] if i == 0 else a[299] + 100) for i, a in enumerate(rows)]
    p = write_text(tmp_path / "d.csv", "time_s,tilt_deg,gyro_dps", dup)
    log = load_log(p)
    assert any("1 sample(s) with a duplicate timestamp" in w and "line 302" in w for w in log.warnings)
    assert_allclose(log.gyro_dps, gyro, rtol=0)  # the later duplicate (+100 deg/s) is gone


def test_truncated_last_line_is_dropped_with_warning(tmp_path, good):
    text = good.read_text()
    p = tmp_path / "t.csv"
    p.write_text(text + "3.0,1.5")  # a crash mid-line: 2 of 4 fields, no newline
    before = sha256(p)
    log = load_log(p)
    n_lines = text.count("\n")
    assert any(f"truncated last line dropped (line {n_lines + 1} has 2 of 4 fields)" in w for w in log.warnings)
    assert log.n_samples == load_log(good).n_samples
    assert sha256(p) == before


def test_truncated_last_field_is_dropped_with_warning(tmp_path, good):
    p = tmp_path / "t.csv"
    p.write_text(good.read_text() + "3.0,1.5,2.25,1e")
    log = load_log(p)
    assert any("truncated last line dropped" in w and "cut off" in w for w in log.warnings)


def test_nan_block_is_dropped_with_count(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    cells = [repr(v) for v in gyro.tolist()]
    cells[600:650] = ["nan"] * 50
    lines = ["time_s,tilt_deg,gyro_dps"] + [f"{a!r},{b!r},{c}" for a, b, c in zip(t.tolist(), tilt.tolist(), cells)]
    p = tmp_path / "n.csv"
    p.write_text("\n".join(lines) + "\n")
    log = load_log(p)
    assert any("'gyro_dps': 50 NaN / inf value(s) dropped, first at line 602" in w for w in log.warnings)
    assert log.channels["gyro"].n_samples == t.size - 50
    assert np.isfinite(log.gyro_dps).all()
    assert any(g.channel == "gyro" and g.duration_s == pytest.approx(0.102) for g in log.gaps)


def test_gap_is_reported(tmp_path):
    t, tilt, gyro, enc = dense_rows(n=2000)
    keep = (t < 1.0) | (t >= 1.5)
    p = write_text(tmp_path / "g.csv", "time_s,tilt_deg,gyro_dps,encoder_deg", [t[keep], tilt[keep], gyro[keep], enc[keep]])
    log = load_log(p)
    gyro_gaps = [g for g in log.gaps if g.channel == "gyro"]
    assert len(gyro_gaps) == 1 and gyro_gaps[0].duration_s == pytest.approx(0.502)
    assert gyro_gaps[0].start_s == pytest.approx(0.998)
    assert any(w.startswith("gyro: 1 gap(s)") for w in log.warnings)


def test_too_short(tmp_path):
    t, tilt, gyro, enc = dense_rows(n=600)  # 1.2 s
    p = write_text(tmp_path / "s.csv", "time_s,tilt_deg,gyro_dps", [t, tilt, gyro])
    with pytest.raises(LogTooShort, match="log too short: 600 samples, 1.2 s"):
        load_log(p)


def test_epoch_seconds_keep_the_exact_rate(tmp_path):
    t, tilt, gyro, enc = dense_rows()
    p = write_text(tmp_path / "e.csv", "time,tilt,gyro", [1.7e9 + t, tilt, gyro])  # steps quantised to 0.24 us
    log = load_log(p)
    assert log.sample_rate_hz == 500.0
    assert log.n_samples == t.size
