"""A signal that lands while numba compiles is held, then delivered: the command still stops as
documented (llvmlite would otherwise swallow it in a callback, and numba fail to save its cache)."""

import os
import signal
import subprocess
import sys
import time

import pytest

from khepera_s2r.compiled import _HoldSignals

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_a_signal_during_compilation_is_delivered_after_it():
    # Python's own handler, whatever the shell gave: a background job starts with SIGINT ignored
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        hold = _HoldSignals()
        hold.on_start(None)
        hold.on_start(None)                    # a kernel that compiles another
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)                       # nothing raised while held
        hold.on_end(None)
        with pytest.raises(KeyboardInterrupt):
            hold.on_end(None)
            time.sleep(0.01)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)


def test_ctrl_c_while_a_fresh_install_compiles(tmp_path):
    """An empty numba cache, as after an install: Ctrl-C in the middle of the first compilation."""
    out = tmp_path / "run"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    p = subprocess.Popen([sys.executable, "-m", "khepera_s2r.cli", "evolve", "--population", "6",
                          "--steps", "60", "--workers", "1", "--quiet", "--out", str(out)],
                         stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    while not (out / "checkpoint.json").exists() and p.poll() is None:
        time.sleep(0.01)
    time.sleep(1.0)                        # compiling: it takes seconds
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and err.strip() == "khepera-s2r: interrupted", err


def test_a_signal_wrapped_by_a_c_callback_still_stops_the_command():
    from khepera_s2r.cli import Terminated, _signal_cause
    try:
        try:
            raise Terminated
        except Terminated as t:
            raise SystemError("returned a result with an exception set") from t
    except SystemError as e:
        assert isinstance(_signal_cause(e), Terminated)
    assert _signal_cause(RuntimeError("a bug")) is None
