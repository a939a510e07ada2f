"""Re-record the golden lockstep flight reports (tests/golden/flight_reports.json).

Only for a change of flight behaviour made on purpose: say in the same commit, case by case, why
each report changed. ``--check`` compares instead of writing and prints the differing cases.
Prints a JSON object as its last line: the cases flown, the changed ones, the seconds taken.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from golden_cases import CASES, GOLDEN, fly, golden  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the recorded file, write nothing")
    ap.add_argument("--only", nargs="*", help="case names (default: all)")
    ap.add_argument("--out", type=Path, default=GOLDEN, help="where to write (default: the golden file)")
    a = ap.parse_args()
    names = a.only or list(CASES)
    t0 = time.perf_counter()
    old = golden() if GOLDEN.exists() else {}
    new = dict(old)
    changed = []
    for n in names:
        t = time.perf_counter()
        new[n] = fly(n)
        if old.get(n) != new[n]:
            changed.append(n)
        print(f"{n}: {'changed' if n in changed else 'same'} ({time.perf_counter() - t:.1f} s)", file=sys.stderr)
    if not a.check:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=a.out.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({k: new[k] for k in CASES if k in new}, f, indent=1, sort_keys=True)
            f.write("\n")
        os.replace(tmp, a.out)
    print(json.dumps({"cases": len(names), "changed": changed, "seconds": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
