"""Regression check of `simulate --plant full`: this tree's outputs against another revision's.

Runs ``python -m gcs.cli simulate --experiment N --plant full`` for N = 1..4 in this tree and in a
clean export of ``--base`` (default ``main``, via ``git archive``), then compares every run's
summary.json metrics and events and every CSV column, except ``alloc_solve_us`` (the allocator's
wall time, a diagnostic that differs between any two runs).

The check passes when every number matches within ``--rtol`` (default 1e-9) and every text cell,
event and status is identical. A number's difference is taken relative to its magnitude plus a floor:
the largest magnitude in its CSV column, at least 1 in the column's unit (1 for the metrics), so that
values crossing zero are held to the round-off of the terms they come from, as in
tests/unit/test_reference_runs.py. An algebraically equal refactor passes; a change of behaviour does not.

    python bench/compare_full.py                    # -> bench/results/compare_full.json
    python bench/compare_full.py --base HEAD~3 --rtol 1e-6
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IGNORED_COLUMNS = {"alloc_solve_us"}  # wall time of each allocation: never the same twice


def simulate(tree: Path, experiment: int, out: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [
        sys.executable,
        "-m",
        "gcs.cli",
        "simulate",
        "--experiment",
        str(experiment),
        "--plant",
        "full",
        "--out",
        str(out),
    ]
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: experiment {experiment} failed:\n{proc.stderr}")


def read_csv(path: Path) -> dict[str, list[str]]:
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    return {name: [r[k] for r in rows] for k, name in enumerate(names)}


def _rel(a: float, b: float, floor: float = 1.0) -> float:
    """|a - b| relative to the larger magnitude plus ``floor`` (0 for equal values, NaN included;
    inf for NaN against a number)."""
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    return abs(a - b) / (max(abs(a), abs(b)) + floor)


def _worst(diffs) -> float:
    return max(diffs, default=0.0)


def compare_values(x, y, where: str, diffs: list) -> float:
    """Largest relative difference between two JSON values; structural differences go to ``diffs``."""
    if isinstance(x, bool) or isinstance(y, bool) or x is None or y is None or isinstance(x, str):
        if x != y:
            diffs.append(f"{where}: {x!r} != {y!r}")
        return 0.0
    if isinstance(x, (int, float)) and isinstance(y, (int, float)):
        return _rel(float(x), float(y))
    if isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
        return _worst(compare_values(a, b, f"{where}[{k}]", diffs) for k, (a, b) in enumerate(zip(x, y)))
    if isinstance(x, dict) and isinstance(y, dict) and x.keys() == y.keys():
        return _worst(compare_values(x[k], y[k], f"{where}.{k}", diffs) for k in x)
    diffs.append(f"{where}: {x!r} != {y!r}")
    return 0.0


def compare_experiment(base: Path, new: Path) -> dict:
    """Differences between two output directories of one experiment."""
    diffs: list[str] = []
    sb, sn = (json.loads((d / "summary.json").read_text()) for d in (base, new))
    for s in (sb, sn):
        s.pop("config")  # the path of the config file, which differs between the two trees
    worst_metric = compare_values(sb, sn, "summary", diffs)
    columns: dict[str, float] = {}
    for run in sb["runs"]:
        cb, cn = read_csv(base / f"{run['name']}.csv"), read_csv(new / f"{run['name']}.csv")
        if set(cb) != set(cn) or len(cb["t_s"]) != len(cn["t_s"]):  # the same columns, in any order
            diffs.append(f"{run['name']}.csv: different columns or lengths")
            continue
        for name in cb:
            if name in IGNORED_COLUMNS:
                continue
            if cb[name] == cn[name]:
                columns.setdefault(name, 0.0)
                continue
            try:
                base_values = [float(a or "nan") for a in cb[name]]
                new_values = [float(b or "nan") for b in cn[name]]
            except ValueError:  # a text column (status, active constraints)
                diffs.append(f"{run['name']}.csv: column {name} differs")
                continue
            floor = max([abs(v) for v in base_values if math.isfinite(v)] + [1.0])
            worst = _worst(_rel(a, b, floor) for a, b in zip(base_values, new_values))
            columns[name] = max(columns.get(name, 0.0), worst)
    return {
        "differences": diffs,
        "max_rel_diff_metrics": worst_metric,
        "max_rel_diff_columns": max(columns.values(), default=0.0),
        "columns_not_identical": sorted(k for k, v in columns.items() if v > 0.0),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="revision to compare against (default main)")
    ap.add_argument("--experiments", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance on every number (default 1e-9)")
    ap.add_argument("--out", default=str(ROOT / "bench/results/compare_full.json"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from bench.revisions import export_tree

    with tempfile.TemporaryDirectory(prefix="compare_full_") as tmp:
        tmp = Path(tmp)
        base_tree = export_tree(args.base, tmp)
        jobs = [(tree, side, n) for n in args.experiments for tree, side in ((base_tree, "base"), (ROOT, "new"))]
        with ThreadPoolExecutor(max_workers=2) as pool:  # one simulation per core
            list(pool.map(lambda j: simulate(j[0], j[2], tmp / j[1] / f"exp{j[2]}"), jobs))
        results = {
            f"exp{n}": compare_experiment(tmp / "base" / f"exp{n}", tmp / "new" / f"exp{n}") for n in args.experiments
        }
    ok = all(
        not r["differences"] and max(r["max_rel_diff_metrics"], r["max_rel_diff_columns"]) <= args.rtol
        for r in results.values()
    )
    report = {"benchmark": "compare_full", "base": args.base, "rtol": args.rtol, "passed": ok, "experiments": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    for name, r in results.items():
        within = not r["differences"] and max(r["max_rel_diff_metrics"], r["max_rel_diff_columns"]) <= args.rtol
        print(
            f"{name}: {'within' if within else 'outside'} rtol; max relative difference: metrics "
            f"{r['max_rel_diff_metrics']:.3g}, columns {r['max_rel_diff_columns']:.3g}"
            + (
                f"; columns not identical: {', '.join(r['columns_not_identical'])}"
                if r["columns_not_identical"]
                else ""
            )
        )
        for d in r["differences"]:
            print(f"  {d}")
    print(f"{'PASS' if ok else 'FAIL'} (rtol {args.rtol:g} against {args.base}); wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
