"""Benchmark ``acslam_gym.envs.real.lms100.decode_scandata`` on the LMS fixtures.

Decodes one 541-point CoLa-A telegram (streamed, and polled with name/time blocks) and the
1141-point CoLa-B LMS511 frame many times and reports the per-decode time (median and best of
``--repeat`` rounds of ``--number`` decodes each), plus framing + decode through the streaming
buffer. Prints machine info and the command line; ``--out DIR`` gets ``bench_lms_decode.json``.

Usage::

    acslam bench-lms-decode [--number 2000] [--repeat 7] [--out runs/bench]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # allow `python scripts/bench_lms_decode.py` from a checkout
    sys.path.insert(0, str(ROOT))

from acslam_gym.envs.real.lms100 import decode_scandata  # noqa: E402
from acslam_gym.envs.real.sopas import frame_cola_a, make_buffer  # noqa: E402
from acslam_gym.scripts import _parsers  # noqa: E402
from acslam_gym.scripts._common import command_line, machine_info, write_json  # noqa: E402
from acslam_gym.scripts._run import command  # noqa: E402

FIXTURES = ROOT / "tests" / "envs" / "real" / "fixtures"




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


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("bench_lms_decode")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; return the exit status."""
    args = _parsers.parse_args("bench_lms_decode", argv)
    return command("bench-lms-decode", lambda: run(args), args.out)


def run(args: argparse.Namespace) -> int:
    """Time the decoders; print and write ``bench_lms_decode.json`` to ``--out``."""
    if args.fixtures is None:
        args.fixtures = FIXTURES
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
    info = machine_info(implementation=platform.python_implementation())
    cmd = command_line()
    print(f"command: {cmd}")
    for k, v in info.items():
        print(f"{k}: {v}")
    print(f"{args.repeat} rounds x {args.number} decodes")
    results = {}
    for name, (fn, points) in cases.items():
        r = bench(fn, args.number, args.repeat)
        r["points"] = points
        results[name] = r
        print(f"{name:40s} median {r['median_us']:8.1f} us   best {r['best_us']:8.1f} us")
    path = write_json(Path(args.out) / "bench_lms_decode.json",
                      {"command": cmd, "machine": info, "number": args.number,
                       "repeat": args.repeat, "results": results})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
