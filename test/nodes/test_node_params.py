"""Node parameters are declared from the one schema, with ranges; bad values give clear errors."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

import rclpy
from node_testutil import domain_id, ros_context
from rclpy.parameter import Parameter
from timing import scaled

from wifi_loop_closure import params as schema
from wifi_loop_closure.core.params import ParameterError
from wifi_loop_closure.nodes.ros_params import declare_from_schema

REPO = Path(__file__).resolve().parents[2]
PARAMS_FILE = REPO / "config" / "wifi_loop_closure.yaml"
EXECUTABLES = (schema.LOOP, schema.BACKEND, schema.SCANNER)


def _node(ctx, name, args=None):
    return rclpy.create_node(name, context=ctx, cli_args=args, use_global_arguments=False)


@pytest.mark.parametrize("executable", EXECUTABLES)
def test_every_schema_parameter_is_declared_with_description_and_range(executable):
    with ros_context(domain_id(1)) as ctx:
        node = _node(ctx, f"p_{executable}")
        cfg = declare_from_schema(node, executable)
        ros_own = {"use_sim_time", "start_type_description_service"}
        declared = set(node.list_parameters([], 0).names) - ros_own
        assert declared == {p.name for p in schema.schema(executable)}
        for p in schema.schema(executable):
            d = node.describe_parameter(p.name)
            assert d.description == p.description and d.read_only, p.name
            if p.type is float and p.min is not None:
                r = d.floating_point_range[0]
                assert (r.from_value, r.to_value) == (p.min, p.max), p.name
            if p.type is int and p.min is not None:
                r = d.integer_range[0]
                assert (r.from_value, r.to_value) == (p.min, p.max), p.name
            if p.choices:
                assert all(c in d.additional_constraints for c in p.choices), p.name
            assert cfg[p.name] == p.default, p.name
        node.destroy_node()


def test_config_file_is_a_valid_params_file_for_every_node():
    with ros_context(domain_id(2)) as ctx:
        for executable in EXECUTABLES:
            node = _node(ctx, executable, ["--ros-args", "--params-file", str(PARAMS_FILE)])
            cfg = declare_from_schema(node, executable)
            for name, value in schema.read_params_file(PARAMS_FILE, executable).items():
                if schema.get(name).nodes and executable in schema.get(name).nodes:
                    assert cfg[name] == value, name
            node.destroy_node()


def test_values_from_a_params_file_reach_the_config(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n"
        "    fingerprint: {bssid_allow: [], bssid_deny: ['aa:bb:cc'], min_rssi_dbm: -90}\n"
        "loop_closure:\n  ros__parameters:\n"
        "    detection: {min_similarity: 0.45}\n    ros: {odom_type: pose_stamped}\n"
    )
    with ros_context(domain_id(3)) as ctx:
        node = _node(ctx, "loop_closure", ["--ros-args", "--params-file", str(f)])
        cfg = declare_from_schema(node, schema.LOOP)
        assert cfg["fingerprint.bssid_allow"] == []  # empty YAML list: NOT_SET in rclpy
        assert cfg["fingerprint.bssid_deny"] == ["aa:bb:cc"]
        assert cfg["fingerprint.min_rssi_dbm"] == -90.0  # an int written for a float
        assert isinstance(cfg["fingerprint.min_rssi_dbm"], float)
        assert cfg["detection.min_similarity"] == 0.45
        assert cfg["ros.odom_type"] == "pose_stamped"
        node.destroy_node()


def test_parameters_are_read_only_at_run_time():
    with ros_context(domain_id(4)) as ctx:
        node = _node(ctx, "ro")
        declare_from_schema(node, schema.LOOP)
        result = node.set_parameters([Parameter("detection.min_similarity", value=0.5)])[0]
        assert not result.successful
        assert node.get_parameter("detection.min_similarity").value == 0.3
        node.destroy_node()


@pytest.mark.parametrize(
    "arg,fragment",
    [
        ("detection.min_similarity:=1.5", "outside"),
        ("detection.min_similarity:=high", "type"),
        ("similarity.formula:=cosine", "one of"),
        ("ros.odom_type:=imu", "one of"),
        ("verification.window_size:=2", "outside"),
    ],
)
def test_invalid_value_is_an_error_naming_the_parameter(arg, fragment):
    name = arg.split(":=")[0]
    with ros_context(domain_id(5)) as ctx:
        node = _node(ctx, "bad", ["--ros-args", "-p", arg])
        with pytest.raises(ParameterError) as exc:
            declare_from_schema(node, schema.LOOP)
        assert name in str(exc.value) and fragment in str(exc.value)
        node.destroy_node()


def test_node_executable_exits_with_one_clear_line_on_a_bad_parameter():
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id(6)))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "wifi_loop_closure.nodes.loop_closure_node",
            "--ros-args",
            "-p",
            "fingerprint.bssid_deny:=['zz:not-a-mac']",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=scaled(60),
    )
    assert proc.returncode == 2, proc.stderr
    assert "fingerprint.bssid_deny" in proc.stderr and "Traceback" not in proc.stderr


def test_offline_reads_a_params_file_as_the_live_nodes_do(tmp_path):
    """`wifi-lc process --params` and the nodes started with --params-file agree on every
    parameter, each taken as the node that uses it reads it (a `backend:` section, too)."""
    import argparse

    from wifi_loop_closure.cli.config_args import add_config_arguments, config_from_args

    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    detection: {min_similarity: 0.35}\n"
        "loop_closure:\n  ros__parameters:\n    detection: {max_candidates: 7}\n"
        "    backend: {robust_kernel: none}\n"
        "backend:\n  ros__parameters:\n"
        "    backend: {robust_kernel: huber, loop_extra_iterations: 2}\n"
        "    detection: {min_similarity: 0.9}\n"
        "scanner:\n  ros__parameters:\n    scanner: {period_s: 3.0}\n"
        "    fingerprint: {max_age_s: 9.0}\n"
    )
    p = argparse.ArgumentParser()
    add_config_arguments(p)
    offline = config_from_args(p.parse_args(["--params", str(f)]))
    assert offline["backend.robust_kernel"] == "huber" and offline["scanner.period_s"] == 3.0
    with ros_context(domain_id(7)) as ctx:
        for executable in EXECUTABLES:
            node = _node(ctx, executable, ["--ros-args", "--params-file", str(f)])
            live = declare_from_schema(node, executable)
            for q in schema.schema(executable):
                if schema.reader_node(q) == executable:
                    assert live[q.name] == offline[q.name], (executable, q.name)
            node.destroy_node()
