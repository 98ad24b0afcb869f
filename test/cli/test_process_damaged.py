"""`wifi-lc process` on bags the test writes and then damages: an MCAP cut short (a robot that
lost power while recording) is processed as far as it is readable, with the loss reported and
exit code 3; what cannot be read at all, or a broken metadata.yaml, is one line and exit 2."""

import json
import shutil

import pytest
from cli_testutil import one_line_error

from wifi_loop_closure.cli.errors import DAMAGED_INPUT_EXIT_CODE
from wifi_loop_closure.cli.main import main


@pytest.fixture(scope="module")
def bag(simulated_bag):
    return simulated_bag(200)


def _cut(bag, dst, fraction):
    shutil.copytree(bag, dst)
    (mcap,) = dst.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * fraction)])
    return dst, mcap


def test_damaged_input_exit_code_is_distinct():
    assert DAMAGED_INPUT_EXIT_CODE not in (0, 1, 2, 130)


@pytest.mark.parametrize("as_file", [False, True], ids=["bag_folder", "mcap_file"])
def test_a_truncated_mcap_is_processed_as_far_as_it_is_readable(bag, tmp_path, capsys, as_file):
    assert main(["process", str(bag), "--out", str(tmp_path / "clean"), "--quiet"]) == 0
    clean = json.loads((tmp_path / "clean" / "summary.json").read_text())
    capsys.readouterr()
    folder, mcap = _cut(bag, tmp_path / "cut", 0.5)
    if as_file:
        (folder / "metadata.yaml").unlink()  # the power went before rosbag2 wrote it
    src = mcap if as_file else folder
    assert (
        main(["process", str(src), "--out", str(tmp_path / "res"), "--quiet"])
        == DAMAGED_INPUT_EXIT_CODE
    )
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = next(ln for ln in err.splitlines() if ln.startswith("wifi-lc process: damaged input"))
    assert "the rest is lost" in line and f"exit code {DAMAGED_INPUT_EXIT_CODE}" in line
    summary = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert summary["damaged_input"] in line
    if not as_file:  # metadata.yaml knows how many there were
        total = sum(t["message_count"] for t in _topics(bag))
        assert f"of {total} messages" in line
    # the first part of the run: keyframes up to the cut, fewer than the whole bag's
    assert 0.2 * clean["keyframes"] < summary["keyframes"] < 0.8 * clean["keyframes"]
    assert (tmp_path / "res" / "odometry.tum").is_file()


def _topics(bag):
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return [t for t in info["topics_with_message_count"]]


def test_nothing_readable_points_to_mcap_recover(bag, tmp_path, capsys):
    _, mcap = _cut(bag, tmp_path / "cut", 0.0)
    mcap.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 5)  # the magic, then garbage
    assert main(["process", str(mcap), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    one_line_error(capsys, "mcap recover")


@pytest.mark.parametrize(
    "garbage",
    [
        b"{{{ not: [yaml\n\x00\x01 garbage",
        b"hello\n",
        b"",
        b"rosbag2_bagfile_information: 7\n",
        b"rosbag2_bagfile_information:\n  version: [1, 2]\n",
    ],
)
def test_a_garbage_metadata_yaml_is_one_line(bag, tmp_path, capsys, garbage):
    dst = tmp_path / "b"
    shutil.copytree(bag, dst)
    (dst / "metadata.yaml").write_bytes(garbage)
    assert main(["process", str(dst), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    one_line_error(capsys, "metadata")
