"""Headless Chromium for page tests: load a URL, run its scripts, return the rendered DOM.

The browser reaches only this machine: every request off the loopback goes to a proxy that does
not exist and every host name but 127.0.0.1 fails to resolve, so a page that needs a CDN breaks
here as it would on an offline network.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
# Port 9 (discard) on the loopback: nothing listens, so proxied requests fail at once. Chromium
# never proxies loopback addresses, so the servers under test are reached directly.
_NO_PROXY = "http://127.0.0.1:9"


def chromium_dom(url: str, tmp_path: Path, budget_ms: int = 5000) -> str:
    """The DOM of ``url`` after its scripts ran for up to ``budget_ms`` of virtual time."""
    if not Path(CHROMIUM).exists():
        pytest.skip("headless Chromium is not installed")
    profile = tmp_path / "chromium-profile"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--proxy-server={_NO_PROXY}",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        f"--user-data-dir={profile}",
        f"--virtual-time-budget={budget_ms}",
        "--dump-dom",
        url,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout
