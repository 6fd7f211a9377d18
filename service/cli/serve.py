"""``pcg serve``: run the HTTP service (settings also from PCG_* variables)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pydantic import ValidationError

from service.cli.common import EXIT_INVALID, fail


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser("serve", help="run the HTTP service (settings also from PCG_* variables)")
    s.add_argument("--host")
    s.add_argument("--port", type=int)
    s.add_argument("--data-dir", type=Path)
    s.add_argument("--workers", type=int, help="processes of the local pool")
    s.add_argument(
        "--executor",
        metavar="local|tcp://HOST:8786",
        help="where jobs run: the local process pool (default) or a Dask scheduler address",
    )
    s.add_argument("--job-timeout", type=float, metavar="S")
    s.add_argument("--max-queue", type=int)
    s.add_argument("--log-level")
    s.set_defaults(func=cmd_serve)


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from uvicorn.config import LOGGING_CONFIG

    from service.api.app import create_app
    from service.jobs.opening import DataDirUnusable, open_data_dir
    from service.logs import configure_logging
    from service.settings import Settings

    overrides = {
        k: v
        for k, v in {
            "host": args.host,
            "port": args.port,
            "data_dir": args.data_dir,
            "workers": args.workers,
            "executor": args.executor,
            "job_timeout": args.job_timeout,
            "max_queue": args.max_queue,
            "log_level": args.log_level,
        }.items()
        if v is not None
    }
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        return fail(
            EXIT_INVALID, f"invalid setting: {exc.errors()[0]['loc'][0]}: {exc.errors()[0]['msg']}"
        )
    # Opened here, before uvicorn: a read-only data dir or one in use by another server is one
    # line and exit 2, not the traceback of a failed application start-up.
    try:
        store = open_data_dir(settings.data_dir.resolve())
    except DataDirUnusable as exc:
        return fail(EXIT_INVALID, f"pcg serve: {exc}")
    configure_logging(settings.log_level, settings.log_format)
    uvicorn.run(
        create_app(settings, opened_store=store),
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level.lower(),
        # JSON: uvicorn's own lines (access log included) go through our handler.
        log_config=None if settings.log_format == "json" else LOGGING_CONFIG,
        timeout_graceful_shutdown=int(settings.shutdown_timeout),
    )
    return 0
