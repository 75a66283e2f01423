#!/usr/bin/env bash
# The test command (README "Quick start"): installs what it needs on a fresh machine and runs
# every Rust and Python test. Every suite runs whatever an earlier one did; the last line is
# always `total: N passed, N failed, N skipped` (over every runner), and the exit status is 0
# only when nothing failed.
#
#   Rust:   cargo test --workspace (all crates except the Python binding, every test binary
#           even after a failure), plus the no_std builds and the check that no file of a crate
#           is in an import circle (scripts/import_cycles.py); GNU Octave and Xvfb from Debian's
#           packages (when root) so that the MATLAB export and the render window are exercised
#   Python: a virtual environment in .venv with maturin, numpy, gymnasium, pytest (and the
#           test-only packages in crates/sip-py/requirements-test.txt, Ray and
#           Stable-Baselines3 with PyTorch among them), the sip_py package built
#           and installed from crates/sip-py, then pytest on its suite; the documentation site.
set -uo pipefail
cd "$(dirname "$0")/.."

log=$(mktemp)
trap 'rm -f "$log"' EXIT
# Steps that are not test runners (installs, builds) and failed: each counts as one failure.
broken=0
step() {
  # step NAME CMD...: run CMD; a failure is counted and reported, and the run goes on.
  local name=$1
  shift
  if ! "$@"; then
    echo "FAILED step: $name"
    broken=$((broken + 1))
  fi
}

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
# sip-py is a Python extension module: its tests are the pytest suite below. --no-fail-fast:
# every test binary runs even when an earlier one failed.
cargo test --workspace --exclude sip-py --locked --no-fail-fast 2>&1 | tee -a "$log"
rust_status=${PIPESTATUS[0]}
if [ "$rust_status" != 0 ] && ! grep -qE '^test result: FAILED' "$log"; then
  # cargo failed without a failing test (a build error): count it.
  echo "FAILED step: cargo test (exit $rust_status)"
  broken=$((broken + 1))
fi

echo "== no_std builds"
for crate in $(scripts/no-std-crates.sh); do
  step "no_std build of $crate" cargo build --locked -p "$crate" --no-default-features
done
echo "== import circles between the files of each crate"
step "the import-circle check's self-test" "${PYTHON:-python3}" scripts/import_cycles.py --self-test
step "no import circle between files" "${PYTHON:-python3}" scripts/import_cycles.py
# The example board (outside the workspace) needs the Cortex-M4F target; build it where that is
# installed (`rustup target add thumbv7em-none-eabihf`).
if rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf; then
  echo "== firmware for the STM32F411 example board"
  step "example board firmware" sh -c 'cd examples/firmware-stm32f411 && cargo build --locked --release && cargo build --locked --release --features standalone'
else
  echo "NOTE: the thumbv7em-none-eabihf target is not installed: the example board's firmware was not built"
fi

# pytest_run NAME ARGS...: pytest on the Python suite; a run that ends without its summary
# line (a crash) or fails without naming a failed test counts as a failed step.
pytest_run() {
  local name=$1
  shift
  local out
  out=$(mktemp)
  (cd crates/sip-py && SIP_REQUIRE_RAY=1 SIP_REQUIRE_SB3=1 SIP_BIN="$PWD/../../target/debug/sip" ../../.venv/bin/python -m pytest -q -rs "$@") 2>&1 | tee "$out"
  local status=${PIPESTATUS[0]}
  cat "$out" >>"$log"
  if [ "$status" != 0 ] && ! grep -qE '^[0-9]+ failed|, [0-9]+ failed' "$out"; then
    echo "FAILED step: pytest, $name (exit $status)" | tee -a "$log"
  fi
  rm -f "$out"
}

python_suite() {
  local PY=${PYTHON:-python3}
  if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv || return 1
  fi
  .venv/bin/python -m pip install --quiet --upgrade pip || return 1
  .venv/bin/python -m pip install --quiet -r crates/sip-py/requirements-test.txt || return 1
  # One abi3 wheel (every CPython >= 3.9), installed into .venv for the suite and into a fresh
  # virtual environment, with no Rust toolchain on PATH, for the smoke test.
  rm -rf target/wheels
  .venv/bin/python -m maturin build --quiet --release -m crates/sip-py/Cargo.toml -o target/wheels || return 1
  local wheel
  wheel=$(ls target/wheels/sip_py-*-abi3-*.whl) || return 1
  .venv/bin/python -m pip install --quiet --force-reinstall --no-deps "$wheel" || return 1
  echo "== the wheel in a fresh environment without Rust"
  rm -rf target/wheel-venv
  "$PY" -m venv target/wheel-venv || return 1
  env PATH=/usr/bin:/bin target/wheel-venv/bin/python -m pip install --quiet "$wheel" || return 1
  env PATH=/usr/bin:/bin target/wheel-venv/bin/python crates/sip-py/tests/smoke.py | tee -a "$log"
  [ "${PIPESTATUS[0]}" = 0 ] || echo "FAILED step: wheel smoke test" | tee -a "$log"
  # The suite compares against the `sip` binary that `cargo test` built above; Ray and
  # Stable-Baselines3 are installed (requirements-test.txt), so their tests must run. The SB3
  # tests run in a process of their own: PyTorch's triton, loaded once the render tests have
  # opened a window under Xvfb (Mesa's LLVM in the process), crashes the interpreter.
  pytest_run "the suite" --ignore=tests/test_sb3.py tests
  pytest_run "the Stable-Baselines3 tests" tests/test_sb3.py
  echo "== documentation site (mkdocs --strict: a broken link or API reference fails)"
  NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet || { echo "FAILED step: mkdocs" | tee -a "$log"; }
  return 0
}

if [ -d crates/sip-py ]; then
  echo "== Python tests"
  step "Python environment and suite" python_suite
fi

# One closing line over every runner: the sum of cargo's and pytest's counts, and the steps
# that failed outside them.
count() { grep -Eo "[0-9]+ $1" "$log" | awk '{s += $1} END {print s + 0}'; }
passed=$(count passed)
failed=$(count failed)
skipped=$(( $(count ignored) + $(count skipped) ))
steps=$(( broken + $(grep -c '^FAILED step' "$log") ))
failed=$((failed + steps))
echo "total: ${passed} passed, ${failed} failed, ${skipped} skipped"
[ "$failed" = 0 ]
