"""Run every benchmark and print `name: value unit` lines (figures, not pass/fail)."""
from __future__ import annotations

import importlib
import sys
import traceback

MODULES = ["benchmarks.bench_sim", "benchmarks.bench_bridge", "benchmarks.bench_motion", "benchmarks.bench_retarget", "benchmarks.bench_tracker", "benchmarks.bench_generator", "benchmarks.bench_main_job", "benchmarks.bench_realtime", "benchmarks.bench_hw_bridge"]


def main() -> int:
    failed = 0
    for name in MODULES:
        try:
            rows = importlib.import_module(name).run()
        except Exception:  # noqa: BLE001 - report and go on with the others
            failed += 1
            print(f"# {name} failed:\n" + traceback.format_exc(), file=sys.stderr)
            continue
        for key, value, unit in rows:
            print(f"{key}: {value:.4g} {unit}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
