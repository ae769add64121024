"""Does the report's grid come out the same on another machine? This machine, made to behave like
others: other BLAS kernels, SIMD paths and libm variants, each in its own process.

    .venv/bin/python benchmarks/variants.py [--no-quantise] [--out runs/variants] [--jobs 2]
        [--variants base,openblas-prescott,...] [--reference docs/benchmark]
        [--objects report --planners pca,fixed --detector report]

Each variant runs the README's report grid (5 objects x 10 poses x pca, fixed; seed 0, the arm,
the report's detector, ``--verify``) with one worker in ``OUT/<variant>`` (``--resume``: a
killed run goes on where it stopped), then every variant is compared with ``base`` episode by
episode: the outcome (views, stop reason, verified, lifted) and every camera pose bit for bit
(``compare_runs.py``), and with the committed ``--reference`` folder's ``episodes.csv`` by
outcome and by motion (joint and camera paths, execution time: OMPL's paths among them). The
target (#12) is 0 differences of 100 under every variant. ``--objects``, ``--planners`` and
``--detector`` run another grid the same way (all ten poses; for example the default detector
on unnamed objects); the committed reference is the report grid's, so another grid is compared
with ``base`` only (``--reference none``, the default for any grid but the report's).

What the variants change, all on the same CPU:
- ``openblas-*``: ``OPENBLAS_CORETYPE`` picks another OpenBLAS kernel (Prescott: SSE3;
  SandyBridge: AVX without FMA; Zen; Haswell: AVX2 and FMA; SkylakeX: AVX-512), as numpy and
  SciPy would use on such a CPU; a kernel whose instructions this CPU lacks is left out, saying
  so (``openblas-skylakex`` needs AVX-512);
- ``numpy-no-avx2``: ``NPY_DISABLE_CPU_FEATURES`` switches numpy's AVX2/FMA3 loops off;
- ``libm-no-fma``: ``GLIBC_TUNABLES`` hides AVX2 and FMA from glibc, whose libm then takes its
  SSE2 sin, cos, exp (Bullet, numpy and SciPy call them);
- ``omp-1``: ``OMP_NUM_THREADS=1`` (Open3D's OpenMP loops on one thread).
Not reachable: Embree's ISA (Open3D's Embree picks it from the CPU and reads no configuration),
and on a CPU without AVX-512 the SkylakeX kernel, so another machine can still differ where
these cannot show it.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_runs import _difference, _episodes

VARIANTS: dict[str, dict[str, str]] = {
    "base": {},
    "openblas-prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "openblas-sandybridge": {"OPENBLAS_CORETYPE": "SandyBridge"},
    "openblas-zen": {"OPENBLAS_CORETYPE": "Zen"},
    "openblas-haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "openblas-skylakex": {"OPENBLAS_CORETYPE": "SkylakeX"},
    "numpy-no-avx2": {"NPY_DISABLE_CPU_FEATURES": "AVX2,FMA3"},
    "libm-no-fma": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2_Usable,-FMA_Usable,-AVX2,-FMA"},
    "omp-1": {"OMP_NUM_THREADS": "1"},
}

#: The CPU flags (``/proc/cpuinfo``) a variant's kernel needs: without them OpenBLAS would stop
#: on an illegal instruction.
NEEDS: dict[str, tuple[str, ...]] = {
    "openblas-haswell": ("avx2", "fma"),
    "openblas-skylakex": ("avx512f", "avx512bw", "avx512dq", "avx512vl"),
}


def runnable(names: list[str]) -> tuple[list[str], dict[str, list[str]]]:
    """The variants of ``names`` this CPU can run, in order, and the others with the flags they
    lack (``NEEDS``): without them OpenBLAS would stop on an illegal instruction."""
    flags = _cpu_flags()
    lacking = {n: sorted(set(NEEDS.get(n, ())) - flags) for n in names}
    return [n for n in names if not lacking[n]], {n: f for n, f in lacking.items() if f}


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    line = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
    return set(line.partition(":")[2].split())


#: The report's grid: what ``--objects``, ``--planners`` and ``--detector`` default to.
REPORT_GRID = {"objects": "report", "planners": "pca,fixed", "detector": "report"}


def grid_args(objects: str, planners: str, detector: str) -> list[str]:
    return [
        "benchmark", "--objects", objects, "--poses", "0-9", "--planners", planners,
        "--seeds", "0", "--detector", detector, "--verify", "--workers", "1", "--quiet",
        "--no-plots", "--resume",
    ]  # fmt: skip


def _run(name: str, out: Path, quantise: bool, grid: list[str]) -> tuple[str, float, int]:
    folder = out / name
    cmd = [str(Path(sys.executable).parent / "viewgrasp"), *grid, "--out", str(folder)]
    if not quantise:
        cmd.append("--no-quantise")
    env = {**os.environ, **VARIANTS[name]}
    start = time.perf_counter()
    with open(out / f"{name}.log", "w") as log:
        code = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    return name, time.perf_counter() - start, code


OUTCOME = ("views", "stop_reason", "grasp_verified", "grasp_lifted")
#: The README's motion table comes from these (OMPL's paths among them).
MOTION = ("joint_path_rad", "camera_path_m", "camera_path_deg", "execution_s")


def _outcomes(
    csv_path: Path, columns: tuple[str, ...] = OUTCOME
) -> dict[tuple[str, int, str], tuple[str, ...]]:
    with open(csv_path) as f:
        return {
            (r["object"], int(r["pose"]), r["planner"]): tuple(r[c] for c in columns)
            for r in csv.DictReader(f)
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/variants"))
    parser.add_argument("--no-quantise", action="store_true", help="run with --no-quantise")
    parser.add_argument("--jobs", type=int, default=2, help="variants run side by side")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated")
    parser.add_argument(
        "--reference", default=None, help="a committed folder (docs/benchmark for the report grid)"
    )
    for key, value in REPORT_GRID.items():
        parser.add_argument(f"--{key}", default=value, help=f"the grid's {key} ({value})")
    args = parser.parse_args(argv)
    report_grid = all(getattr(args, k) == v for k, v in REPORT_GRID.items())
    if args.reference is None:
        args.reference = "docs/benchmark" if report_grid else "none"
    reference_dir = None if args.reference == "none" else Path(args.reference)
    grid = grid_args(args.objects, args.planners, args.detector)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; valid: {', '.join(VARIANTS)}")
    if "base" not in names:
        names.insert(0, "base")
    names, left_out = runnable(names)
    for name, missing in left_out.items():
        print(f"  {name}: left out, this CPU lacks {', '.join(missing)}")
    args.out.mkdir(parents=True, exist_ok=True)
    what = "the report grid" if report_grid else " ".join(grid[1:11])
    print(f"{len(names)} variants of {what} in {args.out} "
          f"({'--no-quantise' if args.no_quantise else 'default settings'}), {args.jobs} at a time")
    quantise = not args.no_quantise
    with ThreadPoolExecutor(args.jobs) as pool:
        for name, wall_s, code in pool.map(lambda n: _run(n, args.out, quantise, grid), names):
            print(f"  {name}: {'done' if code == 0 else f'exit {code}'} in {wall_s / 60:.1f} min",
                  flush=True)
    base = _episodes(args.out / "base")
    reference = reference_motion = {}
    if reference_dir is not None:
        reference = _outcomes(reference_dir / "episodes.csv")
        reference_motion = _outcomes(reference_dir / "episodes.csv", MOTION)
    print(f"\n| variant | environment | episodes | outcome differs from base | any camera pose bit "
          f"differs from base | outcome differs from {args.reference}/episodes.csv | motion"
          " (paths, execution time) differs from it |")
    print("|---|---|---|---|---|---|---|")
    worst = 0
    for name in names:
        runs = _episodes(args.out / name)
        outcome = bits = 0
        for key, doc in runs.items():
            other = base.get(key)
            if other is None or _difference(other, doc, 0.0) is not None:
                bits += 1
                same = other is not None and (
                    (other["views"], other["stop_reason"], other["grasp_verified"],
                     other["grasp_lifted"])
                    == (doc["views"], doc["stop_reason"], doc["grasp_verified"],
                        doc["grasp_lifted"])
                )  # fmt: skip
                outcome += 0 if same else 1
        vs_ref: int | str = "-"
        motion_ref: int | str = "-"
        if reference_dir is not None:
            mine = _outcomes(args.out / name / "episodes.csv")
            vs_ref = sum(1 for k, v in reference.items() if mine.get(k) != v)
            motion = _outcomes(args.out / name / "episodes.csv", MOTION)
            motion_ref = sum(1 for k, v in reference_motion.items() if motion.get(k) != v)
        env = " ".join(f"{k}={v}" for k, v in VARIANTS[name].items()) or "-"
        print(f"| {name} | `{env}` | {len(runs)} | {outcome} | {bits} | {vs_ref} | {motion_ref} |")
        if name != "base":
            worst = max(worst, bits)
    print(f"\nlargest number of episodes differing from base in any bit: {worst} of {len(base)}")
    return 0 if worst == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
