"""One picture of every planner's path on the same episode key: docs/planners/paths.png.

    .venv/bin/python benchmarks/planner_paths.py --bench runs/planners_s0 \\
        --key 021_bleach_cleanser:3:0 [--planners fixed,random,...] [--out docs/planners/paths.png]

For each planner, the episode of that object, pose and seed in the benchmark folder is drawn as
its PNG snapshot draws it (``viewgrasp show``: the scene with the camera's path, the fused cloud
and the grasp); the whole-scene halves of the snapshots are tiled into one image with the
planner, the views and whether the grasp held above each.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", required=True)
    parser.add_argument("--key", required=True, help="OBJECT:POSE:SEED")
    parser.add_argument("--planners", default="")
    parser.add_argument("--out", default="docs/planners/paths.png")
    args = parser.parse_args()
    import matplotlib.image as mpimg
    from matplotlib.figure import Figure

    from viewgrasp.viz.snapshot import write_episode_snapshot

    obj, pose, seed = args.key.split(":")
    folder = Path(args.bench, "episodes")
    found = sorted(folder.glob(f"{obj}_pose{pose}_*_seed{seed}.json"))
    by_planner = {json.loads(p.read_text())["planner"]: p for p in found}
    planners = args.planners.split(",") if args.planners else list(by_planner)
    missing = [p for p in planners if p not in by_planner]
    if missing or not planners:
        print(f"no episode of {args.key} for {missing or 'any planner'} in {folder}")
        return 2
    columns = min(3, len(planners))
    rows = -(-len(planners) // columns)
    fig = Figure(figsize=(5.2 * columns, 5.0 * rows), layout="constrained")
    with tempfile.TemporaryDirectory() as tmp:
        for i, planner in enumerate(planners):
            record = json.loads(by_planner[planner].read_text())
            png = write_episode_snapshot(by_planner[planner], Path(tmp) / f"{planner}.png")
            image = mpimg.imread(png)
            ax = fig.add_subplot(rows, columns, i + 1)
            ax.imshow(image[int(0.07 * len(image)) :, : image.shape[1] // 2])
            ax.set_axis_off()
            held = bool(record["grasp_verified"] and record["grasp_lifted"])
            outcome = "holds" if held else ("grasp fails" if record["success"] else "no grasp")
            ax.set_title(f"{planner}: {record['views']} views, {outcome}", fontsize=11)
    fig.suptitle(f"{obj}, pose {pose}, seed {seed}: each planner's camera path", fontsize=12)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
