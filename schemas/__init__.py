"""Pydantic models of the public contract (request, result, jobs) and explicit conversions.

The algorithm package ``pcg`` never imports from here: requests are validated into these models
at the edge (CLI, HTTP) and converted into ``pcg.model`` types by :mod:`schemas.convert`.
"""

from schemas.jobs import Job, JobList, JobResult, JobStatus, Progress
from schemas.request import PlanRequest, Point, Tunnel, Wall
from schemas.result import Certificate, Diagnosis, PlanResult, PlanStats, PlanStep, Proof, Undecided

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
