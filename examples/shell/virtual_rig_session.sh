#!/usr/bin/env bash
# A session with the virtual rig (the firmware on a simulated board) over a pseudo-terminal:
# the host loop with a trained policy, then the board running the policy itself (standalone)
# recorded by `sip monitor`.
#
#   examples/shell/virtual_rig_session.sh [policy.json]     # `sip` on the PATH (cargo install --path .)
#
# SIP_EXAMPLE_QUICK=1 shortens the runs (the tests do). Writes deploy.csv, monitor.csv and
# monitor.svg into $SIP_EXAMPLE_OUT (default: the current directory).
set -euo pipefail
SIP=${SIP:-sip}
out=${SIP_EXAMPLE_OUT:-.}
seconds=20
[ -n "${SIP_EXAMPLE_QUICK:-}" ] && seconds=3
policy=${1:-}
if [ -z "$policy" ]; then
  "$SIP" train --preset nominal --seed 0 --out "$out/run" >/dev/null
  policy="$out/run/policy.json"
fi

# 1. Link mode: the rig samples at 50 Hz in real time; the host runs the policy.
coproc RIG { "$SIP" rig --pty --duration $((seconds + 5)); }
rig_pid=$RIG_PID
read -r line <&"${RIG[0]}"
pty=${line#PTY }
"$SIP" deploy --port "$pty" --weights "$policy" --duration "$seconds" --log "$out/deploy.csv" | tail -1
wait "$rig_pid" 2>/dev/null || true

# 2. Standalone: the board runs the policy; the host only records.
coproc BOARD { "$SIP" rig --pty --standalone-weights "$policy" --duration $((seconds + 5)) --tap 0.4 --tap-time 1; }
board_pid=$BOARD_PID
read -r line <&"${BOARD[0]}"
pty=${line#PTY }
"$SIP" monitor --port "$pty" --duration "$seconds" --log "$out/monitor.csv" --plot "$out/monitor.svg" | tail -1
wait "$board_pid" 2>/dev/null || true
