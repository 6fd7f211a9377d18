"""Benchmark of the PCG planner: pipeline cases, whole-process CLI times, scaling, and ratios to
the naive paths the project replaced. Run from the repository root:

    .venv/bin/python benchmarks/bench.py [--quick] [--repeat N] [--only SECTIONS]

Prints plain-text tables and writes the same data to benchmarks/results.json. Every case runs in
its own subprocess (``--worker SPEC``), so a failing or hanging case is reported in its row and
the run goes on; each case's peak memory is its process's ru_maxrss and the sampled
proportional set size of it with its forked workers. See README.md.

The code is the package ``benchmarks`` (harness, cases, baselines, report, the sections_*
modules and run); this file is its entry point.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    # Run as a script, sys.path[0] is this folder; the repository root takes its place so that
    # the modules are imported as the package ``benchmarks``.
    sys.path[0] = str(Path(__file__).resolve().parent.parent)
    from benchmarks.run import main

    sys.exit(main())
