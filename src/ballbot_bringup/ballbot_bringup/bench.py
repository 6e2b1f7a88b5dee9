"""Runner of ``./ballbot bench``: bench/NAME.py -> bench/results/NAME.json.

Each benchmark module defines ``run(quick: bool = False) -> list[dict]`` returning
records with ``metric, value, unit, target, better`` (and optionally ``note``); the
runner adds ``meets``, the machine, the date and the command, prints a table and
writes the JSON.
"""

from __future__ import annotations

import datetime as _dt
import importlib.util
import inspect
import json
import math
import os
import platform
import sys
from pathlib import Path


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def meets(value: float, target: float | None, better: str) -> bool | None:
    if target is None or value is None or not math.isfinite(value):
        return None
    return value <= target if better == "lower" else value >= target


def available(root: Path) -> list[str]:
    return sorted(p.stem for p in (root / "bench").glob("*.py") if not p.stem.startswith("_"))


def run_one(root: Path, name: str, quick: bool = False, minutes: float | None = None) -> dict:
    path = root / "bench" / f"{name}.py"
    if not path.exists():
        raise FileNotFoundError(f"no benchmark '{name}' (available: {', '.join(available(root))})")
    spec = importlib.util.spec_from_file_location(f"ballbot_bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
        if minutes is not None:
            if "minutes" not in inspect.signature(module.run).parameters:
                raise ValueError(f"benchmark {name} takes no --minutes")
            records = module.run(quick=quick, minutes=minutes)
        else:
            records = module.run(quick=quick)
    finally:
        sys.path.remove(str(path.parent))
    command = (f"./ballbot bench {name}" + (" --quick" if quick else "")
               + (f" --minutes {minutes:g}" if minutes is not None else ""))
    results = []
    for r in records:
        for key in ("metric", "value", "unit", "better"):
            if key not in r:
                raise ValueError(f"benchmark {name}: record without '{key}': {r}")
        target = r.get("target")
        results.append({**r, "target": target, "meets": meets(r["value"], target, r["better"]),
                        "command": r.get("command", command)})
    return {"benchmark": name, "machine": machine_description(),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "quick": quick, "results": results}


def print_table(report: dict) -> None:
    print(f"\n{report['benchmark']}  ({report['machine']}, {report['date']})")
    print(f"{'metric':58s} {'value':>12s} {'unit':6s} {'target':>10s}  meets")
    for r in report["results"]:
        target = "-" if r["target"] is None else f"{r['target']:.4g}"
        flag = {True: "yes", False: "NO", None: "-"}[r["meets"]]
        print(f"{r['metric']:58s} {r['value']:12.5g} {r['unit']:6s} {target:>10s}  {flag}")


def main(root: Path, names: list[str], quick: bool = False, minutes: float | None = None) -> int:
    names = names or available(root)
    if not names:
        print("ballbot bench: no benchmarks under bench/", file=sys.stderr)
        return 1
    out_dir = root / "bench" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in names:
        try:
            report = run_one(root, name, quick=quick, minutes=minutes)
        except (FileNotFoundError, ValueError) as exc:
            print(f"ballbot bench: {exc}", file=sys.stderr)
            return 1
        print_table(report)
        target = out_dir / (f"{name}.quick.json" if quick else f"{name}.json")
        if minutes is not None:
            target = target.with_name(f"{name}.{minutes:g}min.json")
        target.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {target.relative_to(root)}")
    return 0
