import subprocess
import sys


def run_host(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "host.cli", *argv], capture_output=True, text=True)


def test_unknown_subcommand_is_one_line_exit_2():
    r = run_host("frobnicate")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
