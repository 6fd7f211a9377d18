"""Benchmark of certified answers: what the lower bound or proof costs on top of planning.

    .venv/bin/python benchmarks/certify.py [--repeat N] [--cases NAME,...]

For every shipped example (and the paper example at R = 400, and two designs impassable by
construction: 70-wide corridors with a 60 and a 90 degree bend at mu 0.5, R 60), plans in this
process with ``certify: "off"`` and with the default ``"bound"``, and prints per case the
answer, the gait's exchanges, the lower bound (or the proof's resolution), the planning time
without certificate, the total with it and the certificate's own time (``stats.seconds.certify``),
medians over ``--repeat`` runs. The machine is shared: compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _cases() -> dict[str, dict]:
    sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
    import tunnels

    from benchmarks.cases import example_request

    cases = {name: example_request(name, "auto") for name in ("straight", "paper", "bend")}
    cases["winding60"] = example_request("winding60", "auto")
    cases["paper R=400"] = {**example_request("paper", "auto"), "robot_radius": 400.0}
    for turn in (60, 90):
        centre = tunnels.winding_centre([200, 200], [turn])
        cases[f"bend {turn} deg (impassable)"] = tunnels.corridor(centre, [70, 70, 70])
    return cases


def _run(doc: dict, certify: str):
    from benchmarks.cases import request_input
    from pcg.pipeline import plan

    t0 = time.perf_counter()
    out = plan(request_input({**doc, "certify": certify}))
    return out, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--cases", help="comma-separated case names (default: all)")
    args = parser.parse_args(argv)
    cases = _cases()
    if args.cases:
        cases = {k: v for k, v in cases.items() if k in args.cases.split(",")}
    header = (
        f"{'case':30} {'answer':9} {'gait':>5} {'bound':>6} {'plan s':>7} {'total s':>8} "
        f"{'cert s':>7} {'cert/plan':>9}"
    )
    print(header)
    print("-" * len(header))
    for name, doc in cases.items():
        plain, with_cert, cert = [], [], []
        for _ in range(args.repeat):
            _, seconds = _run(doc, "off")
            plain.append(seconds)
            out, seconds = _run(doc, "bound")
            with_cert.append(seconds)
            cert.append(out.stats.seconds.get("certify", 0.0))
        gait = "-" if out.exchanges is None else str(out.exchanges)
        if out.certificate is not None:
            bound = f"{out.certificate.lower_bound}{'*' if out.certificate.optimal else ''}"
        elif out.proof is not None:
            bound = f"@{out.proof.resolution:g}"
        else:
            bound = str(out.undecided.lower_bound if out.undecided else "-")
        p, t, c = (statistics.median(x) for x in (plain, with_cert, cert))
        print(
            f"{name:30} {out.status:9} {gait:>5} {bound:>6} {p:7.2f} {t:8.2f} {c:7.2f} "
            f"{c / max(p, 1e-9):9.2f}"
        )
    print("bound: * = optimal; @h = proven impassable with cover cells of h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
