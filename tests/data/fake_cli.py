"""`pomdp-bench` with the fake test env registered, for tests that run the command in a subprocess."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gymnasium

if "FakeCorridor-v0" not in gymnasium.registry:
    gymnasium.register("FakeCorridor-v0", entry_point="data_fakes:FakeCorridorEnv")

from pomdp_plan_bench.cli import main

main()
