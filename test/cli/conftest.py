"""Shared by the CLI tests: a simulated bag of the default building, made once per size."""

from pathlib import Path

import pytest

from wifi_loop_closure.cli.main import main


@pytest.fixture(scope="session")
def simulated_bag(tmp_path_factory):
    """`simulated_bag(duration_s)`: the bag of `wifi-lc simulate --seed 3` for that long,
    made on first use and shared by every test that asks for the same length."""
    made: dict[float, Path] = {}

    def make(duration_s: float) -> Path:
        if duration_s not in made:
            out = tmp_path_factory.mktemp(f"sim{duration_s:g}")
            args = ["simulate", "--out", str(out), "--seed", "3", "--duration-s", f"{duration_s:g}"]
            assert main([*args, "--quiet"]) == 0
            made[duration_s] = out / "sim"
        return made[duration_s]

    return make
