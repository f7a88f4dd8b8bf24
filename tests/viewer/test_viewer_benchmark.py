"""benchmarks/viewer.py runs end to end at a reduced size (server side only) and writes its JSON."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_viewer_benchmark_small(tmp_path):
    out = tmp_path / "viewer.json"
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "viewer.py"), "--particles", "300", "--frames", "20",
                        "--seeks", "5", "--no-browser", "--out", str(out)], capture_output=True, text=True,
                       env=dict(os.environ, OMP_WAIT_POLICY="PASSIVE"), cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["particles"] == 300 and result["server"]["bytes_per_frame"] == 2 * 300 * 9
    assert result["server"]["show_sequential_ms"]["p95"] >= result["server"]["show_sequential_ms"]["p50"]
