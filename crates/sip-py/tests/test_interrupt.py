"""Ctrl-C (SIGINT) stops a long native call, the GIL released, with `KeyboardInterrupt`: the
evaluations of a policy and of a controller, and training. Each call would run for many
minutes; the deadline is generous (a busy machine), and the call must end well inside it."""

import os
import signal
import subprocess
import sys
import time

import pytest

FIXTURES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "tests", "fixtures")

CALLS = {
    "Controller.evaluate": "sip_py.Controller('lqr').evaluate(episodes=1_000_000)",
    "Policy.evaluate": f"sip_py.Policy.load({os.path.join(FIXTURES, 'policy_swingup.json')!r}).evaluate(episodes=1_000_000)",
    "train": "sip_py.train(seed=0, max_trials=10_000_000, success_steps=10**9)",
}


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
@pytest.mark.parametrize("what", sorted(CALLS))
def test_ctrl_c_stops_a_long_native_call_with_keyboard_interrupt(what):
    # Ctrl-C's handler as an interactive Python has it: a process started in the background
    # (`nohup`, `&` in a script, some CI runners) inherits SIGINT ignored, and Python then
    # installs no handler of its own.
    code = (
        "import signal, sys, sip_py\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
        f"print('started', flush=True)\n{CALLS[what]}\nprint('finished')\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "started"
        time.sleep(1.0)  # inside the call
        assert p.poll() is None, "the call ended by itself: it cannot show the interrupt"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert "finished" not in out
    assert "KeyboardInterrupt" in err, err[-2000:]
