"""Do the settled rest poses come out the same on another machine? Every object and pose settled
under each of ``variants.py``'s variants (other BLAS kernels, SIMD paths, libm), bit for bit.

    .venv/bin/python benchmarks/settle_variants.py [--objects ycb] [--poses 0-9] [--jobs 2]
        [--variants base,openblas-prescott,...]

Each variant settles every object at every pose (seed 0, the episodes' on-grid settling:
``sim.physics.on_grid``) in its own process and prints the rest poses' bits; every variant is then
compared with ``base``. The rest pose is where contact dynamics can grow a last-bit difference
into another episode (the lemon at pose 5 and 16 other YCB poses moved by 1e-4 rad between
OpenBLAS's SkylakeX and Haswell kernels while the body frame came from LAPACK and BLAS), so the
target (#12) is 0 differences under every variant. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from variants import VARIANTS, runnable

#: Settles OBJECTS x POSES (argv[1], argv[2]) and prints one line of bits per rest pose.
_SETTLE = """
import sys
from viewgrasp.bench.grid import parse_int_range, parse_objects
from viewgrasp.sim.objects import place_object, resolve_object
from viewgrasp.sim.physics import on_grid
from viewgrasp.sim.settle import settle
for name in parse_objects(sys.argv[1]):
    for pose in parse_int_range(sys.argv[2], name="--poses", maximum=9):
        rest = settle(place_object(resolve_object(name), pose), seed=0, config=on_grid())
        bits = " ".join(float(x).hex() for x in rest.T_world_obj_rest.ravel())
        print(name, pose, rest.status, bits, flush=True)
"""


def _settle(env: dict[str, str], objects: str, poses: str) -> tuple[dict[str, str], float]:
    start = time.perf_counter()
    cmd = [sys.executable, "-c", _SETTLE, objects, poses]
    proc = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"settling failed under {env}: {proc.stderr.strip()[-2000:]}")
    rows = {}
    for line in proc.stdout.splitlines():
        name, pose, rest = line.split(" ", 2)
        rows[f"{name} {pose}"] = rest
    return rows, time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb", help="objects (ycb: the whole catalogue)")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--jobs", type=int, default=2, help="variants settled side by side")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    args = parser.parse_args()
    names = [v for v in args.variants.split(",") if v]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"unknown variant(s) {unknown}; valid: {', '.join(VARIANTS)}")
    kept, left_out = runnable(list(dict.fromkeys(["base", *names])))
    for name, missing in left_out.items():
        print(f"{name}: left out, this CPU lacks {', '.join(missing)}", flush=True)
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        jobs = {n: pool.submit(_settle, VARIANTS[n], args.objects, args.poses) for n in kept}
        done = {n: job.result() for n, job in jobs.items()}
    base, _ = done["base"]
    print("| variant | environment | rest poses | differ from base | seconds |")
    print("|---|---|---|---|---|")
    for name in kept:
        rows, seconds = done[name]
        differ = sorted(k for k in base if rows.get(k) != base[k])
        env = " ".join(f"{k}={v}" for k, v in VARIANTS[name].items()) or "-"
        print(f"| {name} | `{env}` | {len(rows)} | {len(differ)} | {seconds:.0f} |")
        for key in differ:
            print(f"  {name} differs: {key}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
