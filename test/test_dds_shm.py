"""wifi_loop_closure.dds_shm: Fast DDS files of dead processes go, files in use stay."""

import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st

from wifi_loop_closure.cli.main import main
from wifi_loop_closure.dds_shm import clean_stale

SEGMENT = "fastrtps_0123456789abcdef"
PORT = "fastrtps_port7000"


def _make(shm: Path, *names: str) -> None:
    for name in names:
        (shm / name).write_bytes(b"x")


def _port_files(port: str) -> tuple[str, str, str]:
    return port, f"{port}_el", f"sem.{port}_mutex"


def test_files_without_a_live_lock_holder_are_removed(tmp_path):
    _make(tmp_path, SEGMENT, f"{SEGMENT}_el", *_port_files(PORT))
    result = clean_stale(tmp_path)
    assert os.listdir(tmp_path) == []
    assert result.stale_objects == 2
    assert result.in_use == 0


def test_files_a_process_holds_stay(tmp_path):
    _make(tmp_path, *_port_files(PORT), SEGMENT, f"{SEGMENT}_sl")
    holder = os.open(tmp_path / f"{PORT}_el", os.O_RDONLY)
    fcntl.flock(holder, fcntl.LOCK_SH)  # how Fast DDS's live users hold a port
    try:
        result = clean_stale(tmp_path)
    finally:
        os.close(holder)
    assert sorted(os.listdir(tmp_path)) == sorted(_port_files(PORT))
    assert result.in_use == 1 and result.stale_objects == 1


def test_a_lock_held_by_another_live_process_is_respected(tmp_path):
    _make(tmp_path, SEGMENT, f"{SEGMENT}_el")
    code = (
        "import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDONLY); "
        "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); sys.stdin.read()"
    )
    with subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path / f"{SEGMENT}_el")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    ) as holder:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        assert clean_stale(tmp_path).in_use == 1
        assert (tmp_path / SEGMENT).exists()
        holder.communicate("")  # the holder exits: now it is a dead process's file
    assert clean_stale(tmp_path).stale_objects == 1
    assert os.listdir(tmp_path) == []


def test_other_files_are_never_touched(tmp_path):
    others = ["lttng-ust-wait-6", "sem.7co2Ba", "fastrtps_short_el", "fastrtps_port123456_el"]
    _make(tmp_path, *others)
    assert clean_stale(tmp_path).removed == []
    assert sorted(os.listdir(tmp_path)) == sorted(others)


@given(st.lists(st.text(alphabet="abcdefs_0123456789portl.", min_size=1, max_size=30), max_size=8))
def test_only_what_a_lock_file_names_goes(tmp_path_factory, names):
    shm = tmp_path_factory.mktemp("shm")
    _make(shm, *{n for n in names if n not in (".", "..")})
    before = set(os.listdir(shm))
    removed = set(clean_stale(shm).removed)
    assert removed <= before
    for name in removed:
        if not name.endswith(("_el", "_sl")):
            base = name.removeprefix("sem.").removesuffix("_mutex")
            assert f"{base}_el" in removed or f"{base}_sl" in removed


def test_missing_directory_is_nothing_to_clean(tmp_path):
    assert clean_stale(tmp_path / "absent").removed == []


def test_cli_reports_what_it_removed(tmp_path, capsys):
    _make(tmp_path, *_port_files(PORT))
    assert main(["dds-clean", "--dir", str(tmp_path), "--unused-older-than", "-1"]) == 0
    assert "1 stale segments/ports removed (3 files), 0 in use" in capsys.readouterr().out


def _age(shm: Path, names: tuple[str, ...], seconds: float) -> None:
    t = time.time() - seconds
    for name in names:
        os.utime(shm / name, (t, t))


def test_old_ports_and_segments_without_a_lock_file_go_when_asked(tmp_path):
    old_port, fresh_port = _port_files("fastrtps_port11661"), _port_files("fastrtps_port12161")
    old_port, fresh_port = old_port[:1] + old_port[2:], fresh_port[:1] + fresh_port[2:]  # no _el
    orphan_mutex = ("sem.fastrtps_port7005_mutex",)
    _make(tmp_path, *old_port, *fresh_port, *orphan_mutex, SEGMENT)
    _age(tmp_path, old_port + orphan_mutex + (SEGMENT,), 120.0)
    assert clean_stale(tmp_path).removed == []  # by default only what a lock file names
    result = clean_stale(tmp_path, unused_older_than_s=60.0)
    assert sorted(os.listdir(tmp_path)) == sorted(fresh_port)
    assert result.unused == 3 and result.stale_objects == 3


def test_an_old_port_with_a_held_lock_file_stays(tmp_path):
    _make(tmp_path, *_port_files(PORT))
    _age(tmp_path, _port_files(PORT), 3600.0)
    holder = os.open(tmp_path / f"{PORT}_el", os.O_RDONLY)
    fcntl.flock(holder, fcntl.LOCK_SH)
    try:
        result = clean_stale(tmp_path, unused_older_than_s=0.0)
    finally:
        os.close(holder)
    assert sorted(os.listdir(tmp_path)) == sorted(_port_files(PORT)) and result.in_use == 1
