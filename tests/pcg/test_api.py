"""The package's public API (pcg/__init__.py): its exports, its docstring's example, and a cheap
import."""

from __future__ import annotations

import doctest
import subprocess
import sys
from pathlib import Path

import pcg
import pcg.errors
import pcg.model


def test_the_docstring_example_runs():
    result = doctest.testmod(pcg, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0 and result.failed == 0


def test_exports_are_the_pipeline_types_and_errors():
    assert set(pcg.__all__) == {
        "plan",
        "PlanInput",
        "PlanOptions",
        "PlanOutput",
        "Certificate",
        "Proof",
        "Undecided",
        "PCGError",
        "InvalidRequest",
        "InfeasiblePosture",
        "ProblemTooLarge",
        "SolverFailure",
        "Cancelled",
    }
    for name in pcg.__all__:
        value = getattr(pcg, name)
        assert value.__doc__, name
        if name != "plan":
            source = pcg.errors if issubclass(value, Exception) else pcg.model
            assert getattr(source, name) is value


def test_importing_pcg_loads_no_solver():
    code = "import sys, pcg; print(' '.join(sys.modules))"
    root = Path(pcg.__file__).resolve().parents[1]
    loaded = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root
    ).stdout.split()
    heavy = {"cvxpy", "scipy", "highspy", "clarabel", "networkx"}
    assert not heavy & {name.split(".")[0] for name in loaded}
    assert "pcg.pipeline" not in loaded
