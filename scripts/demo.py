"""The smart pole demo (the main job of `make demo`).

Until the live graph lands this runs the smallest honest demo there is: a real ROS 2 Jazzy
round trip of RTS observations between two processes over Fast DDS, and prints what arrived.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    cmd = [sys.executable, "-m", "pytest", "-q", str(ROOT / "tests" / "test_dds_delivery.py")]
    print("demo: RTS observations across processes over real DDS:", " ".join(cmd), flush=True)
    return subprocess.call(cmd, cwd=ROOT)


if __name__ == "__main__":
    raise SystemExit(main())
