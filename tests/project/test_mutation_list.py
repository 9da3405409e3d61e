"""scripts/mutation's curated list stays in step with the code: every mutant's original text
occurs exactly once in its file (a refactor that moves the code fails here, not silently in a
run nobody makes), and every test it names exists."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_every_curated_mutant_still_applies():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "mutation"), "--check"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert ", 0 out of step with the code" in proc.stdout
