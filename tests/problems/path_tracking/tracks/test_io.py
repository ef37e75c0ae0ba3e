from __future__ import annotations

import hashlib

import numpy as np
import pytest

from torchrl_warmstart.problems.path_tracking.tracks import (F1TENTH_TRACKS, TRACK_SHA256,
                                                             TrackFormatError, load_track,
                                                             save_track)

HEADER = "# x_m, y_m, w_tr_right_m, w_tr_left_m\n"


def _circle_rows(n=40):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return [f"{10 * np.cos(t)}, {10 * np.sin(t)}, 1.1, 1.1" for t in a]


def _write(tmp_path, rows, name="t_centerline.csv"):
    p = tmp_path / name
    p.write_text(HEADER + "\n".join(rows) + "\n")
    return p


def test_load_valid(tmp_path):
    t = load_track(_write(tmp_path, _circle_rows()))
    assert t.name == "t" and t.num_points == 40
    assert t.length == pytest.approx(2 * np.pi * 10, rel=0.01)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda r: r[:3] + ["1.0, 2.0, 1.1"] + r[4:], r"expected 4 comma-separated columns"),
        (lambda r: r[:3] + ["1.0, abc, 1.1, 1.1"] + r[4:], r"non-numeric"),
        (lambda r: r[:3] + ["nan, 2.0, 1.1, 1.1"] + r[4:], r"NaN or inf"),
        (lambda r: r[:3] + ["1.0, inf, 1.1, 1.1"] + r[4:], r"NaN or inf"),
        (lambda r: r[:3] + ["1.0, 2.0, -1.1, 1.1"] + r[4:], r"widths must be positive"),
        (lambda r: r[:5], r"only 5 waypoints"),
        (lambda r: r[:3] + [r[2]] + r[3:], r"coincide"),
    ],
)
def test_malformed_files_raise_clear_errors(tmp_path, mutate, match):
    p = _write(tmp_path, mutate(_circle_rows()))
    with pytest.raises(TrackFormatError, match=match) as ei:
        load_track(p)
    assert str(p) in str(ei.value)  # the message names the file


def test_missing_file(tmp_path):
    with pytest.raises(TrackFormatError, match="does not exist"):
        load_track(tmp_path / "nope.csv")


def test_explicitly_closed_loop_drops_duplicate(tmp_path):
    rows = _circle_rows()
    t = load_track(_write(tmp_path, rows + [rows[0]]))
    assert t.num_points == 40


def test_save_roundtrip(tmp_path):
    t = load_track(_write(tmp_path, _circle_rows()))
    p = save_track(t, tmp_path / "out" / "copy_centerline.csv")
    t2 = load_track(p)
    assert np.allclose(t.xy, t2.xy) and np.allclose(t.w_left, t2.w_left)


def test_real_tracks_match_pinned_checksums_and_load(f1tenth_dir):
    for name in F1TENTH_TRACKS:
        path = f1tenth_dir / f"{name}_centerline.csv"
        assert hashlib.sha256(path.read_bytes()).hexdigest() == TRACK_SHA256[name]
        t = load_track(path)
        assert 700 < t.num_points < 1200
        assert 0.3 < t.mean_spacing < 0.6
        assert 250 < t.length < 520


def test_binary_file_names_the_file(tmp_path):
    p = tmp_path / "bin_centerline.csv"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(TrackFormatError, match="not a text CSV") as err:
        load_track(p)
    assert str(p) in str(err.value)
    p.write_bytes(b"1.0, 2.0, 1.1, 1.1\n\x00\x00\x00\n")  # valid UTF-8, but binary
    with pytest.raises(TrackFormatError, match="binary file"):
        load_track(p)


@pytest.mark.parametrize("header", ["\ufeff" + HEADER, "\ufeffx_m,y_m,w_tr_right_m,w_tr_left_m\n"])
def test_utf8_bom_and_bare_header_are_accepted(tmp_path, header):
    p = tmp_path / "bom_centerline.csv"
    p.write_text(header + "\n".join(_circle_rows()) + "\n", encoding="utf-8")
    assert load_track(p).num_points == 40


def test_open_centerline_is_rejected_with_the_gap(tmp_path):
    # a 3/4 circle at ~0.4 m spacing: the loop closes with a ~15 m jump
    a = np.linspace(0, 1.5 * np.pi, 90)
    rows = [f"{10 * np.cos(t)}, {10 * np.sin(t)}, 1.1, 1.1" for t in a]
    p = _write(tmp_path, rows)
    with pytest.raises(TrackFormatError, match=r"gap between waypoints 89 and 0.*not a closed loop"
                       ) as err:
        load_track(p)
    assert str(p) in str(err.value)
    rows_missing = _circle_rows(200)[:50] + _circle_rows(200)[120:]
    with pytest.raises(TrackFormatError, match="rows are missing"):
        load_track(_write(tmp_path, rows_missing))


def test_self_intersecting_centerline_warns_with_the_file(tmp_path, caplog):
    # a figure eight: x = sin(2t), y = sin(t) crosses itself at the origin
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    rows = [f"{10 * np.sin(2 * s)}, {10 * np.sin(s)}, 1.1, 1.1" for s in t]
    p = _write(tmp_path, rows, name="eight_centerline.csv")
    with caplog.at_level("WARNING", logger="torchrl_warmstart"):
        load_track(p)
    assert any("crosses itself" in r.getMessage() and str(p) in r.getMessage()
               for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="torchrl_warmstart"):
        load_track(_write(tmp_path, _circle_rows()))
    assert not caplog.records
