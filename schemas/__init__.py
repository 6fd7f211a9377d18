"""Pydantic models of the public contract (request, result, jobs) and explicit conversions.

The algorithm package ``pcg`` never imports from here: requests are validated into these models
at the edge (CLI, HTTP) and converted into ``pcg.model`` types by :mod:`schemas.convert`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from schemas.jobs import Job, JobList, JobResult, JobStatus, Progress
    from schemas.request import PlanRequest, Point, Tunnel, Wall
    from schemas.result import (
        Certificate,
        Diagnosis,
        PlanResult,
        PlanStats,
        PlanStep,
        Proof,
        Undecided,
    )

# The models load on first use (PEP 562), so that importing one submodule (e.g. schemas.request
# for a request that fails validation, or schemas.examples) does not build every model.
_HOMES = {
    **dict.fromkeys(["Job", "JobList", "JobResult", "JobStatus", "Progress"], "schemas.jobs"),
    **dict.fromkeys(["PlanRequest", "Point", "Tunnel", "Wall"], "schemas.request"),
    **dict.fromkeys(
        ["Certificate", "Diagnosis", "PlanResult", "PlanStats", "PlanStep", "Proof", "Undecided"],
        "schemas.result",
    ),
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'schemas' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


__all__ = [
    "Certificate",
    "Diagnosis",
    "Job",
    "JobList",
    "JobResult",
    "JobStatus",
    "PlanRequest",
    "PlanResult",
    "PlanStats",
    "PlanStep",
    "Point",
    "Progress",
    "Proof",
    "Tunnel",
    "Undecided",
    "Wall",
]
