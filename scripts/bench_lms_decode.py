"""Benchmark ``acslam_gym.envs.real.lms100.decode_scandata`` on the LMS fixtures.

Decodes one 541-point CoLa-A telegram (streamed, and polled with name/time blocks) and the
1141-point CoLa-B LMS511 frame many times and reports the per-decode time (median and best of
``--repeat`` rounds of ``--number`` decodes each), plus framing + decode through the streaming
buffer. Prints machine info and the command line; ``--out FILE.json`` writes the results.

Usage::

    python scripts/bench_lms_decode.py [--number 2000] [--repeat 7] [--out bench.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # allow `python scripts/bench_lms_decode.py` from a checkout
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from acslam_gym.envs.real.lms100 import decode_scandata  # noqa: E402
from acslam_gym.envs.real.sopas import frame_cola_a, make_buffer  # noqa: E402

FIXTURES = ROOT / "tests" / "envs" / "real" / "fixtures"


def machine_info() -> dict[str, object]:
    """CPU, OS, interpreter and library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cpus": os.cpu_count(), "platform": platform.platform(),
            "python": sys.version.split()[0], "implementation": platform.python_implementation(),
            "numpy": np.__version__}


def bench(fn: Callable[[], object], number: int, repeat: int) -> dict[str, float]:
    """Per-call time in microseconds: median and best over ``repeat`` rounds."""
    fn()  # warm up (angle cache, imports)
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter() - t0) / number * 1e6)
    return {"median_us": statistics.median(rounds), "best_us": min(rounds),
            "worst_us": max(rounds)}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; return the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=2000, help="decodes per round")
    ap.add_argument("--repeat", type=int, default=7, help="rounds")
    ap.add_argument("--fixtures", type=Path, default=FIXTURES, help="fixture directory")
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    args = ap.parse_args(argv)

    a541 = (args.fixtures / "lms1xx_colaA_sSN_LMDscandata_541pts.txt").read_bytes().rstrip()
    a541nt = (args.fixtures / "lms111_colaA_sRA_LMDscandata_541pts_name_time.txt"
              ).read_bytes().rstrip()
    bhex = (args.fixtures / "sick_scan_xd_test_server_lms511_colaB_scan.hex").read_text()
    bframe = bytes.fromhex("".join(bhex.split()))
    b1141 = bframe[8:-1]
    aframe = frame_cola_a(a541)

    def buffered(frame: bytes, dialect: str) -> Callable[[], object]:
        buf = make_buffer(dialect)

        def run() -> object:
            (payload,) = buf.feed(frame)
            return decode_scandata(payload, dialect)

        return run

    cases = {
        "cola-a 541 points (sSN)": (lambda: decode_scandata(a541, "cola-a"), 541),
        "cola-a 541 points + name/time (sRA)": (lambda: decode_scandata(a541nt, "cola-a"), 541),
        "cola-b 1141 points + 8-bit RSSI": (lambda: decode_scandata(b1141, "cola-b"), 1141),
        "cola-a 541 points, buffer + decode": (buffered(aframe, "cola-a"), 541),
        "cola-b 1141 points, buffer + decode": (buffered(bframe, "cola-b"), 1141),
    }
    info = machine_info()
    command = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    print(f"command: {command}")
    for k, v in info.items():
        print(f"{k}: {v}")
    print(f"{args.repeat} rounds x {args.number} decodes")
    results = {}
    for name, (fn, points) in cases.items():
        r = bench(fn, args.number, args.repeat)
        r["points"] = points
        results[name] = r
        print(f"{name:40s} median {r['median_us']:8.1f} us   best {r['best_us']:8.1f} us")
    if args.out:
        args.out.write_text(json.dumps({"command": command, "machine": info,
                                        "number": args.number, "repeat": args.repeat,
                                        "results": results}, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
