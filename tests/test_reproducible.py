"""The same episode on another machine (#12): a quantised episode does not change when numpy's
BLAS kernel or SIMD loops do, and the README's demo block is what ``make demo`` prints."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from viewgrasp.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import variants

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()

#: A short pca episode of the report's pitcher: its 3rd and later views depend on PCA of the
#: fused cloud (an eigendecomposition), IK, and on the settled pose (contact dynamics).
EPISODE = ["--object", "019_pitcher_base", "--pose", "1", "--planner", "pca", "--detector",
           "report", "--max-views", "4"]  # fmt: skip


def _episode_in_a_process(tmp: Path, env: dict[str, str]) -> dict[str, object]:
    cmd = [sys.executable, "-m", "viewgrasp.cli", "run", *EPISODE, "--out", str(tmp)]
    proc = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    (path,) = tmp.glob("*.json")
    doc = json.loads(path.read_text())
    return {
        "rest_pose": doc["rest_pose"],
        "views": doc["views"],
        "stop_reason": doc["stop_reason"],
        "poses": [v["T_world_cam"] for v in doc["view_records"]],
        "points": [(v["points_seen"], v["fused_points"]) for v in doc["view_records"]],
        "blas": doc["versions"]["blas"],
    }


def test_a_quantised_episode_is_the_same_bits_under_another_blas_kernel(tmp_path: Path) -> None:
    """OPENBLAS_CORETYPE=Prescott (SSE3, no FMA) changes the last bits of every matrix product:
    without the grids the settled pose already differs (measured); with them nothing does."""
    here = _episode_in_a_process(tmp_path / "here", {})
    other = _episode_in_a_process(tmp_path / "prescott", {"OPENBLAS_CORETYPE": "Prescott"})
    assert other["blas"] != here["blas"]  # another kernel ran ("Katmai", OpenBLAS's name)
    del here["blas"], other["blas"]
    assert other == here


#: Settles objects whose rest poses came out 1e-4 rad apart under OpenBLAS's SkylakeX and
#: Haswell kernels, and prints their bits: the lemon at pose 5 (LAPACK's principal axes of its
#: hulls, 1 ulp apart), the mustard bottle at 5 and the windex bottle at 0 (the body frame's
#: offset, a BLAS matrix-vector product in ``invert_pose``; 17 of the 730 unnamed poses moved).
_SETTLE = """
from viewgrasp.sim.objects import place_object, resolve_object
from viewgrasp.sim.physics import on_grid
from viewgrasp.sim.settle import settle
for name, pose in (("014_lemon", 5), ("006_mustard_bottle", 5), ("022_windex_bottle", 0)):
    rest = settle(place_object(resolve_object(name), pose), seed=0, config=on_grid())
    print(rest.status, [float(x).hex() for x in rest.T_world_obj_rest.ravel()])
"""


def _kernels() -> list[str]:
    """OpenBLAS kernels this CPU can run besides its own: Prescott (SSE3) always, Haswell when
    the CPU has what ``benchmarks/variants.py`` says it needs (AVX2 and FMA)."""
    kept, _ = variants.runnable(["openblas-haswell"])
    return ["Prescott", *(["Haswell"] if kept else [])]


#: The PCA planner's axes of a 5000-point cloud, as bits (their matrix product and LAPACK's
#: eigenvectors differed in the last bits under each of three OpenBLAS kernels, measured).
_PCA = """
import numpy as np
from viewgrasp.planners.pca import principal_axes
p = np.random.default_rng(0).normal(size=(5000, 3)) * [0.05, 0.03, 0.01] + 0.3
axes = principal_axes(p)
print([float(x).hex() for x in (*axes.axes_world.ravel(), *axes.variances_m2)])
"""


def _printed(script: str, kernel: str | None, *args: str) -> str:
    env = {**os.environ, **({"OPENBLAS_CORETYPE": kernel} if kernel else {})}
    proc = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True,
                          text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_a_settled_pose_is_the_same_bits_under_other_blas_kernels() -> None:
    here = _printed(_SETTLE, None)
    assert here.startswith("rest ")
    for kernel in _kernels():
        assert _printed(_SETTLE, kernel) == here, kernel


def test_the_pca_planners_axes_are_the_same_bits_under_other_blas_kernels() -> None:
    here = _printed(_PCA, None)
    for kernel in _kernels():
        assert _printed(_PCA, kernel) == here, kernel


def _demo_block() -> list[str]:
    block = re.search(r"```\n(object 003_cracker_box .*?)```", README, re.S)
    assert block is not None, "the README shows make demo's output"
    return block.group(1).splitlines()


def _without_timings(line: str) -> str:
    """A per-view line with its two timing columns (compute and planning ms) blanked."""
    cols = line.split()
    if len(cols) == 11 and cols[0].isdigit():  # view, (x, y, z), points, fused, q, ms, move, ms, %
        cols[7] = cols[9] = "-"
    return " ".join(cols)


def test_the_readme_demo_block_is_what_make_demo_prints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make = (ROOT / "Makefile").read_text()
    demo = re.search(r"^demo:.*\n\t\$\(BIN\)/viewgrasp (.*)$", make, re.M)
    assert demo is not None, "the Makefile's demo target runs viewgrasp"
    args = demo.group(1).split()
    args[args.index("--out") + 1] = str(tmp_path)
    assert main(args) == 0
    printed = capsys.readouterr().out.splitlines()
    expected = _demo_block()
    assert [_without_timings(s) for s in printed[: len(expected) - 1]] == [
        _without_timings(s) for s in expected[:-1]
    ]
    assert printed[len(expected) - 1].startswith("episode written to ")
