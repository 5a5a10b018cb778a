"""Interrupts: SIGINT and SIGTERM end a command with status 130 and one line that says how to continue."""

import os
import signal
import threading
import time

import pytest

from morphopack.workflows.cli import main
from morphopack.workflows.runtime import checkpoint as ck
from morphopack.workflows.runtime.interrupts import is_interrupt, terminate_as_interrupt


def _numba_style_error():
    """A SystemError raised while a KeyboardInterrupt propagates, as numba's dispatcher reports it."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError("CPUDispatcher(<function advance>) returned a result with an exception set")
    except SystemError as error:
        return error


def test_interrupt_recognised_through_a_dispatcher_system_error():
    assert is_interrupt(KeyboardInterrupt())
    assert is_interrupt(_numba_style_error())
    assert not is_interrupt(SystemError("a real bug"))
    assert not is_interrupt(ValueError("x"))


def test_sigterm_raises_keyboard_interrupt_inside_the_block_only():
    previous = signal.getsignal(signal.SIGTERM)
    with terminate_as_interrupt():
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
            time.sleep(1)
    assert signal.getsignal(signal.SIGTERM) is previous


def _signal_when(path, sig, deadline=60.0):
    """A thread that sends ``sig`` to this process as soon as ``path`` exists."""
    def watch():
        end = time.monotonic() + deadline
        while not path.exists() and time.monotonic() < end:
            time.sleep(0.01)
        os.kill(os.getpid(), sig)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_mid_run_exits_130_with_the_resume_command(tmp_path, capsys, sig):
    out = tmp_path / "run"
    # a process started in the background by a non-interactive shell (nohup, ``&``) inherits SIGINT
    # ignored, and Python keeps it so: give it Python's usual handler, as an interactive start has
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        watcher = _signal_when(out / ck.FILENAME, sig)
        status = main(["generate", "--density", "0.5", "--cells", "4", "--sweeps", "1e6", "--no-progress",
                       "--checkpoint-every", "0.05", "-o", str(out)])
        watcher.join()
    finally:
        signal.signal(signal.SIGINT, previous)
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 130, lines
    assert len(lines) == 1 and lines[0].startswith(f"morphopack: interrupted by {sig.name}: "), lines
    assert f"continue with `morphopack generate --resume {out}`" in lines[0]
    assert {p.name for p in out.iterdir()} == {ck.FILENAME}  # no partial output, no lock, no snapshot left


def test_interrupt_before_any_checkpoint_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "new" / "run"
    watcher = _signal_when(out, signal.SIGTERM)  # created once the handler is in place
    status = main(["generate", "--density", "0.5", "--cells", "4", "--sweeps", "1e6", "--no-progress",
                   "--no-checkpoint", "-o", str(out)])
    watcher.join()
    assert status == 130
    assert "nothing to continue from" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()  # the folders it created are gone
