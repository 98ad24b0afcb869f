"""`wifi-lc process --save-map / --map / --update-map`: a map of one simulated session, a
second session (another route, start and seed in the same world) relocalised against it."""

from __future__ import annotations

import csv
import json
import sqlite3

import pytest

from wifi_loop_closure.cli.main import main
from wifi_loop_closure.core.map_store import load_map
from wifi_loop_closure.eval.relocalisation import CSV_COLUMNS, SUMMARY_KEYS


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("maps")
    assert main(["simulate", "--out", str(root / "a"), "--duration-s", "600", "--quiet"]) == 0
    assert (
        main(
            [
                "simulate",
                "--out",
                str(root / "b"),
                "--duration-s",
                "300",
                "--session-seed",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "process",
                str(root / "a" / "sim"),
                "--out",
                str(root / "out_a"),
                "--save-map",
                str(root / "map.db"),
                "--quiet",
            ]
        )
        == 0
    )
    return root


def test_save_map_writes_a_loadable_map_with_ground_truth(built):
    wmap = load_map(built / "map.db")
    summary = json.loads((built / "out_a" / "summary.json").read_text())
    assert len(wmap) == summary["keyframes"] and wmap.sessions == [0]
    assert wmap.ground_truth is not None
    con = sqlite3.connect(built / "map.db")
    assert con.execute("SELECT COUNT(*) FROM factors WHERE kind = 'prior'").fetchone() == (1,)


def test_second_session_relocalises_and_comes_out_in_the_map_frame(built, capsys):
    out = built / "out_b"
    assert (
        main(
            [
                "process",
                str(built / "b" / "sim"),
                "--out",
                str(out),
                "--map",
                str(built / "map.db"),
                "--quiet",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "ATE in the map frame" in printed
    s = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(s)
    assert s["relocalised"] is True and s["relocalisation_wrong"] is False
    assert s["relocalisation_travel_m"] < 60.0
    assert s["relocalisation_error_m"] < 3.0
    assert s["inter_session_closures"] >= 1 and s["inter_session_precision"] >= 0.9
    # without any alignment; the goal of issue 11 (<= 1 m) is measured by make bench on
    # 600 s sessions (bench/relocalisation.py), this 300 s one has less to correct it
    assert s["ate_map_frame_m"] < 1.5
    rows = list(csv.DictReader((out / "inter_session_closures.csv").open()))
    assert len(rows) == s["inter_session_closures"] and list(rows[0]) == list(CSV_COLUMNS)
    assert rows[0]["backend_status"] == "relocalised"
    assert (out / "map_session.png").stat().st_size > 10_000
    assert {"map_session.png", "inter_session_closures.csv"} <= set(s["outputs"])


def test_update_map_merges_both_sessions_into_one_graph(built, tmp_path):
    path = tmp_path / "merged.db"
    path.write_bytes((built / "map.db").read_bytes())
    assert (
        main(
            [
                "process",
                str(built / "b" / "sim"),
                "--out",
                str(tmp_path / "o"),
                "--map",
                str(path),
                "--update-map",
                "--quiet",
            ]
        )
        == 0
    )
    before, after = load_map(built / "map.db"), load_map(path)
    assert after.sessions == [0, 1] and len(after) > len(before)
    assert any(
        after.keyframes[c.from_id].session != after.keyframes[c.to_id].session
        for c in after.closures
    )
    # the merged map is a map like any other: a third run against it relocalises too
    assert (
        main(
            [
                "process",
                str(built / "b" / "sim"),
                "--out",
                str(tmp_path / "o2"),
                "--map",
                str(path),
                "--quiet",
            ]
        )
        == 0
    )
    s = json.loads((tmp_path / "o2" / "summary.json").read_text())
    assert s["relocalised"] and s["map_sessions"] == 2


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--map", "/nonexistent/map.db"], "no such file"),
        (["--update-map"], "--update-map needs --map"),
    ],
)
def test_map_errors_are_one_line(built, tmp_path, capsys, argv, fragment):
    code = main(
        ["process", str(built / "b" / "sim"), "--out", str(tmp_path / "o"), "--quiet", *argv]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err and err.strip().count("\n") == 0


def test_incompatible_parameters_are_refused(built, tmp_path, capsys):
    code = main(
        [
            "process",
            str(built / "b" / "sim"),
            "--out",
            str(tmp_path / "o"),
            "--quiet",
            "--map",
            str(built / "map.db"),
            "--set",
            "fingerprint.min_rssi_dbm=-80",
        ]
    )
    assert code == 2
    assert "fingerprint.min_rssi_dbm = -120.0, this run uses -80.0" in capsys.readouterr().err
