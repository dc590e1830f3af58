"""Import time of the config layer against the libraries the issue proposed (pydantic, pint).

Each case runs in a fresh interpreter and times its own statements (interpreter start-up excluded);
prints min and median over ``--repeats`` as a markdown table (docs/configs.md). pint is not a
dependency: install it somewhere and put it on PYTHONPATH to time it (``pip install --target DIR pint``);
a case whose import fails is reported as such.

    python bench/config_import_time.py [--repeats 7]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

CASES = {
    "yaml": "import yaml",
    "maniskill_tooluse (package)": "import maniskill_tooluse",
    "maniskill_tooluse.config": "import maniskill_tooluse.config",
    "pydantic": "import pydantic",
    "pydantic + one model": "import pydantic\nclass A(pydantic.BaseModel):\n    x: float\n    y: int\nA(x=1.0, y=2)",
    "pint": "import pint",
    "pint + UnitRegistry() + one parse": "import pint\nu = pint.UnitRegistry()\nu.Quantity('3 mm').to('m')",
    "pint + cached UnitRegistry + one parse":
        "import pint\nu = pint.UnitRegistry(cache_folder=':auto:')\nu.Quantity('3 mm').to('m')",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    print("| what is imported | min (ms) | median (ms) |\n| --- | ---: | ---: |")
    for name, code in CASES.items():
        src = f"import time\nt = time.perf_counter()\n{code}\nprint((time.perf_counter() - t) * 1e3)"
        ts = []
        for _ in range(args.repeats):
            r = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, env=dict(os.environ))
            if r.returncode:
                break
            ts.append(float(r.stdout))
        print(f"| {name} | {min(ts):.1f} | {statistics.median(ts):.1f} |" if ts else f"| {name} | not installed | |")


if __name__ == "__main__":
    main()
