"""Opening a data directory: its layout created and its job store opened and locked."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from service.datadir import DB_FILE, JOBS_DIR
from service.jobs.store import DataDirInUse, JobStore


class DataDirUnusable(Exception):
    """The data directory cannot be opened: read-only, not a directory, or in use."""


def open_data_dir(data_dir: Path) -> JobStore:
    """Create the data directory's layout and open (and lock) its job store.

    Raises :class:`DataDirUnusable` with a one-line reason instead of the OS's or SQLite's
    traceback: a read-only directory, a file in its place, or another server using it.
    """
    try:
        (data_dir / JOBS_DIR).mkdir(parents=True, exist_ok=True)
        store = JobStore(data_dir / DB_FILE)
    except DataDirInUse:
        raise DataDirUnusable(
            f"data dir {data_dir}: another pcg server is using it (its lock file "
            f"{DB_FILE}.lock is held)"
        ) from None
    except (FileExistsError, NotADirectoryError):
        raise DataDirUnusable(f"data dir {data_dir}: not a directory") from None
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise DataDirUnusable(f"data dir {data_dir}: {reason.lower()}") from None
    except sqlite3.Error as exc:
        raise DataDirUnusable(f"data dir {data_dir}: cannot open {DB_FILE}: {exc}") from None
    return store
