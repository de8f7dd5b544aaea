"""Regenerate the stored plans that test/planner/test_stored_plans.py compares against.

Run only when a change is *meant* to alter plans (and say so in the commit), or on a machine that has none:
    .venv/bin/python test/data/stored_plans/make_stored_plans.py [--reference]
It writes ``machines/<machine key>/`` (``stored_cases.machine_key``: the plans' last bits depend on the CPU);
``--reference`` also writes the top-level files, which other machines are compared with to a tolerance.
Each case is planned in a fresh process-independent way (no state carries over between cases);
the JSON keeps every float with repr(), which round-trips exactly.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT))

from stored_cases import CASES, MACHINES, machine_key, run_case  # noqa: E402


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = MACHINES / machine_key()
    folder.mkdir(parents=True, exist_ok=True)
    print(f"machine {machine_key()}", flush=True)
    for name in CASES:
        res = run_case(name)
        out = {"status": res["status"], "x_m": res["x_m"], "y_m": res["y_m"], "schedule": res["schedule"],
               "min_throughput_bits_per_hz": res["min_throughput_bits_per_hz"]}
        (folder / f"{name}.json").write_text(json.dumps(out))
        if "--reference" in argv:
            (HERE / f"{name}.json").write_text(json.dumps(out))
        print(f"{name}: {res['status']} {res['min_throughput_bits_per_hz']!r}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
