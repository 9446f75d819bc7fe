"""CSV files as real tools save them: byte-order mark, CRLF, a unit row, decimal commas, Excel."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from tiltlog.errors import LogFormatError, UnitError
from tiltlog.io import load_log
from tiltlog.io.csv import read_csv_channels
from tiltlog.io.spec import parse_spec


def rows(n=1500, rate=500.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    th = 20 * np.sin(2 * np.pi * 0.4 * t)
    return t, np.round(np.repeat(th[::7], 7)[:n], 1), np.round(np.gradient(th, t) + rng.normal(0, 0.2, n), 4), th


def text(header, cols, sep=",", decimal=".", unit_row=None, newline="\n"):
    lines = [header] + ([unit_row] if unit_row else [])
    for r in zip(*cols):
        lines.append(sep.join(repr(float(v)).replace(".", decimal) for v in r))
    return newline.join(lines) + newline


@pytest.fixture
def plain(tmp_path):
    t, tilt, gyro, enc = rows()
    p = tmp_path / "plain.csv"
    p.write_text(text("time_s,tilt_deg,gyro_dps,encoder_deg", [t, tilt, gyro, enc]))
    return load_log(p), (t, tilt, gyro, enc)


def same(a, b):
    assert a.n_samples == b.n_samples and a.sample_rate_hz == b.sample_rate_hz
    for name in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg"):
        assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12, err_msg=name)
    assert (a.tilt_new == b.tilt_new).all()


def test_byte_order_mark_and_crlf(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbf" + text("time_s,tilt_deg,gyro_dps,encoder_deg", [t, tilt, gyro, enc],
                                         newline="\r\n").encode())
    log = load_log(p)
    same(log, plain[0])
    assert log.channels["gyro"].source == "column 'gyro_dps'"  # no '\ufeff' in a name
    assert log.warnings == ()


def test_crlf_error_names_the_right_line(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    body = text("time_s,tilt,gyro", [t, tilt, gyro], newline="\r\n").split("\r\n")
    body[40] = "0.078,oops,1.0"
    p = tmp_path / "bad.csv"
    p.write_bytes("\r\n".join(body).encode())
    with pytest.raises(LogFormatError, match="line 41, column 'tilt': 'oops'"):
        load_log(p)


def test_unit_row_under_the_header_gives_the_units(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "units.csv"
    p.write_text(text("time,tilt,gyro,encoder", [t, np.deg2rad(tilt), np.deg2rad(gyro), enc],
                      unit_row="s,rad,rad/s,[deg]"))
    log = load_log(p)
    assert log.channels["gyro"].unit == "rad/s" and log.channels["tilt"].unit == "rad"
    assert_allclose(log.gyro_dps, plain[0].gyro_dps, rtol=1e-12)
    assert_allclose(log.tilt_deg, plain[0].tilt_deg, rtol=1e-12)
    assert log.time_source.unit == "s" and log.time_source.inferred_step is None  # the unit row named it
    # --unit still wins; a name suffix that contradicts the unit row is an error
    log2 = load_log(p, parse_spec([], ["gyro=deg/s"]))
    assert_allclose(log2.gyro_dps, np.deg2rad(gyro), rtol=1e-12)
    q = tmp_path / "clash.csv"
    q.write_text(text("time,tilt,gyro_dps", [t, tilt, gyro], unit_row="s,deg,rad/s"))
    with pytest.raises(UnitError, match="'gyro_dps'.*name says 'deg/s' but the unit row says 'rad/s'"):
        load_log(q)
    r = tmp_path / "wrongkind.csv"
    r.write_text(text("time,tilt,gyro", [t, tilt, gyro], unit_row="s,deg/s,deg"))
    with pytest.raises(UnitError, match="unit row says 'deg/s' for column 'tilt'"):
        load_log(r)


def test_unit_row_with_degree_signs_and_ms(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "deg.csv"
    p.write_text(text("t;tilt;gyro;encoder", [np.round(t * 1e3), tilt, gyro, enc], sep=";",
                      unit_row="[ms];[°];[°/s];[°]"), encoding="utf-8")
    log = load_log(p)
    same(log, plain[0])
    assert log.time_source.unit == "ms" and not any("taken to be" in w for w in log.warnings)


def test_decimal_commas_detected_with_semicolons(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "eu.csv"
    p.write_text(text("time_s;tilt_deg;gyro_dps;encoder_deg", [t, tilt, gyro, enc], sep=";", decimal=","))
    same(load_log(p), plain[0])


def test_decimal_option_with_tabs_and_its_errors(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "eu.tsv"
    p.write_text(text("time_s\ttilt_deg\tgyro_dps\tencoder_deg", [t, tilt, gyro, enc], sep="\t", decimal=","))
    same(load_log(p, parse_spec(decimal=",")), plain[0])
    with pytest.raises(UnitError, match="decimal mark"):
        parse_spec(decimal=";")
    q = tmp_path / "comma.csv"
    q.write_text(text("time_s,tilt_deg,gyro_dps", [t, tilt, gyro]))
    with pytest.raises(LogFormatError, match="decimal commas need another delimiter"):
        load_log(q, parse_spec(decimal=","))


def test_excel_european_csv_cp1252_sep_line(tmp_path, plain):
    """Excel's plain 'CSV' in a German locale: Windows-1252, CRLF, ';', decimal commas, a 'sep=' line."""
    t, tilt, gyro, enc = plain[1]
    body = "sep=;\r\n" + text("Zeit [s];tilt [°];gyro [°/s];encoder [°]", [t, tilt, gyro, enc], sep=";",
                              decimal=",", newline="\r\n")
    p = tmp_path / "excel_de.csv"
    p.write_bytes(body.encode("cp1252"))
    log = load_log(p, parse_spec(["time=Zeit [s]"]))
    same(log, plain[0])
    assert any("Windows-1252" in w for w in log.warnings)


def test_utf16_is_refused_with_the_fix(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "unicode.txt"
    p.write_bytes(text("time_s\ttilt\tgyro", [t, tilt, gyro], sep="\t").encode("utf-16"))
    with pytest.raises(LogFormatError, match="UTF-16.*CSV UTF-8"):
        load_log(p)


def _wide(n_extra, rows_cols, first=False, short=False):
    """A header of ``n_extra`` unused columns and the channels (first or last); full or short rows."""
    extra = [f"unused_{i}" for i in range(n_extra)]
    names = ["time_s", "tilt_deg", "gyro_dps", "encoder_deg"]
    header = ",".join(names + extra if first else extra + names)
    lines = [header]
    for r in zip(*rows_cols):
        cells = [repr(float(v)) for v in r]
        if short:
            lines.append(",".join(cells))
        else:
            lines.append(",".join(cells + ["0"] * n_extra if first else ["0"] * n_extra + cells))
    return "\n".join(lines) + "\n"


def test_a_header_wider_than_the_first_block_is_read_whole(tmp_path, plain):
    # 20,000 columns are ~250 KiB of header: the channels at its end lie past the first 64 KiB
    t, tilt, gyro, enc = (c[:120] for c in plain[1])
    p = tmp_path / "wide.csv"
    p.write_text(_wide(20_000, [t, tilt, gyro, enc]))
    assert p.stat().st_size > 20 * (1 << 16)
    q = tmp_path / "narrow.csv"
    q.write_text(text("time_s,tilt_deg,gyro_dps,encoder_deg", [t, tilt, gyro, enc]))
    (wide, src_w, warn_w), (narrow, src_n, warn_n) = read_csv_channels(p), read_csv_channels(q)
    assert src_w == src_n and warn_w == warn_n == [] and wide.keys() == narrow.keys() == {"tilt", "gyro", "encoder"}
    for name, ch in narrow.items():
        assert_array_equal(wide[name].t_s, ch.t_s)
        assert_array_equal(wide[name].values, ch.values)
        assert wide[name].t0_ns == ch.t0_ns


def test_a_wide_header_over_short_rows_reads_the_channels(tmp_path, plain):
    # the rows have only the four channels' fields: the parser pads them to the rows' width, not the header's
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "wide.csv"
    p.write_text(_wide(50_000, [t, tilt, gyro, enc], first=True, short=True))
    q = tmp_path / "narrow.csv"
    q.write_text(text("time_s,tilt_deg,gyro_dps,encoder_deg", [t, tilt, gyro, enc]))
    (wide, _, warn), (narrow, _, _) = read_csv_channels(p), read_csv_channels(q)
    # every row is shorter than the header, so the last one reads as cut off (as it always did)
    assert len(warn) == 1 and "truncated last line dropped (line 1501 has 4 of 50004 fields)" in warn[0]
    for name, ch in narrow.items():
        assert_array_equal(wide[name].t_s, ch.t_s[:-1])
        assert_array_equal(wide[name].values, ch.values[:-1])


def test_a_first_row_wider_than_the_header_is_refused(tmp_path, plain):
    t, tilt, gyro, enc = plain[1]
    p = tmp_path / "wider.csv"
    p.write_text(text("time_s,tilt_deg,gyro_dps", [t, tilt, gyro, enc]))
    with pytest.raises(LogFormatError, match="has 3 fields but the first data row has 4"):
        load_log(p)


def test_a_wide_header_error_lists_a_few_columns(tmp_path, plain):
    t, tilt, gyro, enc = (c[:60] for c in plain[1])
    p = tmp_path / "wide.csv"
    p.write_text(_wide(30_000, [t, tilt, gyro, enc]).replace("gyro_dps", "g"))
    from tiltlog.errors import ChannelNotFound

    with pytest.raises(ChannelNotFound, match=r"'unused_19', \.\.\. \(30004 columns\)") as err:
        load_log(p)
    assert len(str(err.value)) < 1000
