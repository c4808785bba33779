"""The runtime (`host`) never imports the simulator or the calibration tools; only the CLI composes them."""

import pkgutil
import subprocess
import sys
from pathlib import Path

import host

REPO = Path(__file__).resolve().parents[1]


def test_runtime_modules_do_not_import_sim_or_calibration():
    modules = [m.name for m in pkgutil.walk_packages(host.__path__, "host.") if not m.name.startswith("host.cli")]
    assert "host.loop" in modules and "host.vision.tracker" in modules and "host.link.link" in modules
    code = ("import importlib, sys\n"
            f"for name in {modules!r}:\n"
            "    importlib.import_module(name)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sim', 'calibration'))\n"
            "print(','.join(bad))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"the runtime imported: {r.stdout.strip()}"


def test_a_bench_run_does_not_load_the_simulator(tmp_path):
    """`host run --camera … --port …` fails early here (no files), but must not have imported sim."""
    code = ("import sys\nfrom host.cli import main\n"
            f"rc = main(['run', '--camera', 'x.avi', '--port', 'loop://', '--calibration', {str(tmp_path)!r}])\n"
            "print('sim' in sys.modules, rc)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.stdout.strip().splitlines()[-1] == "False 2", r.stdout + r.stderr
