"""Export the scenario's hybrid controller as self-contained C99, build it with make, and run
its demo (which steps the controller along the embedded plan on a model of the arm).

    python examples/03_export_and_run_the_c_controller.py [SCENARIO] [OUTPUT_FOLDER]
"""

import subprocess
import sys
from pathlib import Path

import forgepath as fp

ROOT = Path(__file__).resolve().parent.parent
scenario = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "scenarios" / "billet_transfer.yaml"
output = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("build") / "example_controller"

plan = fp.plan(scenario, jerk_limited=False)
exported = fp.export_c(plan, output)  # the folder must be new or empty
print(
    f"exported to {exported.directory}: "
    + ", ".join(f"{k} {v / 1024:.0f} KiB" for k, v in exported.source_bytes().items())
)
subprocess.run(["make", "-s", "-C", str(output)], check=True)
demo = subprocess.run([str(output / "demo")], check=True, capture_output=True, text=True)
print(demo.stdout.strip())
