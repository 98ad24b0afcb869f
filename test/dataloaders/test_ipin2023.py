"""IPIN 2023 Track 3 loader: small logs written here (exact counts, format errors) and the
real trials."""

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from events_testutil import split_events
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wifi_loop_closure.dataloaders.base import LoaderError, LoaderStats
from wifi_loop_closure.dataloaders.ipin2023 import (
    Ipin2023Loader,
    is_ipin2023,
    read_repetition,
    to_local_metres,
    trials,
)
from wifi_loop_closure.dataloaders.synthetic_odometry import NO_DRIFT, DriftModel

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
IPIN = SHARED / "datasets" / "ipin2023_track3"
EXACT = NO_DRIFT
LAT0, LON0 = 49.4609, 11.1105
M_PER_DEG_LAT = math.radians(1.0) * 6371008.8


def posi(t, n, north_m=0.0, east_m=0.0, floor=0):
    lat = LAT0 + north_m / M_PER_DEG_LAT
    lon = LON0 + east_m / (M_PER_DEG_LAT * math.cos(math.radians(LAT0)))
    return f"POSI;{t};{n};{lat:.12f};{lon:.12f};{floor};100"


def wifi(t, bssid, rssi, sensor_t=None, ssid="SSID2023_0001", freq=2437):
    return f"WIFI;{t};{1000.0 + t if sensor_t is None else sensor_t};{ssid};{bssid};{freq};{rssi}"


def write_log(folder: Path, trial: int, rep: int, lines: list[str], gz: bool = True) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    name = f"IPIN2023_T3_TrainingTrial{trial:02d}_repetition{rep:02d}.txt"
    body = "% header\n% WIFI data: 'WIFI;AppTimestamp(s);...'\n" + "\n".join(lines) + "\n"
    path = folder / (name + (".gz" if gz else ""))
    if gz:
        with gzip.open(path, "wt", encoding="utf-8") as fh:
            fh.write(body)
    else:
        path.write_text(body)
    return path


def out_and_back(t0=10.0):
    """Landmarks: 0 -> 20 m east in 20 s, a 5 s stop, back in 20 s."""
    return [posi(t0, 1), posi(t0 + 20, 2, east_m=20), posi(t0 + 25, 3, east_m=20), posi(t0 + 45, 4)]


@pytest.fixture
def tiny(tmp_path):
    logs = tmp_path / "logs"
    write_log(
        logs,
        2,
        1,
        [
            wifi(1.0, "20:23:00:00:00:01", -50),  # before the first landmark: dropped
            *out_and_back(),
            wifi(12.0, "20:23:00:00:00:01", -50, sensor_t=500.0),
            wifi(12.0, "20:23:00:00:00:02", -60, sensor_t=497.0),  # 3 s older than the newest
            wifi(12.0, "20:23:00:00:00:02", -70, sensor_t=499.0),  # duplicate, weaker: dropped
            "WIFI;14.0;1014.0;SSID;20:23:00:00:00:03;2437;-5x",  # bad RSSI
            "WIFI;14.0;1014.0;SSID",  # short
            "POSI;15.0;9;not;a;number",  # bad landmark
            "ACCE;15.0;1015.0;0.1;0.2;9.8;3",  # other sensor: ignored
            "GARBAGE",
            wifi(30.0, "20:23:00:00:00:01", -55),
            wifi(60.0, "20:23:00:00:00:01", -55),  # after the last landmark: dropped
        ],
    )
    write_log(logs, 2, 2, [*out_and_back(5.0), wifi(20.0, "20:23:00:00:00:09", -40)])
    write_log(logs, 2, 3, [*out_and_back(5.0), wifi(20.0, "20:23:00:00:00:09", -40)], gz=False)
    write_log(logs, 7, 1, [*out_and_back(), wifi(20.0, "20:23:00:00:00:09", -40)])
    return tmp_path


def test_detected_from_folder(tiny, tmp_path):
    assert is_ipin2023(tiny) and is_ipin2023(tiny / "logs")
    (tmp_path / "other").mkdir()
    assert not is_ipin2023(tmp_path / "other")
    assert trials(tiny) == [2, 7]


def test_counts_and_format_errors(tiny):
    loader = Ipin2023Loader(tiny, 2, [1], drift=EXACT)
    sk = loader.stats.skipped
    assert sk["malformed_line"] == 4  # bad RSSI, short WIFI, bad POSI, garbage
    assert sk["other_line_type"] == 1
    assert sk["scan_outside_landmarks"] == 2
    assert sk["duplicate_bssid_in_scan"] == 1
    _, _, _, fps = split_events(loader)
    assert [len(f.readings) for f in fps] == [2, 1]
    first = {r.bssid: r for r in fps[0].readings}
    assert first["20:23:00:00:00:02"].rssi_dbm == -60  # the stronger duplicate
    assert first["20:23:00:00:00:02"].age_s == pytest.approx(3.0)
    assert first["20:23:00:00:00:01"].age_s == 0.0
    assert fps[0].source == "IPIN2023_T3_TrainingTrial02_repetition01"


def test_ground_truth_interpolated_and_heading_held_through_stop(tiny):
    loader = Ipin2023Loader(tiny, 2, [1], drift=EXACT)
    ev, odo, gt, _ = split_events(loader)
    assert all(a.stamp <= b.stamp for a, b in zip(ev, ev[1:]))
    assert gt[0, 0] == pytest.approx(10.0) and gt[-1, 0] == pytest.approx(55.0)
    at = lambda t: gt[np.argmin(np.abs(gt[:, 0] - t))]  # noqa: E731
    assert at(20.0)[1] == pytest.approx(10.0, abs=1e-3) and abs(at(20.0)[2]) < 1e-3
    assert at(32.0)[1] == pytest.approx(20.0, abs=1e-3)
    assert at(32.0)[3] == pytest.approx(0.0, abs=1e-9)  # stopped: heading held (east)
    assert abs(at(40.0)[3]) == pytest.approx(math.pi, abs=1e-9)  # walking back west
    # exact drift: odometry equals ground truth
    assert np.allclose(odo[:, 1:3][np.isin(odo[:, 0], gt[:, 0])], gt[:, 1:3], atol=1e-6)


def test_repetitions_chained_and_odometry_drifts_across_joins(tiny):
    loader = Ipin2023Loader(
        tiny, 2, [1, 2, 3], drift=DriftModel(scale_bias=0.1, heading_drift_deg_per_s=0.5), seed=3
    )
    assert loader.name == "ipin2023_t02_r010203"
    ev, odo, gt, fps = split_events(loader)
    assert all(a.stamp <= b.stamp for a, b in zip(ev, ev[1:]))
    assert len(fps) == 4
    # gaps between repetitions: no ground truth there, odometry continuous through them
    gaps = np.diff(gt[:, 0])
    assert (gaps > 0.5).sum() == 2
    assert np.diff(odo[:, 0]).max() <= 1.0 / loader.drift.rate_hz + 1e-6
    # odometry is not reset at a join: it starts each later repetition off the ground truth
    err = np.hypot(*(odo[np.isin(odo[:, 0], gt[:, 0]), 1:3] - gt[:, 1:3]).T)
    starts = np.flatnonzero(gaps > 0.5) + 1
    assert err[0] < 1e-9 and (err[starts] > 0.5).all()
    # default: 01-04, only those that exist
    assert Ipin2023Loader(tiny, "02").repetitions == [1, 2, 3]


def test_seed_repeats_and_differs(tiny):
    a = split_events(Ipin2023Loader(tiny, 2, seed=1))[1]
    b = split_events(Ipin2023Loader(tiny, 2, seed=1))[1]
    c = split_events(Ipin2023Loader(tiny, 2, seed=2))[1]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_clear_errors(tiny, tmp_path):
    with pytest.raises(LoaderError, match="trial 05 not in .*available: 02, 07"):
        Ipin2023Loader(tiny, 5)
    with pytest.raises(LoaderError, match="repetition.*04 not found"):
        Ipin2023Loader(tiny, 2, [1, 4])
    with pytest.raises(LoaderError, match="not an IPIN"):
        (tmp_path / "e").mkdir()
        Ipin2023Loader(tmp_path / "e")
    bad = tmp_path / "bad" / "logs"
    write_log(bad, 1, 1, [posi(1.0, 1), wifi(2.0, "20:23:00:00:00:01", -50)])
    with pytest.raises(LoaderError, match="1 usable POSI landmark"):
        Ipin2023Loader(tmp_path / "bad", 1)
    empty = tmp_path / "empty" / "logs"
    empty.mkdir(parents=True)
    (empty / "IPIN2023_T3_TrainingTrial01_repetition01.txt").write_text("")
    with pytest.raises(LoaderError, match="0 usable POSI"):
        Ipin2023Loader(tmp_path / "empty", 1)
    (empty / "IPIN2023_T3_TrainingTrial01_repetition01.txt").unlink()
    (empty / "IPIN2023_T3_TrainingTrial01_repetition01.txt.gz").write_bytes(b"not gzip")
    with pytest.raises(LoaderError, match="cannot read IPIN log"):
        Ipin2023Loader(tmp_path / "empty", 1)


def test_cli_reads_it(tiny, tmp_path, capsys):
    from wifi_loop_closure.cli.main import main

    assert (
        main(["process", str(tiny), "--trial", "9", "--out", str(tmp_path / "o"), "--quiet"]) != 0
    )
    assert "trial 09 not in" in capsys.readouterr().err
    assert (
        main(
            ["process", str(tiny), "--repetitions", "1-x", "--out", str(tmp_path / "o"), "--quiet"]
        )
        != 0
    )
    assert "bad repetition list" in capsys.readouterr().err


def test_projection_is_metric():
    xy = to_local_metres(
        np.array([LAT0, LAT0 + 1 / M_PER_DEG_LAT]), np.array([LON0, LON0]), LAT0, LON0
    )
    assert np.allclose(xy, [[0, 0], [0, 1]])


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(
        st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=60), max_size=12
    )
)
def test_parser_never_crashes_on_garbage(tmp_path, lines):
    path = write_log(
        tmp_path, 3, 1, [*out_and_back(), *[ln.replace("\n", " ") for ln in lines]], gz=False
    )
    stats = LoaderStats()
    rep = read_repetition(path, stats)  # the landmarks are intact: must load
    assert len(rep.landmarks) == 4
    assert all(math.isfinite(r) for r in rep.wifi_rssi)


@pytest.mark.dataset
def test_real_trials():
    if not IPIN.is_dir():
        pytest.skip(f"IPIN 2023 data not found at {IPIN.resolve()}")
    assert trials(IPIN) == [2, 4, 5, 21, 23, 24, 26, 27]
    loader = Ipin2023Loader(IPIN, 2)
    s = loader.summary()
    assert s["repetitions"] == [1, 2, 3, 4] and s["floors"] == [0]
    assert "malformed_line" not in s["skipped"]
    assert s["scans"] > 100 and 2 <= s["mean_access_points_per_scan"] <= 39
    ev, odo, gt, fps = split_events(loader)
    assert len(fps) == s["scans"]
    assert np.ptp(gt[:, 1]) < 100 and np.ptp(gt[:, 2]) < 100  # route spans tens of metres
