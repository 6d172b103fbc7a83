"""Importing the framework runs nothing beyond registering the envs: no plotting backend is chosen."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_importing_the_plotting_modules_chooses_no_backend():
    code = ("import sys, matplotlib, vtrl.comparison, vtrl.diagnostics, vtrl.probes, vtrl.report, vtrl.touch_figure; "
            "print(matplotlib.rcParams._get_backend_or_none(), 'matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["None", "False"]
