#!/usr/bin/env bash
# The test command (README "Quick start"): installs what it needs on a fresh machine and runs
# every Rust and Python test.
#
#   Rust:   cargo test --workspace (all crates except the Python binding), plus the no_std builds;
#           GNU Octave from Debian's packages (when root) so that the MATLAB export is run
#   Python: a virtual environment in .venv with maturin, numpy, gymnasium, pytest (and the
#           test-only packages in crates/sip-py/requirements-test.txt), the sip_py package built
#           and installed from crates/sip-py, then pytest on its suite.
set -euo pipefail
cd "$(dirname "$0")/.."

log=$(mktemp)
trap 'rm -f "$log"' EXIT

echo "== GNU Octave (the MATLAB export is run in it) and Xvfb (a real window for render_mode=human)"
missing=""
command -v octave-cli >/dev/null 2>&1 || missing="$missing octave"
command -v Xvfb >/dev/null 2>&1 || missing="$missing xvfb"
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    # shellcheck disable=SC2086
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing) \
      >/dev/null 2>&1 || echo "could not install$missing from Debian's packages"
  else
    echo "not installed and this user cannot install them:$missing"
  fi
fi
if command -v Xvfb >/dev/null 2>&1; then
  # pygame and moviepy come with requirements-test.txt: the rendering tests must run.
  export SIP_REQUIRE_RENDER=1
else
  echo "NOTE: without Xvfb the human-mode rendering test reports that it did not run"
fi
if command -v octave-cli >/dev/null 2>&1; then
  export SIP_REQUIRE_OCTAVE=1
else
  echo "NOTE: without GNU Octave the MATLAB export test reports that it did not run"
fi

echo "== Rust tests"
# sip-py is a Python extension module: its tests are the pytest suite below.
cargo test --workspace --exclude sip-py --locked 2>&1 | tee "$log"

echo "== no_std builds"
for crate in $(scripts/no-std-crates.sh); do
  cargo build --locked -p "$crate" --no-default-features
done
# The example board (outside the workspace) needs the Cortex-M4F target; build it where that is
# installed (`rustup target add thumbv7em-none-eabihf`).
if rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf; then
  echo "== firmware for the STM32F411 example board"
  (cd examples/firmware-stm32f411 && cargo build --locked --release && cargo build --locked --release --features standalone)
else
  echo "NOTE: the thumbv7em-none-eabihf target is not installed: the example board's firmware was not built"
fi

if [ -d crates/sip-py ]; then
  echo "== Python tests"
  PY=${PYTHON:-python3}
  if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
  fi
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -r crates/sip-py/requirements-test.txt
  # One abi3 wheel (every CPython >= 3.9), installed into .venv for the suite and into a fresh
  # virtual environment, with no Rust toolchain on PATH, for the smoke test.
  rm -rf target/wheels
  .venv/bin/python -m maturin build --quiet --release -m crates/sip-py/Cargo.toml -o target/wheels
  wheel=$(ls target/wheels/sip_py-*-abi3-*.whl)
  .venv/bin/python -m pip install --quiet --force-reinstall --no-deps "$wheel"
  echo "== the wheel in a fresh environment without Rust"
  rm -rf target/wheel-venv
  "$PY" -m venv target/wheel-venv
  env PATH=/usr/bin:/bin target/wheel-venv/bin/python -m pip install --quiet "$wheel"
  env PATH=/usr/bin:/bin target/wheel-venv/bin/python crates/sip-py/tests/smoke.py | tee -a "$log"
  # The suite compares against the `sip` binary that `cargo test` built above; Ray is installed
  # (requirements-test.txt), so its tests must run.
  (cd crates/sip-py && SIP_REQUIRE_RAY=1 SIP_BIN="$PWD/../../target/debug/sip" ../../.venv/bin/python -m pytest -q tests) 2>&1 | tee -a "$log"
  echo "== documentation site (mkdocs --strict: a broken link or API reference fails)"
  NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet
fi

# One closing line over every runner: the sum of cargo's and pytest's counts.
passed=$(grep -Eo '[0-9]+ passed' "$log" | awk '{s += $1} END {print s + 0}')
failed=$(grep -Eo '[0-9]+ failed' "$log" | awk '{s += $1} END {print s + 0}')
echo "total: ${passed:-0} passed, ${failed:-0} failed"
