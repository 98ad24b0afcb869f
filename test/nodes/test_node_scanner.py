"""The scanner node over a fake `iw` (the scanner tests' fake tool): fingerprints with the
fixture's access points on /wifi/fingerprint, and it rides out a tool failure."""

import json
import os
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

from node_testutil import domain_id, probe, ros_context, start_node, stop

from wifi_loop_closure import topics
from wifi_loop_closure.nodes import qos
from wifi_loop_closure.scanner.iw_scan import parse_iw_scan
from wifi_loop_closure_msgs.msg import WifiFingerprint

FIXTURES = Path(__file__).resolve().parents[1] / "scanner" / "fixtures"
FAKE = FIXTURES / "fake_tool.py"


@pytest.mark.timing
def test_scanner_node_publishes_fixture_scans_and_survives_a_failure(tmp_path):
    if not FAKE.is_file():
        pytest.skip("the scanner tests' fake tool is not present")
    plan = tmp_path / "iw.plan.json"
    plan.write_text(
        json.dumps(
            [
                {"stdout": "iw_new.txt"},
                {"stderr": "command failed: No such device (-19)", "exit": 237},
                {"stdout": "iw_new.txt"},
            ]
        )
    )
    exe = tmp_path / "iw"
    write_fake_tool(exe)
    dom = domain_id(60)
    proc = start_node(
        "scanner_node",
        dom,
        params={
            "scanner.iw_executable": exe,
            "scanner.interface": "wlan9",
            "scanner.period_s": 0.2,
            "scanner.backoff_min_s": 0.1,
            "scanner.frame_id": "antenna",
            "ros.status_period_s": 0.2,
        },
        env={"FAKE_TOOL_PLAN": str(plan)},
    )
    try:
        with probe(dom, "scanner_tester") as pr:
            fps = pr.collect(
                WifiFingerprint, topics.FINGERPRINT, qos.input_qos(qos.FINGERPRINT_DEPTH)
            )
            status = pr.status(topics.SCANNER_STATUS)
            assert pr.spin_until(lambda: len(fps) >= 2, 60), status
            assert pr.spin_until(
                lambda: (
                    status.get("counters", {}).get("tool", {}).get("failure_no_interface", 0) >= 1
                ),
                30,
            ), status
            assert proc.poll() is None
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    expected = parse_iw_scan((FIXTURES / "iw_new.txt").read_text(), max_age_s=None)
    for fp in fps[:2]:
        assert fp.source == "iw" and fp.header.frame_id == "antenna"
        assert fp.header.stamp.sec > 1_600_000_000  # stamped with the time of the scan
        assert 0 < len(fp.access_points) <= len(expected.readings)
        assert {a.bssid for a in fp.access_points} <= {r.bssid for r in expected.readings}
    errors = [ln for ln in out.splitlines() if "ERROR" in ln and "does not exist" in ln]
    # once by the back end (with its retry), once as the diagnostics condition turning ERROR
    # (on a loaded machine the condition may also turn WARN, silent, before the first scan)
    assert len(errors) <= 2 and sum("retrying" in ln for ln in errors) == 1, out
    assert "working again" in out and "Traceback" not in out, out


def fake_tool(tmp_path, name, plan):
    plan_path = tmp_path / f"{name}.plan.json"
    plan_path.write_text(json.dumps(plan))
    exe = tmp_path / name
    write_fake_tool(exe)
    return exe, plan_path


def write_fake_tool(exe: Path) -> None:
    """An executable `exe` that runs the fake tool (which follows FAKE_TOOL_PLAN)."""
    exe.write_text(
        f"#!{sys.executable} -S\nimport runpy, sys\nsys.argv[0] = {str(FAKE)!r}\n"
        f"runpy.run_path({str(FAKE)!r}, run_name='__main__')\n"
    )
    exe.chmod(0o755)


def run_node(tmp_path, plan_path, params, until, offset):
    """Start the scanner node with `params`; collect fingerprints and the last status until
    `until(fps, status)`; stop it. Returns (fps, status, output)."""
    dom = domain_id(offset)
    # a frame id of our own: another suite that happens to use the same domain id publishes
    # fingerprints too, and those are not ours to check
    frame = f"scanner_test_{offset}_{os.getpid()}"
    params = {"ros.status_period_s": 0.2, "scanner.frame_id": frame, **params}
    proc = start_node("scanner_node", dom, params=params, env={"FAKE_TOOL_PLAN": str(plan_path)})
    fps: list = []
    try:
        with probe(dom, "scanner_tester") as pr:
            pr.node.create_subscription(
                WifiFingerprint,
                topics.FINGERPRINT,
                lambda m: fps.append(m) if m.header.frame_id == frame else None,
                qos.input_qos(qos.FINGERPRINT_DEPTH),
            )
            status = pr.status(topics.SCANNER_STATUS)
            assert pr.spin_until(lambda: until(fps, status), 60), status
            assert proc.poll() is None
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    return fps, status, out


def in_bounds(ap) -> bool:
    return -120.0 <= ap.rssi_dbm < 0.0 and (
        ap.frequency_mhz == 0 or 2400 <= ap.frequency_mhz <= 7125
    )


@pytest.mark.timing
def test_iw_fields_that_broke_the_node_are_skipped_and_every_good_scan_published(tmp_path):
    # issue 15: freq 2^64 raised at publish (counted as published), a 309-digit freq or a
    # huge "last seen" raised in the parser: a traceback every second and every scan lost
    exe, plan = fake_tool(tmp_path, "iw", [{"stdout": "iw_hostile.txt"}])
    fps, status, out = run_node(
        tmp_path,
        plan,
        {"scanner.iw_executable": exe, "scanner.period_s": 0.2},
        lambda fps, st: (
            len(fps) >= 3 and st.get("counters", {}).get("node", {}).get("published", 0) >= 3
        ),
        offset=61,
    )
    assert "Traceback" not in out, out
    good = {
        r.bssid
        for r in parse_iw_scan((FIXTURES / "iw_new.txt").read_text(), max_age_s=None).readings
    }
    for fp in fps:
        assert fp.access_points and all(in_bounds(a) for a in fp.access_points)
        assert {a.bssid for a in fp.access_points} <= good
    parser = status["counters"]["parser"]
    assert parser["bad_freq"] >= 2 and parser["freq_out_of_range"] >= 1, status
    assert "publish_failed" not in status["counters"]["node"], status


@pytest.mark.timing
def test_airodump_fields_that_broke_the_node_do_not_restart_airodump(tmp_path):
    # issue 15: a 309-digit Power killed the scanning loop, which killed and restarted
    # airodump-ng about every second, uncounted
    exe, plan = fake_tool(
        tmp_path, "airodump-ng", [{"csv": "airodump_hostile.csv", "interval": 0.2}]
    )
    fps, status, out = run_node(
        tmp_path,
        plan,
        {
            "scanner.backend": "airodump",
            "scanner.airodump_executable": exe,
            "scanner.interface": "wlan0mon",
            "scanner.tz": "local",
            "fingerprint.max_age_s": 30.0,
        },
        lambda fps, st: (
            len(fps) >= 4 and st.get("counters", {}).get("node", {}).get("published", 0) >= 4
        ),
        offset=62,
    )
    assert "Traceback" not in out, out
    calls = plan.with_name(plan.name + ".log").read_text().splitlines()
    assert len(calls) == 1, calls  # started once, never restarted
    assert status["counters"]["tool"].get("restarts", 0) == 0, status
    assert status["counters"]["parser"]["bad_power"] >= 4, status
    for fp in fps:
        assert len(fp.access_points) >= 10 and all(in_bounds(a) for a in fp.access_points)


def test_out_of_bounds_readings_and_a_failing_publish_are_counted_not_raised():
    """The node's own guard, in-process: what a parser bug could let through."""
    from rclpy.parameter import Parameter

    from wifi_loop_closure.core.types import AccessPointReading
    from wifi_loop_closure.nodes.scanner_node import ScannerNode
    from wifi_loop_closure.scanner.result import ScanResult

    with ros_context(domain_id(63)) as ctx:
        node = ScannerNode(
            context=ctx,
            parameter_overrides=[Parameter("scanner.iw_executable", value="/nonexistent/iw")],
        )
        try:
            good = AccessPointReading("00:11:22:33:44:55", -50.0, "ok", 2412, 0.1)
            result = ScanResult(
                "iw",
                1e300,
                [
                    good,
                    AccessPointReading("00:11:22:33:44:56", -50.0, "", 2**64, 0.1),
                    AccessPointReading("00:11:22:33:44:57", float("nan"), "", 2412, 0.1),
                    AccessPointReading("00:11:22:33:44:58", -50.0, "\ud800", 2412, 0.1),
                ],
            )
            node._on_scan(result)  # raised SystemError/ValueError before
            counts = node.counter_groups()["node"]
            assert counts["published"] == 1 and counts["access_points"] == 1
            assert counts["reading_freq_out_of_range"] == 1
            assert counts["reading_rssi_out_of_range"] == 1 and counts["reading_bad_ssid"] == 1
            assert counts["stamp_unusable"] == 1

            def broken(msg):
                raise SystemError("simulated")

            node._pub.publish = broken
            node._on_scan(ScanResult("iw", 1000.0, [good]))
            node._on_scan(ScanResult("iw", 1001.0, [good]))
            counts = node.counter_groups()["node"]
            assert counts["published"] == 1 and counts["publish_failed"] == 2
        finally:
            node.finish()
            node.destroy_node()


@pytest.mark.timing
@pytest.mark.parametrize(
    "backend,fixture,n_aps,offset", [("nmcli", "nmcli.txt", 6, 64), ("iwlist", "iwlist.txt", 5, 65)]
)
def test_nmcli_and_iwlist_back_ends_publish(tmp_path, backend, fixture, n_aps, offset):
    exe, plan = fake_tool(tmp_path, backend, [{"stdout": fixture}])
    fps, status, out = run_node(
        tmp_path,
        plan,
        {"scanner.backend": backend, f"scanner.{backend}_executable": exe, "scanner.period_s": 0.2},
        lambda fps, st: len(fps) >= 2,
        offset=offset,
    )
    assert "Traceback" not in out, out
    assert all(fp.source == backend and len(fp.access_points) == n_aps for fp in fps), [
        len(fp.access_points) for fp in fps
    ]


@pytest.mark.timing
def test_diagnostics_error_with_the_tool_missing_and_ok_once_it_scans(tmp_path):
    # issue 12 §2: with iw missing (0 scans, 3 failures) the scanner reported OK
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    missing = tmp_path / "bin" / "iw"
    plan = tmp_path / "iw.plan.json"
    plan.write_text(json.dumps([{"stdout": "iw_new.txt"}]))
    dom = domain_id(66)
    proc = start_node(
        "scanner_node",
        dom,
        params={
            "scanner.iw_executable": missing,
            "scanner.period_s": 0.2,
            "scanner.backoff_min_s": 0.1,
            "scanner.backoff_max_s": 0.2,
            "ros.status_period_s": 0.2,
        },
        env={"FAKE_TOOL_PLAN": str(plan)},
    )
    diag: dict = {}
    name = "wifi_loop_closure: scanner: scanner tool"

    def level():
        return status.get("conditions", {}).get("scanner tool", {}).get("level")

    try:
        with probe(dom, "scanner_tester") as pr:
            pr.node.create_subscription(
                DiagnosticArray,
                topics.DIAGNOSTICS,
                lambda a: diag.update({s.name: s for s in a.status}),
                50,
            )
            status = pr.status(topics.SCANNER_STATUS)
            assert pr.spin_until(lambda: level() == "ERROR" and name in diag, 90), (
                status,
                list(diag),
            )
            assert diag[name].level == DiagnosticStatus.ERROR and "not found" in diag[name].message
            assert status["level"] == "ERROR"
            # iw gets installed: scans come, OK again
            exe = tmp_path / "iw-installed"
            write_fake_tool(exe)
            missing.parent.mkdir()
            exe.rename(missing)
            assert pr.spin_until(
                lambda: level() == "OK" and diag[name].level == DiagnosticStatus.OK, 90
            ), (status, diag[name])
            assert proc.poll() is None
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
