"""WiFine loader: small CSV files written here (exact counts, format errors) and the real walks."""

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from events_testutil import split_events
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wifi_loop_closure.dataloaders.base import LoaderError, LoaderStats
from wifi_loop_closure.dataloaders.synthetic_odometry import NO_DRIFT, DriftModel
from wifi_loop_closure.dataloaders.wifine import (
    WifineLoader,
    ap_bssid,
    available_walks,
    is_wifine,
    read_walk,
)

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
WIFINE = SHARED / "datasets" / "wifine"
EXACT = NO_DRIFT
N_AP = 6
HEADER = [str(k) for k in range(N_AP)] + ["num_visible_APs", "timestamp", "x", "y", "z", "floorID"]


def csv_row(t, x, y, rssi, floor_id=0):
    r = list(rssi) + [-100] * (N_AP - len(rssi))
    return ",".join(str(v) for v in r) + f",{sum(v > -100 for v in r)},{t},{x},{y},1.3,{floor_id}"


def write_walk(folder: Path, name: str, rows: list[str], header=HEADER, gz=False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = ",".join(header) + "\n" + "\n".join(rows) + "\n"
    path = folder / (name + (".csv.gz" if gz else ".csv"))
    if gz:
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


def east_then_stop_then_north(t0=0.0):
    """(t, x, y): 10 m east at 1 m/s (a scan per 2 s), 6 s standing, 6 m north."""
    pts = [(t0 + 2 * k, 2.0 * k, 0.0) for k in range(6)]
    pts += [(t0 + 12 + 2 * k, 10.0 + 0.02 * (k % 2), 0.0) for k in range(1, 4)]  # jitter
    pts += [(t0 + 18 + 2 * k, 10.0, 2.0 * k) for k in range(1, 4)]
    return pts


@pytest.fixture
def tiny(tmp_path):
    d = tmp_path / "wifine" / "train"
    rows = [
        csv_row(t, x, y, [-40 - i, -100, -70])
        for i, (t, x, y) in enumerate(east_then_stop_then_north())
    ]
    write_walk(d, "train_4_1", rows, gz=True)
    back = [
        csv_row(t, 10.0 - x if y == 0 else 10.0, y, [-50, -60])
        for t, x, y in east_then_stop_then_north()
    ][:6]
    write_walk(d, "train_4_2", back)
    write_walk(
        d,
        "train_4_3",
        [
            csv_row(0.0, 0, 0, [-50]),
            csv_row(2.0, 1, 0, [-50]).replace("-50", "-5x", 1),  # non-numeric RSSI
            csv_row(4.0, 2, 0, [-50], floor_id=1),  # another floor's row
            csv_row(4.0, 2, 0, [-50]),
            csv_row(4.0, 3, 0, [-50]),  # repeated timestamp
            csv_row(6.0, 3, 0, []),  # nothing heard
            "1,2,3",  # short row
            csv_row(8.0, 4, 0, [-50, -20]),
        ],
    )
    write_walk(
        d,
        "train_5_1",
        [csv_row(t, x, y, [-60], floor_id=1) for t, x, y in east_then_stop_then_north()],
    )
    write_walk(d, "train_45_e_1", rows)  # walks from floor 4 to 5
    return tmp_path / "wifine"


def test_detected_and_listed(tiny, tmp_path):
    assert is_wifine(tiny) and is_wifine(tiny / "train")
    (tmp_path / "nothing").mkdir()
    assert not is_wifine(tmp_path / "nothing")
    assert available_walks(tiny) == {4: [1, 2, 3], 5: [1]}
    # any prefix: an upstream test folder loads the same way
    write_walk(
        tmp_path / "up" / "test",
        "test_6_12",
        [csv_row(0, 0, 0, [-50], 2), csv_row(2, 2, 0, [-50], 2)],
    )
    assert available_walks(tmp_path / "up" / "test") == {6: [12]}
    assert WifineLoader(tmp_path / "up", 6).name == "wifine_F6_all"


def test_keys_are_ap_columns_and_minus_100_is_not_heard(tiny):
    loader = WifineLoader(tiny, 4, [1], drift=EXACT)
    _, _, _, fps = split_events(loader)
    assert len(fps) == 12
    assert {r.bssid for r in fps[0].readings} == {ap_bssid(0), ap_bssid(2)}
    assert ap_bssid(2) == "00:00:00:00:00:02" and ap_bssid(300) == "00:00:00:00:01:2c"
    assert fps[0].readings[0].ssid == "AP0" and fps[0].readings[0].rssi_dbm == -40
    assert fps[0].source == "train_4_1"


def test_ground_truth_per_scan_heading_from_motion_held_through_stop(tiny):
    ev, odo, gt, fps = split_events(WifineLoader(tiny, 4, [1], drift=EXACT))
    assert all(a.stamp <= b.stamp for a, b in zip(ev, ev[1:]))
    at = lambda t: gt[np.argmin(np.abs(gt[:, 0] - t))]  # noqa: E731
    assert at(4.0)[1:3] == pytest.approx([4.0, 0.0])  # the given position at a scan
    assert at(5.0)[1] == pytest.approx(5.0)  # linear between scans
    assert at(3.0)[3] == pytest.approx(0.0, abs=1e-9)  # east
    assert at(15.0)[3] == pytest.approx(0.0, abs=1e-9)  # standing (2 cm jitter): held
    assert at(23.0)[3] == pytest.approx(math.pi / 2, abs=1e-9)  # north
    assert np.allclose(odo[np.isin(odo[:, 0], gt[:, 0]), 1:3], gt[:, 1:3], atol=1e-6)


def test_walks_chained_drifting_across_the_join(tiny):
    loader = WifineLoader(tiny, 4, [1, 2], drift=DriftModel(heading_drift_deg_per_s=2.0))
    assert loader.name == "wifine_F4_1-2"
    _, odo, gt, fps = split_events(loader)
    assert len(fps) == 18
    gaps = np.diff(gt[:, 0])
    join = int(np.argmax(gaps))
    assert gaps[join] >= 1.0  # walk 2 starts after walk 1 ended (bridge: no ground truth)
    err = np.hypot(*(odo[np.isin(odo[:, 0], gt[:, 0]), 1:3] - gt[:, 1:3]).T)
    assert err[0] < 1e-9 and err[join + 1] > 0.1  # not reset at the join
    assert np.diff(odo[:, 0]).max() <= 1.0 / loader.drift.rate_hz + 1e-6


def test_bad_rows_counted(tiny):
    loader = WifineLoader(tiny, 4, [3], drift=EXACT)
    sk = loader.stats.skipped
    assert sk["malformed_row"] == 2  # the non-numeric RSSI, the short row
    assert sk["row_on_other_floor"] == 1
    assert sk["non_increasing_timestamp"] == 1
    assert sk["scan_without_access_points"] == 1
    _, _, _, fps = split_events(loader)
    assert [len(f.readings) for f in fps] == [1, 1, 2]


def test_floor_changing_walks_skipped_with_reason_unless_asked(tiny):
    loader = WifineLoader(tiny, 4)
    assert loader.trajectories == [1, 2, 3]
    assert [w["walk"] for w in loader.skipped_walks] == ["train_45_e_1"]
    assert "changes floor (4 -> 5)" in loader.skipped_walks[0]["reason"]
    assert loader.stats.skipped["walk_changes_floor"] == 1
    assert [w.name for w in WifineLoader(tiny, 5).walks] == ["train_5_1"]
    both = WifineLoader(tiny, 4, [1], include_floor_changes=True)
    assert [w.name for w in both.walks] == ["train_4_1", "train_45_e_1"]
    assert not both.skipped_walks


def test_format_errors(tiny, tmp_path):
    d = tmp_path / "bad"
    with pytest.raises(LoaderError, match="walk.*7 not in"):
        WifineLoader(tiny, 4, [1, 7])
    with pytest.raises(LoaderError, match="no walks of floor 9 .*floors: 4, 5"):
        WifineLoader(tiny, 9)
    write_walk(d, "w_4_1", [csv_row(0, 0, 0, [-50])], header=[h for h in HEADER if h != "x"])
    with pytest.raises(LoaderError, match="missing column.*x"):
        WifineLoader(d, 4)
    write_walk(d, "w_4_1", ["1,2,3"], header=["num_visible_APs", "timestamp", "x", "y"])
    with pytest.raises(LoaderError, match="missing column.*AP columns"):
        WifineLoader(d, 4)
    (d / "w_4_1.csv").write_text("")
    with pytest.raises(LoaderError, match="is empty"):
        WifineLoader(d, 4)
    write_walk(d, "w_4_1", [csv_row(0, 0, 0, [-50]).replace("-50", "abc", 1)])
    with pytest.raises(LoaderError, match="no usable row"):
        WifineLoader(d, 4)
    (d / "w_4_1.csv").unlink()
    (d / "w_4_1.csv.gz").write_bytes(b"not gzip")
    with pytest.raises(LoaderError, match="cannot read WiFine file"):
        WifineLoader(d, 4)
    with pytest.raises(LoaderError, match="not a WiFine folder"):
        (tmp_path / "none").mkdir()
        WifineLoader(tmp_path / "none", 4)


def test_cli(tiny, tmp_path, capsys):
    from wifi_loop_closure.cli.main import main

    assert (
        main(
            [
                "process",
                str(tiny),
                "--floor",
                "4",
                "--trajectories",
                "1,x",
                "--out",
                str(tmp_path / "o"),
                "--quiet",
            ]
        )
        != 0
    )
    assert "bad trajectory list" in capsys.readouterr().err


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(st.text(alphabet=",-.0123456789aex \t", max_size=80), max_size=10))
def test_parser_never_crashes_on_garbage(tmp_path, junk):
    good = [csv_row(t, x, y, [-50]) for t, x, y in east_then_stop_then_north()]
    path = write_walk(tmp_path, "g_4_1", good[:3] + [j.replace("\n", " ") for j in junk] + good[3:])
    stats = LoaderStats()
    try:
        w = read_walk(path, stats, 4)
    except LoaderError:
        pytest.fail("the good rows are there: it must load")
    assert len(w.t) >= 1 and (np.diff(w.t) > 0).all()
    assert np.isfinite(w.xy).all()
    assert np.all(np.isnan(w.rssi) | (w.rssi > -100))


@pytest.mark.dataset
def test_real_floor_4():
    if not (WIFINE / "train").is_dir():
        pytest.skip(f"WiFine data not found at {WIFINE.resolve()}")
    assert available_walks(WIFINE) == {f: list(range(1, 31)) for f in (4, 5, 6)}
    loader = WifineLoader(WIFINE, 4, [1, 2])
    s = loader.summary()
    assert s["walks"] == ["train_4_1", "train_4_2"] and not s["skipped_walks"]
    assert "malformed_row" not in s["skipped"]
    assert 300 <= s["scans"] <= 450 and 30 <= s["mean_access_points_per_scan"] <= 80
    assert 400 <= s["path_length_m"] <= 700  # two ~265 m walks
    _, _, gt, fps = split_events(loader)
    assert len(fps) == s["scans"]
