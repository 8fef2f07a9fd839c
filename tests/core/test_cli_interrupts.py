"""Ctrl-C anywhere in a command ends in one line, ``stella-bench: interrupted``, and exit status 130:
while the command line imports, and while compiled code runs."""

import argparse
import os
import signal
import subprocess
import sys
import time

import pytest

from stella_bench.cli.app import _run

INTERRUPTED = "stella-bench: interrupted\n"


def test_the_console_script_imports_no_heavy_library_before_its_guard():
    # What runs before the guard (the script's own imports) must be quick, so that a Ctrl-C can
    # only land inside the guard: neither the package nor the script module may load numpy.
    code = (
        "import sys, stella_bench.cli._console; print(sorted({'numpy', 'pandas', 'h5py'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("delay_s", [0.15, 0.4, 0.8, 1.2, 1.6])
def test_ctrl_c_while_the_command_line_loads_is_one_line(tmp_path, delay_s):
    # `list` spends its first second importing; SIGINT at several instants inside it.
    with open(tmp_path / "err", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "stella_bench", "list"],
            stdout=subprocess.DEVNULL,
            stderr=err,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.default_int_handler),
        )
        time.sleep(delay_s)
        os.kill(proc.pid, signal.SIGINT)
        status = proc.wait(timeout=60)
    text = (tmp_path / "err").read_text()
    if text.startswith("Fatal Python error: init_import_site"):
        # On a loaded machine the signal can come while the interpreter itself still starts (its
        # `site` module), before any of this project's code runs: CPython's own message, not ours.
        pytest.skip("SIGINT arrived before the interpreter had started")
    assert "Traceback" not in text, text
    # -SIGINT: CPython's own re-raise at exit (stella_bench.cli._console), or a signal that came after
    # the command had finished, while the interpreter shut down; a shell shows 130 for both.
    if text:
        assert status in (130, -signal.SIGINT) and text == INTERRUPTED, (status, text)
    else:  # the command had finished before the signal
        assert status in (0, -signal.SIGINT), status


def test_an_interrupt_raised_through_compiled_code_is_one_line(capsys):
    # numba's dispatcher turns a KeyboardInterrupt that arrives inside it into a SystemError whose
    # cause is the interrupt ("returned a result with an exception set").
    def command(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("<function> returned a result with an exception set") from exc

    assert _run(argparse.Namespace(func=command)) == 130
    assert capsys.readouterr().err == INTERRUPTED


def test_any_other_system_error_still_raises():
    def command(args):
        raise SystemError("a real interpreter error")

    with pytest.raises(SystemError):
        _run(argparse.Namespace(func=command))
