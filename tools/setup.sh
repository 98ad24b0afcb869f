#!/usr/bin/env bash
# One-command set-up on a machine without ROS: venv + ROS 2 Jazzy wheels + colcon build.
# Idempotent and quick when nothing changed (stamps keyed on the inputs' hashes).
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD

PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup: the ROS 2 Jazzy wheels on PyPI are built for CPython 3.11; $PYTHON is $("$PYTHON" -V 2>&1)." >&2
  echo "setup: set PYTHON=/path/to/python3.11 and run again." >&2
  exit 1
fi

# pip on these machines is configured with find-links folders that may not exist; their warnings
# are noise, real errors still show.
quiet_pip() { "$@" 2>&1 | { grep -v "^WARNING: Location 'file://" || true; }; return "${PIPESTATUS[0]}"; }

if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PYTHON" -m venv .venv
fi

req_hash=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ "$(cat .venv/.requirements.sha256 2>/dev/null || true)" != "$req_hash" ]; then
  echo "setup: installing requirements.txt into .venv"
  quiet_pip .venv/bin/python -m pip install -q --upgrade pip
  quiet_pip .venv/bin/python -m pip install -q -r requirements.txt
  # The wheels' CMake exports name their builder's Python and numpy include dirs: see the script.
  .venv/bin/python tools/fix_wheel_cmake_paths.py
  echo "$req_hash" > .venv/.requirements.sha256
fi

# Rebuild when anything colcon turns into install/ changes. Python sources are symlinked
# (--symlink-install), so editing them needs no rebuild; new files in config/ or launch/ do.
build_hash=$( { cat requirements.txt package.xml setup.py setup.cfg pyproject.toml; ls config launch resource 2>/dev/null;
               find msg_defs -type f | sort | xargs cat; } | sha256sum | cut -d' ' -f1)
if [ ! -f install/setup.bash ] || [ "$(cat install/.build.sha256 2>/dev/null || true)" != "$build_hash" ]; then
  echo "setup: colcon build (wifi_loop_closure_msgs, wifi_loop_closure)"
  mkdir -p log
  (
    # shellcheck disable=SC1091
    . .venv/bin/activate
    export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"
    # colcon does not descend into a package's sub-folders: msg_defs must be named.
    colcon --log-base log build --base-paths "$REPO" "$REPO/msg_defs" --symlink-install \
      --event-handlers console_cohesion- summary+ >/dev/null 2>log/colcon-build.err \
      || { cat log/colcon-build.err >&2; tail -50 log/latest_build/*/stdout_stderr.log >&2 || true; exit 1; }
  )
  echo "$build_hash" > install/.build.sha256
fi
# The candidate search's compiled pass (core/postings.py) goes into numba's on-disk cache now,
# whenever that file changed, so that the first node or test of a checkout loads it (~1 s)
# instead of compiling it (2-5 s, more under load).
kernel_hash=$(cat .venv/.requirements.sha256 wifi_loop_closure/core/postings.py | sha256sum | cut -d' ' -f1)
if [ "$(cat install/.postings.sha256 2>/dev/null || true)" != "$kernel_hash" ]; then
  echo "setup: compiling the candidate search (core/postings.py, numba)"
  (
    # shellcheck disable=SC1091
    . tools/env.sh
    python -c 'from wifi_loop_closure.core.postings import compiled_pass; compiled_pass()'
  ) || { echo "setup: compiling core/postings.py failed" >&2; exit 1; }
  echo "$kernel_hash" > install/.postings.sha256
fi
echo "setup: ready (. tools/env.sh to use it in a shell)"
