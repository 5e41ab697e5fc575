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
