#!/usr/bin/env bash
# The test command: Rust unit + integration tests, then the Python interop tests against the
# real readers and writers (h5py, robomimic, pyarrow, polars, pandas, OpenCV, jsonschema) and
# reference numerics (scipy, scikit-learn). The report's rendering test uses Debian's chromium
# when installed (required when MOMO_REQUIRE_BROWSER=1, as in CI; skipped otherwise).
# Creates the Python venv (.venv, or $MOMO_VENV) on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${MOMO_VENV:-.venv}"
req=tests/python/requirements.txt
stamp="$venv/.momo-requirements"
if [ ! -x "$venv/bin/python" ] || ! cmp -s "$req" "$stamp"; then
  echo "== setting up $venv (Python test peers)"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
  # robomimic without its dependencies (torch, …): the tests give it a torch stand-in, see
  # tests/python/torch_stub/torch/__init__.py.
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps robomimic==0.3.0
  cp "$req" "$stamp"
fi
# The real LeRobot (with torch, ~8 min to install the first time) and robomimic's training loop
# run in a venv of their own, kept under ~/.cache between runs (recreated when missing).
lerobot_venv="${MOMO_LEROBOT_VENV:-$HOME/.cache/momo-data/lerobot-0.4.4}"
lreq=tests/python/requirements-lerobot.txt
if [ ! -x "$lerobot_venv/bin/python" ] || ! cmp -s "$lreq" "$lerobot_venv/.momo-requirements"; then
  echo "== setting up $lerobot_venv (lerobot 0.4.4 + torch, for test_lerobot.py)"
  python3 -m venv "$lerobot_venv"
  "$lerobot_venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$lreq"
  "$lerobot_venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps robomimic==0.3.0
  cp "$lreq" "$lerobot_venv/.momo-requirements"
fi
export MOMO_LEROBOT_PYTHON="$lerobot_venv/bin/python"
# The current LeRobot (0.6.1, which needs Python >= 3.12) in a second cached venv: test_lerobot.py
# runs its interop tests against both versions. Python 3.12 is python3.12 on PATH, or pyenv's.
lerobot06_venv="${MOMO_LEROBOT06_VENV:-$HOME/.cache/momo-data/lerobot-0.6.1}"
l6req=tests/python/requirements-lerobot06.txt
if [ ! -x "$lerobot06_venv/bin/python" ] || ! cmp -s "$l6req" "$lerobot06_venv/.momo-requirements"; then
  # (pyenv's shim for python3.12 exists even when 3.12 is not an active version: try each)
  py312=""
  for c in python3.12 "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12; do
    if "$c" -c 'import sys, venv; assert sys.version_info >= (3, 12)' >/dev/null 2>&1; then py312=$c; break; fi
  done
  if [ -n "$py312" ]; then
    echo "== setting up $lerobot06_venv (lerobot 0.6.1 + torch on $py312, for test_lerobot.py)"
    rm -rf "$lerobot06_venv"
    "$py312" -m venv "$lerobot06_venv"
    "$lerobot06_venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$l6req"
    cp "$l6req" "$lerobot06_venv/.momo-requirements"
  else
    echo "== no Python 3.12 (python3.12 or pyenv's): test_lerobot.py skips lerobot 0.6.1 (fails if MOMO_REQUIRE_LEROBOT=1)"
  fi
fi
if [ -x "$lerobot06_venv/bin/python" ]; then
  export MOMO_LEROBOT06_PYTHON="$lerobot06_venv/bin/python"
  # MoMo's LeRobot plugin (and momo_torch) from this checkout, for test_lerobot_plugin.py:
  # installed editable on every run, so the cached venv always runs this tree's code
  "$MOMO_LEROBOT06_PYTHON" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
    -e trainers/momo -e trainers/momo/lerobot_plugin
fi
# The binary the Python tests run: where cargo puts it, CARGO_TARGET_DIR honoured.
target="${CARGO_TARGET_DIR:-$PWD/target}"
case "$target" in /*) ;; *) target="$PWD/$target" ;; esac
bin="$target/release/momo-data"
echo "== cargo test"
cargo test --release
echo "== python interop tests"
MOMO_BIN="$bin" "$venv/bin/python" -m pytest -q tests/python
# The MoMo model (trainers/momo): its own tests need torch, so they run in the LeRobot venv
# (torch, numpy, h5py, pyarrow, safetensors, pytest), through the same binary.
echo "== MoMo model tests (trainers/momo/tests)"
MOMO_BIN="$bin" MOMO_PYTHON="$lerobot_venv/bin/python" \
  "$lerobot_venv/bin/python" -m pytest -q -p no:cacheprovider trainers/momo/tests
