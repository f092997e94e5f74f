"""The prepared GPU check (benchmarks/gpu_check.py) runs on CPU in tiny mode, so it works when a GPU is lent.

The training paths it times (bf16 autocast, the scan backend, compile) are the library's and are
tested in tests/baselines/test_distributed_fallbacks.py; this checks the script itself.
"""

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "gpu_check.py"


def test_the_gpu_check_runs_on_cpu_in_tiny_mode(tmp_path):
    env = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "minari"), "POMDP_BENCH_CACHE": str(tmp_path / "cache")}
    report = tmp_path / "gpu.jsonl"
    args = ["--tiny", "--steps", "4", "--variants", "fp32", "bf16", "--ddp", "off", "--report", str(report)]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = report.read_text().splitlines()
    assert len(lines) == 2 and "steps/s" in out.stdout and "scan=fused" in out.stdout
