"""The ``pcg-check`` hook of ``.pre-commit-hooks.yaml``, run by the real ``pre-commit`` tool on a
throw-away git repository: a commit of a traversable design passes, one of a design proven
impassable fails with ``pcg check``'s line; a DXF drawing is checked with its sidecar (which
sets its layer), a broken drawing fails the commit, and a changed sidecar checks its drawing
instead of being taken for a design of its own.

pre-commit installs a ``language: python`` hook's package from its repository into an
environment of its own, with every dependency from the package index: minutes and the network.
So the test checks the manifest with ``pre-commit validate-manifest`` and runs the manifest's
hook (its id, entry, files and serial setting) as a ``repo: local`` hook with ``language:
system`` and this environment's ``pcg``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import cad_drawings  # noqa: E402
from tunnels import GAP, STRAIGHT  # noqa: E402

pytestmark = pytest.mark.timeout(300)

BIN = Path(sys.executable).parent
GOOD = {**STRAIGHT, "cubes_per_cell": 10, "certify": "off"}
NO_PATH = {**GAP, "cubes_per_cell": 10}


def _run(command: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=240)


def _output(run: subprocess.CompletedProcess[str]) -> str:
    """What the hook printed (git commit passes it through on stderr)."""
    return run.stdout + run.stderr


def _git_env(tmp_path: Path) -> dict[str, str]:
    """The environment of a design repository's git and pre-commit: no outer GIT_ or PCG_
    variables, a pre-commit home of its own, a committer."""
    return {
        **{k: v for k, v in os.environ.items() if not k.startswith(("GIT_", "PCG_"))},
        "PRE_COMMIT_HOME": str(tmp_path / "pre-commit-home"),
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@example.invalid",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@example.invalid",
    }


def _design_repo(tmp_path: Path, hook: dict[str, Any]) -> Path:
    """A folder whose .pre-commit-config.yaml runs ``hook`` with this venv's pcg."""
    repo = tmp_path / "designs"
    repo.mkdir()
    local_hook = {
        **{k: hook[k] for k in ("id", "name", "files", "require_serial")},
        "entry": hook["entry"].replace("pcg", str(BIN / "pcg"), 1),
        "language": "system",
    }
    config = {"repos": [{"repo": "local", "hooks": [local_hook]}]}
    (repo / ".pre-commit-config.yaml").write_text(yaml.safe_dump(config))
    return repo


def test_pcg_check_hook_fails_a_commit_of_an_impassable_design(tmp_path):
    manifest = ROOT / ".pre-commit-hooks.yaml"
    env = _git_env(tmp_path)
    validated = _run([str(BIN / "pre-commit"), "validate-manifest", str(manifest)], ROOT, env)
    assert validated.returncode == 0, validated.stdout + validated.stderr
    (hook,) = yaml.safe_load(manifest.read_text())
    assert hook["id"] == "pcg-check" and hook["entry"] == "pcg check"
    assert hook["language"] == "python" and hook["files"] == r"(?i)\.(tunnel\.json|dxf)$"

    repo = _design_repo(tmp_path, hook)
    (repo / "notes.txt").write_text("not a design: the hook skips it\n")
    (repo / "good.tunnel.json").write_text(json.dumps(GOOD))
    assert _run(["git", "init", "-q"], repo, env).returncode == 0
    installed = _run([str(BIN / "pre-commit"), "install"], repo, env)
    assert installed.returncode == 0, installed.stderr

    def commit(*files: str) -> subprocess.CompletedProcess[str]:
        assert _run(["git", "add", *files], repo, env).returncode == 0
        return _run(["git", "commit", "-q", "-m", "designs"], repo, env)

    passed = commit(".pre-commit-config.yaml", "notes.txt", "good.tunnel.json")
    assert passed.returncode == 0, passed.stdout + passed.stderr
    assert re.search(
        r"^pcg check \(tunnel designs are traversable\)\.+Passed$", _output(passed), re.M
    )

    (repo / "no-path.tunnel.json").write_text(json.dumps(NO_PATH))
    failed = commit("no-path.tunnel.json")
    assert failed.returncode == 1, failed.stdout + failed.stderr
    output = _output(failed)
    assert re.search(r"^pcg check \(tunnel designs are traversable\)\.+Failed$", output, re.M)
    assert "FAIL no-path.tunnel.json: NOT traversable (proven at cells of" in output
    log = _run(["git", "log", "--format=%s", "--name-only"], repo, env).stdout
    assert "no-path.tunnel.json" not in log and "good.tunnel.json" in log


def test_pcg_check_hook_checks_drawings_with_their_sidecars(tmp_path):
    env = _git_env(tmp_path)
    (hook,) = yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())
    repo = _design_repo(tmp_path, hook)
    assert _run(["git", "init", "-q"], repo, env).returncode == 0
    assert _run([str(BIN / "pre-commit"), "install"], repo, env).returncode == 0

    def commit(*files: str) -> subprocess.CompletedProcess[str]:
        assert _run(["git", "add", *files], repo, env).returncode == 0
        return _run(["git", "commit", "-q", "-m", "designs"], repo, env)

    # The straight tunnel as LINEs on layer TUNNEL, which only its sidecar names.
    hall = cad_drawings.draw_lines(STRAIGHT, repo / "hall.tunnel.dxf", layer="TUNNEL")
    sidecar = {"layer": "TUNNEL", "cubes_per_cell": 10, "certify": "off"}
    cad_drawings.write_sidecar(hall, STRAIGHT, points=True, **sidecar)
    passed = commit(".pre-commit-config.yaml", "hall.tunnel.dxf", "hall.tunnel.json")
    assert passed.returncode == 0, _output(passed)

    # A drawing whose sides do not meet fails the commit with the place.
    broken = cad_drawings.draw_lines(
        {"tunnel": {"walls": [*STRAIGHT["tunnel"]["walls"], GAP["tunnel"]["walls"][2]]}},
        repo / "broken.dxf",
    )
    cad_drawings.write_sidecar(broken, STRAIGHT, points=True, cubes_per_cell=10)
    failed = commit("broken.dxf", "broken.json")
    assert failed.returncode == 1
    assert "ERROR broken.dxf: layer WALLS holds 3 separate pieces" in _output(failed)
    _run(["git", "reset", "-q"], repo, env)
    (repo / "broken.dxf").unlink()
    (repo / "broken.json").unlink()

    # Only the sidecar changed: its drawing is checked (not the sidecar as a request).
    cad_drawings.write_sidecar(hall, STRAIGHT, points=True, **{**sidecar, "friction": 0.1})
    failed = commit("hall.tunnel.json")
    output = _output(failed)
    assert failed.returncode == 1, output
    assert "ERROR hall.tunnel.dxf: invalid request: start" in output
    assert "hall.tunnel.json" not in output and "Field required" not in output
