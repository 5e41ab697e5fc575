"""The console script: --help, --version, a clear error for bad input."""
import subprocess
import sys

import pbdpomdp
from pbdpomdp.cli import main


def test_version_and_help_through_the_console_script():
    out = subprocess.run([sys.executable, "-m", "pbdpomdp", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"pbdpomdp {pbdpomdp.__version__}"
    out = subprocess.run([sys.executable, "-m", "pbdpomdp", "--help"], capture_output=True, text=True, check=True)
    assert "bench" in out.stdout


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: pbdpomdp" in capsys.readouterr().out


def test_unknown_benchmark_is_a_usage_error(capsys):
    try:
        main(["bench", "nonsense"])
    except SystemExit as exit_:
        assert exit_.code == 2
    assert "invalid choice" in capsys.readouterr().err


_LOKY_REPLACEMENT = ("A worker stopped while some jobs were given to the executor. This can be caused by a too "
                     "short worker timeout or by a memory leak.")


def test_lokys_worker_replacement_warning_is_silenced_by_the_cli(recwarn):
    import threading
    import warnings

    assert main([]) == 0
    thread = threading.Thread(target=lambda: warnings.warn(_LOKY_REPLACEMENT, UserWarning))  # loky's manager thread
    thread.start()
    thread.join()
    warnings.warn("another warning", UserWarning)
    messages = [str(w.message) for w in recwarn]
    assert "another warning" in messages and _LOKY_REPLACEMENT not in messages


def test_lokys_worker_replacement_warning_is_shown_with_verbose(recwarn):
    import warnings

    assert main(["-v"]) == 0
    warnings.warn(_LOKY_REPLACEMENT, UserWarning)
    assert _LOKY_REPLACEMENT in [str(w.message) for w in recwarn]
