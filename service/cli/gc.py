"""``pcg gc``: delete old finished jobs of a data dir (safe while a server runs on it).

The policy is the server's retention sweep (:mod:`service.jobs.retention`): ``--older-than``
and ``--max-bytes`` default to ``PCG_RETENTION_MAX_AGE`` and ``PCG_RETENTION_MAX_BYTES``
(0 = no limit). Orphan folders (no job row, e.g. after a crash mid-sweep) always go.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from service.cli.common import EXIT_INVALID, fail


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    g = sub.add_parser(
        "gc",
        help="delete old finished jobs of a data dir (also while a server runs on it)",
        description="Delete finished jobs (succeeded, failed, canceled) and their files; "
        "queued and running jobs are never deleted. Prints one line per job.",
    )
    g.add_argument("--data-dir", type=Path, required=True, metavar="DIR")
    g.add_argument(
        "--older-than",
        metavar="AGE",
        help="delete jobs finished longer ago than AGE: seconds or e.g. 90m, 12h, 7d "
        "(default PCG_RETENTION_MAX_AGE; 0 = no age limit)",
    )
    g.add_argument(
        "--max-bytes",
        metavar="N",
        help="then delete the oldest finished jobs while the job folders hold more than N bytes "
        "(e.g. 500M, 2G; default PCG_RETENTION_MAX_BYTES; 0 = no cap)",
    )
    g.add_argument("--dry-run", action="store_true", help="print what would go; delete nothing")
    g.set_defaults(func=cmd_gc)


def cmd_gc(args: argparse.Namespace) -> int:
    import sqlite3  # here, not at every start of pcg (10 ms)

    from service.datadir import DB_FILE, JOBS_DIR
    from service.jobs.retention import Policy, Victim, sweep
    from service.jobs.store import JobStore
    from service.units import format_size, parse_duration, parse_size

    try:
        policy = Policy(
            max_age=parse_duration(_option(args.older_than, "PCG_RETENTION_MAX_AGE")),
            max_bytes=parse_size(_option(args.max_bytes, "PCG_RETENTION_MAX_BYTES")),
        )
    except ValueError as exc:
        return fail(EXIT_INVALID, f"pcg gc: {exc}")
    data_dir: Path = args.data_dir
    if not (data_dir / DB_FILE).is_file():
        return fail(EXIT_INVALID, f"pcg gc: data dir {data_dir}: no job store ({DB_FILE}) there")
    verb = "would delete" if args.dry_run else "deleted"

    def report(victim: Victim) -> None:
        what = "folder" if victim.orphan else "margin" if victim.margin else "job"
        print(f"{verb} {what} {victim.job_id}: {victim.reason}, {victim.size} bytes", flush=True)

    try:
        store = JobStore(data_dir / DB_FILE, exclusive=False)
        try:
            victims = sweep(store, data_dir / JOBS_DIR, policy, args.dry_run, report)
        finally:
            store.close()
    except (OSError, sqlite3.Error) as exc:
        return fail(EXIT_INVALID, f"pcg gc: data dir {data_dir}: {exc}")
    freed = format_size(sum(v.size for v in victims))
    print(f"{verb} {len(victims)} job(s) or folder(s), {freed}")
    return 0


def _option(given: str | None, variable: str) -> str:
    return given if given is not None else os.environ.get(variable, "0")
