#!/usr/bin/env bash
# Loop latency of `sip deploy` against `sip rig` over a pty in real time (issue 6):
# 10 s at 50 Hz and 10 s at 1 kHz, LQR. Prints the host's and the rig's JSON summaries.
#   benches/hil_latency.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-10}
cargo build --release --quiet --bin sip
sip=target/release/sip
for rate in 50 1000; do
  out=$(mktemp)
  "$sip" rig --pty --rate "$rate" --duration "$((secs + 5))" > "$out" &
  rig=$!
  for _ in $(seq 50); do [ -s "$out" ] && break; sleep 0.1; done
  pty=$(head -1 "$out" | cut -d' ' -f2)
  echo "== $rate Hz, $secs s"
  echo -n "host: "; "$sip" deploy --port "$pty" --controller lqr --rate "$rate" --duration "$secs" | tail -1
  wait "$rig"
  echo -n "rig:  "; tail -1 "$out"
  rm -f "$out"
done
