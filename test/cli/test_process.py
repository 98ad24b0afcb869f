"""`wifi-lc process` and `wifi-lc demo`: a small end-to-end run, and every user error as one
line with exit code 2 and no traceback."""

import csv
import json

import pytest
from cli_testutil import one_line_error

from wifi_loop_closure.cli.main import main
from wifi_loop_closure.results import CSV_COLUMNS, OUTPUT_FILES

REQUIRED_SUMMARY_KEYS = {
    "keyframes",
    "loop_closures",
    "true_positives",
    "false_positives",
    "precision",
    "recall",
    "f1",
    "ate_odometry_m",
    "ate_optimized_m",
    "rpe_odometry_m",
    "rpe_optimized_m",
    "wall_time_s",
    "realtime_factor",
    "parameters",
}


@pytest.fixture(scope="module")
def sim_bag(simulated_bag):
    # 400 s of the default building: long enough for revisits 50 m of travel apart
    return simulated_bag(400)


def test_process_end_to_end(sim_bag, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["process", str(sim_bag), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "precision" in printed and "ATE optimised" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert REQUIRED_SUMMARY_KEYS <= set(summary)
    assert summary["keyframes"] > 300
    assert summary["loop_closures"] > 0
    assert summary["true_positives"] + summary["false_positives"] == summary["loop_closures"]
    assert 0.0 <= summary["precision"] <= 1.0 and 0.0 <= summary["recall"] <= 1.0
    assert summary["ate_optimized_m"] < summary["ate_odometry_m"]
    assert summary["realtime_factor"] > 1.0
    assert summary["parameters"]["detection.min_similarity"] == 0.3
    with (out / "loop_closures.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert len(rows) == summary["loop_closures"]
    assert all(float(r["to_stamp"]) > float(r["from_stamp"]) > 1e9 for r in rows)
    assert sum(int(r["is_true"]) for r in rows) == summary["true_positives"]
    # true = within 3 m AND 10 deg of the ground-truth relative pose, both errors kept
    assert summary["true_closure"] == {"max_position_error_m": 3.0, "max_yaw_error_deg": 10.0}
    assert all(
        int(r["is_true"])
        == (float(r["position_error_m"]) <= 3.0 and float(r["yaw_error_deg"]) <= 10.0)
        for r in rows
    )
    for name in ("odometry.tum", "optimized.tum", "ground_truth.tum"):
        lines = [ln for ln in (out / name).read_text().splitlines() if not ln.startswith("#")]
        assert len(lines) == summary["keyframes"], name
        assert len(lines[0].split()) == 8
    from wifi_loop_closure.core.graph_io import read_g2o

    graph = read_g2o(out / "graph.g2o")
    assert len(graph.poses) == summary["keyframes"]
    assert len(graph.loops) == summary["closures_added_to_graph"]
    for name in ("trajectories.png", "similarity_matrix.png", "best_similarity.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # what it says it wrote is exactly what is there, and the last line names all of it
    assert sorted(summary["outputs"]) == sorted(p.name for p in out.iterdir())
    assert set(summary["outputs"]) == set(OUTPUT_FILES)  # with ground truth: every kind
    assert printed.strip().splitlines()[-1] == f"outputs in {out}/: {', '.join(summary['outputs'])}"


def test_process_help_names_every_input_type_and_output(capsys):
    with pytest.raises(SystemExit):
        main(["process", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in (
        "nav_msgs/Odometry",
        "geometry_msgs/PoseStamped",
        "geometry_msgs/PoseWithCovarianceStamped",
        *OUTPUT_FILES,
    ):
        assert name in text, name


def _process(bag, out, *settings):
    """`wifi-lc process BAG --out OUT --set S ...`; its summary.json."""
    sets = [a for setting in settings for a in ("--set", setting)]
    assert main(["process", str(bag), "--out", str(out), "--quiet", *sets]) == 0
    return json.loads((out / "summary.json").read_text())


def test_parameters_reach_the_pipeline(sim_bag, tmp_path, capsys):
    summary = _process(
        sim_bag,
        tmp_path / "strict",
        "detection.threshold_mode=fixed",
        "detection.min_similarity=0.99",
    )
    assert summary["parameters"]["detection.min_similarity"] == 0.99
    assert summary["loop_closures"] == 0
    assert summary["thresholds"]["mode"] == "fixed"
    assert summary["thresholds"]["min_similarity"] == 0.99


def test_summary_says_which_thresholds_the_run_chose(sim_bag, tmp_path):
    th = _process(sim_bag, tmp_path / "adaptive", "detection.threshold_mode=adaptive")["thresholds"]
    assert th["mode"] == "adaptive"
    assert th["near_pairs"] > 0 and th["far_pairs"] > 0
    # derived from the run: between its look-alike level and its same-place level
    assert th["s_far_quantile"] < th["min_similarity"] < th["s_near_median"]


@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["--odom-topic", "/nope"], "/nope"),
        (["--fingerprint-topic", "/odom"], "/odom"),
        (["--set", "detection.min_similarity=2"], "detection.min_similarity"),
        (["--set", "verification.window_size"], "NAME=VALUE"),
        (["--set", "no.such=1"], "unknown parameter"),
        (["--params", "/nonexistent/params.yaml"], "params file not found"),
    ],
)
def test_process_user_errors(sim_bag, tmp_path, capsys, extra, fragment):
    assert main(["process", str(sim_bag), "--out", str(tmp_path / "o"), "--quiet", *extra]) == 2
    one_line_error(capsys, fragment)


def test_missing_topic_lists_what_the_bag_has(sim_bag, tmp_path, capsys):
    assert main(["process", str(sim_bag), "--out", str(tmp_path), "--odom-topic", "/x"]) == 2
    err = one_line_error(capsys, "/x")
    assert "/wifi/fingerprint" in err


def test_missing_source(tmp_path, capsys):
    assert main(["process", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "no such bag or dataset folder")


def test_not_a_bag(tmp_path, capsys):
    (tmp_path / "folder").mkdir()
    assert main(["process", str(tmp_path / "folder"), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "folder")


def test_empty_bag(tmp_path, capsys):
    from wifi_loop_closure.bag.writer import BagWriter

    bag = tmp_path / "empty"
    with BagWriter(bag) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry")
        w.add_topic("/wifi/fingerprint", "wifi_loop_closure_msgs/msg/WifiFingerprint")
    assert main(["process", str(bag), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "empty")


def test_malformed_dataset_folder(tmp_path, capsys):
    (tmp_path / "ds" / "wifi_waypoint").mkdir(parents=True)
    assert main(["process", str(tmp_path / "ds"), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "not an MS ILC 2020 folder")


def test_demo_runs_the_main_job(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration-s", "300", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "== simulate" in printed and "precision" in printed
    summary = json.loads((out / "results" / "summary.json").read_text())
    for name in summary["outputs"]:  # every file it wrote, the TUM files and graph.g2o too
        assert str(out / "results" / name) in printed, name
    assert {"odometry.tum", "optimized.tum", "ground_truth.tum", "graph.g2o"} <= set(
        summary["outputs"]
    )
    assert str(out / "sim") in printed and str(out / "sim.world.json") in printed
    assert json.loads((out / "results" / "summary.json").read_text())["keyframes"] > 200
    # a second run replaces the first instead of refusing to overwrite it
    assert main(["demo", "--out", str(out), "--duration-s", "300", "--quiet"]) == 0


def test_all_nan_odometry_names_the_non_finite_poses(tmp_path, capsys):
    """The cause (every pose non-finite), not its symptom (fingerprints that waited in vain)."""
    from wifi_loop_closure.bag import typestore as T
    from wifi_loop_closure.bag.writer import BagWriter
    from wifi_loop_closure.core.types import AccessPointReading, Pose2

    BAG = T.message_writer()
    readings = [AccessPointReading(f"aa:bb:cc:dd:ee:{i:02x}", -50.0 - i) for i in range(5)]
    bag, t0 = tmp_path / "nan_odom", 1_700_000_000 * 10**9
    with BagWriter(bag) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry")
        w.add_topic("/wifi/fingerprint", T.WIFI_FINGERPRINT)
        for k in range(600):
            ns = t0 + k * 10**8
            w.write(
                "/odom", ns, BAG.odometry(ns, Pose2(float("nan"), 0.0, 0.0), "odom", "base_link")
            )
            if k % 10 == 0:
                w.write("/wifi/fingerprint", ns, BAG.fingerprint(ns, readings, "t"))
    assert main(["process", str(bag), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = one_line_error(capsys, "no usable odometry")
    assert "non-finite pose on /odom: 600 messages" in err
    assert err.index("non-finite pose") < err.index("skip_wait_expired")


def test_process_releases_the_backend_before_the_outputs(sim_bag, tmp_path, monkeypatch):
    """iSAM2 is most of a long session's heap: `process` drops it (and hands its pages back)
    before the evaluation and plots, so they do not add to the peak; the outputs do not
    need it."""
    from wifi_loop_closure import memory, results

    seen: dict[str, object] = {}
    write_outputs, release = results.write_outputs, memory.release_freed_memory

    def outputs(result, out, extra=None):
        seen["backend"] = result.backend
        seen["graph"] = result.graph
        return write_outputs(result, out, extra)

    def released():
        seen["released"] = True
        return release()

    monkeypatch.setattr(results, "write_outputs", outputs)
    monkeypatch.setattr("wifi_loop_closure.cli.process.release_freed_memory", released)
    assert main(["process", str(sim_bag), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert seen["backend"] is None and seen.get("released")
    assert seen["graph"] is not None  # graph.g2o is still written from the graph as built
    assert (tmp_path / "o" / "graph.g2o").stat().st_size > 0
