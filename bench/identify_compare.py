"""Two runs of bench/identify.py (--world or --no-position) on the same seed, answer by answer.

    .venv/bin/python bench/identify_compare.py BEFORE.json AFTER.json

A change that should not move identify (a refactor) gives the same answers: for every
row (a robot in a class or recording) the same code, certificate and refusal, and the
same margins and consistency statistics. Prints, per class, how many rows agree exactly,
and each field's largest difference where any row differs; exits 1 when one does. CPU
seconds are not compared.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

TIMINGS = ("seconds", "babble_s")  # what a run measures, not what it decides


def _rows(path: Path) -> dict[tuple[str, str], dict]:
    rows = json.loads(path.read_text())["rows"]
    return {(r.get("class") or r["level"], r["robot"]): r for r in rows}


def _differs(a: object, b: object) -> float:
    """0 where equal; the absolute difference of two numbers, else 1."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return 0.0 if a == b or (math.isnan(a) and math.isnan(b)) else abs(a - b)
    return 0.0 if a == b else 1.0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    before, after = _rows(args.before), _rows(args.after)
    if before.keys() != after.keys():
        raise SystemExit(f"the runs hold other rows: {len(before.keys() ^ after.keys())} differ; same seed and robots?")
    same: dict[str, int] = defaultdict(int)
    count: dict[str, int] = defaultdict(int)
    worst: dict[str, dict[str, float]] = defaultdict(dict)
    for key, row in before.items():
        fields = (set(row) | set(after[key])) - set(TIMINGS)
        gaps = {f: _differs(row.get(f), after[key].get(f)) for f in fields}
        count[key[0]] += 1
        same[key[0]] += not any(gaps.values())
        for field, gap in gaps.items():
            if gap:
                worst[key[0]][field] = max(worst[key[0]].get(field, 0.0), gap)
    print(f"{'class':<34} {'rows':>5} {'identical':>9}  largest differences")
    for name in count:
        shown = ", ".join(f"{f} {g:.3g}" for f, g in sorted(worst[name].items())) or "-"
        print(f"{name:<34} {count[name]:>5} {same[name]:>9}  {shown}")
    print(f"{sum(same.values())} of {sum(count.values())} rows identical")
    sys.exit(0 if sum(same.values()) == sum(count.values()) else 1)


if __name__ == "__main__":
    main()
