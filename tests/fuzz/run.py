"""``make fuzz``: N mutated files through the CLI, the table of outcomes, exit 1 unless all are clean.

    PYTHONPATH=src python -m tests.fuzz.run --cases 10000 --jobs 2 [--seed 0] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from .harness import run_cases, table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=int(os.environ.get("FUZZ_CASES", "10000")))
    parser.add_argument("--jobs", type=int, default=int(os.environ.get("FUZZ_JOBS", "2")))
    parser.add_argument("--seed", type=int, default=int(os.environ.get("FUZZ_SEED", "0")))
    parser.add_argument("--keep", help="Folder for the cases (the unclean ones stay there to look at).")
    args = parser.parse_args()
    root = Path(args.keep or tempfile.mkdtemp(prefix="pointalign-fuzz-"))
    start = time.monotonic()
    outcomes = run_cases(list(range(args.cases)), args.seed, root, args.jobs, progress=True)
    print(table(outcomes))
    unclean = [o for o in outcomes if o.verdict != "clean"]
    if unclean:
        print("\nReproducers (the unclean cases stay in $CASES; rerun a command with pointalign):")
    for o in unclean[:80]:
        command = "pointalign " + " ".join(o.args)
        exit_code = "" if o.verdict.startswith("exit ") else f" (exit {o.code})"
        print(f"- case {o.number} [{o.surface}] {o.base}, {o.mutation}: {o.verdict}{exit_code}; `{command}`")
        print(f"  stderr: {o.detail or '(none)'}")
    print(f"\n{len(outcomes)} cases in {time.monotonic() - start:.0f} s, seed {args.seed}; $CASES = {root}")
    return 1 if unclean else 0


if __name__ == "__main__":
    sys.exit(main())
