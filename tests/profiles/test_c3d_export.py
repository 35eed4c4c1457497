"""pois.c3d from a session's signals.csv: millimetres, missing where the wrist was not seen, torn rows skipped,
never a half-written file."""
import ezc3d
import numpy as np
import pytest

from durable import temp_files_of
from profiles import c3d_export
from profiles.c3d_export import POIS, read_pois, write_points_c3d, write_pois_c3d
from profiles.tables import SeriesWriter

SIGNALS = [("gait.speed_kmh", "km/h"), ("hand.left.pos_m", "m"), ("hand.right.pos_m", "m")]
WIDTHS = {"hand.left.pos_m": 3, "hand.right.pos_m": 3}


def write_signals(folder, rows):
    series = SeriesWriter(folder / "signals.csv", SIGNALS, widths=WIDTHS)
    for time_s, left, right in rows:
        series.write(time_s, {"gait.speed_kmh": 3.0, "hand.left.pos_m": left, "hand.right.pos_m": right})
    series.close()


def test_short_gaps_are_bridged_and_long_ones_stay_missing(tmp_path):
    times = np.arange(0, 3, 1 / 60)
    positions = np.zeros((len(times), 1, 3))
    positions[:, 0, 2] = 1.0 + times                     # rising 1 m/s, so an interpolated value is checkable
    short = (times > 0.5) & (times < 0.6)                # 0.1 s lost: bridged
    long = (times > 1.0) & (times < 2.0)                 # a second lost: missing
    positions[short | long] = np.nan
    path = tmp_path / "pois.c3d"
    frames = write_points_c3d(path, ["LWRI"], times, positions)
    z_mm = ezc3d.c3d(str(path))["data"]["points"][2, 0]
    assert frames == len(z_mm) == len(times)
    assert np.allclose(z_mm[short], (1.0 + times[short]) * 1000, atol=0.01)
    assert np.isnan(z_mm[long]).all() and np.isfinite(z_mm[~long]).all()


def test_the_table_is_read_by_its_headers_and_a_torn_last_row_is_skipped(tmp_path):
    write_signals(tmp_path, [(t, (0.1, 0.2, 1.0 + t), None) for t in np.arange(0, 1, 1 / 60)])
    with open(tmp_path / "signals.csv", "a") as handle:
        handle.write("1.0,3.0,0.1,0.2")                 # the kill came in the middle of a row
    times, positions = read_pois(tmp_path / "signals.csv")
    assert len(times) == 60 and positions.shape == (60, len(POIS), 3)
    assert np.allclose(positions[:, 0, 2], 1.0 + times, atol=1e-4) and np.isnan(positions[:, 1]).all()
    assert write_pois_c3d(tmp_path) == 60
    c3d = ezc3d.c3d(str(tmp_path / "pois.c3d"))
    assert c3d["parameters"]["POINT"]["LABELS"]["value"] == ["LWRI", "RWRI"]
    assert np.isnan(c3d["data"]["points"][:3, 1]).all()                  # the right wrist was never seen


def test_a_table_without_the_wrists_is_refused_by_name(tmp_path):
    series = SeriesWriter(tmp_path / "signals.csv", [("gait.speed_kmh", "km/h")])
    series.write(0.0, {"gait.speed_kmh": 3.0})
    series.close()
    with pytest.raises(ValueError, match=r"signals.csv.*hand.left.pos_m.x"):
        write_pois_c3d(tmp_path)
    (tmp_path / "signals.csv").write_text("")
    with pytest.raises(ValueError, match="not a signals table"):
        write_pois_c3d(tmp_path)
    assert not (tmp_path / "pois.c3d").exists()


def test_a_failed_write_leaves_the_old_c3d_whole_and_no_temporary_file(tmp_path, monkeypatch):
    write_signals(tmp_path, [(t, (0.1, 0.2, 1.0), (0.3, 0.2, 1.1)) for t in np.arange(0, 1, 1 / 60)])
    write_pois_c3d(tmp_path)
    before = (tmp_path / "pois.c3d").read_bytes()

    def crash(path, *_):
        with open(path, "wb") as handle:                 # half a file, then the disk is full
            handle.write(before[: len(before) // 2])
        raise OSError("No space left on device")

    monkeypatch.setattr(c3d_export, "write_c3d", crash)
    with pytest.raises(OSError, match="No space"):
        write_pois_c3d(tmp_path)
    assert (tmp_path / "pois.c3d").read_bytes() == before
    assert temp_files_of(tmp_path / "pois.c3d") == []
