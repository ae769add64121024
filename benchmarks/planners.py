"""The planner comparison against the oracle's bound: a table and two figures, from files only.

    .venv/bin/python benchmarks/planners.py --bench runs/planners_s0 --oracle runs/oracle_s0.csv
        [--reference fixed] [--out docs/planners]

Reads a benchmark folder (``viewgrasp benchmark ... --verify``, best with ``--feasibility``)
and the oracle CSV of ``benchmarks/oracle.py`` for the same keys, and writes into ``--out``:

- ``comparison.md``: per planner the holding grasps, the views to a holding grasp, how far that
  is above the bound, the decision's median compute per view; the bound's own row; the
  benchmark summary's table (holds over feasible episodes, precision, motion) and its paired
  comparison against ``--reference`` (McNemar's exact test on the same object, pose and seed);
- ``holds_by_view.png`` / ``.svg``: the cumulative curve with the bound;
- ``holds_per_object.png`` / ``.svg``: one bar per planner and object, the bound as a tick.
- ``holds_matrix.png`` / ``.svg``: the same as a matrix, held/episodes per object and planner.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", required=True, help="a benchmark folder (--verify)")
    parser.add_argument("--oracle", required=True, help="benchmarks/oracle.py's CSV")
    parser.add_argument("--reference", default="fixed")
    parser.add_argument("--out", default="docs/planners")
    parser.add_argument("--max-views", type=int, default=10)
    args = parser.parse_args()
    from viewgrasp.bench.bound import (
        against_bound,
        bound_views,
        decision_ms_per_planner,
        format_against_bound,
        read_oracle,
    )
    from viewgrasp.bench.results import format_table, holds_row, paired_comparisons, summarize
    from viewgrasp.viz.planner_plots import (
        holds_by_view_figure,
        holds_matrix_figure,
        holds_per_object_figure,
    )
    from viewgrasp.viz.plots import read_episodes_csv
    from viewgrasp.viz.style import save_figure

    summary = summarize(args.bench)
    oracle = read_oracle(args.oracle)
    bound = bound_views(oracle, summary.rows)
    searched = {(r["object"], int(r["pose"]), int(r["seed"])) for r in summary.rows} & set(oracle)
    covered = {k: v for k, v in bound.items() if k in searched}
    table = against_bound(summary, covered, decision_ms_per_planner(args.bench))
    by_oracle = sum(oracle[k] is not None for k in searched)
    lines = [
        "# Planners against the oracle's bound",
        "",
        f"Benchmark `{args.bench}` ({len(summary.rows)} episodes), oracle `{args.oracle}`:"
        f" {len(searched)} keys, each searched for a holding stop in fewer views than the best"
        " episode there (`benchmarks/oracle.py --witnesses`; the bound is the least of the"
        " two, the same as after a full search). The bound holds within the view limit on"
        f" {sum(v is not None for v in covered.values())} keys, on {by_oracle} of them in fewer"
        " views than every planner's episode. Regenerate with `python benchmarks/planners.py"
        f" --bench {args.bench} --oracle {args.oracle} --out {args.out}`.",
        "",
        format_against_bound(table),
        "",
    ]
    comparisons = paired_comparisons(summary, args.reference)
    if comparisons:
        lines += [
            f"Holds against `{args.reference}` on the same object, pose and seed (McNemar's exact"
            " test):",
            "",
            "| planner | difference | held only with it | held only with the reference | pairs |"
            " p |",
            "|" + " --- |" * 6,
        ]
        lines += [
            f"| {c.planner} | {c.difference:+.1%} | {c.only_planner} | {c.only_reference} |"
            f" {c.pairs} | {c.p_value:.3g} |"
            for c in comparisons
        ]
        lines.append("")
    # Where the bound holds and the planner does not: did it stop wrong, or not stop at all?
    lines += [
        "Keys where the bound holds and the planner's episode did not (the views, or the stop?):",
        "",
        "| planner | missed | stopped on a grasp that failed | no grasp within the view limit |",
        "|" + " --- |" * 4,
    ]
    for g in summary.planners:
        mine = [
            r for r in summary.rows
            if r["planner"] == g.planner and r["status"] == "ok"
            and covered.get((r["object"], int(r["pose"]), int(r["seed"]))) is not None
            and not holds_row(r)
        ]  # fmt: skip
        wrong = sum(bool(r["success"]) for r in mine)
        lines.append(f"| {g.planner} | {len(mine)} | {wrong} | {len(mine) - wrong} |")
    lines.append("")
    # The summary's rows over all objects (its per-object rows are in the benchmark folder).
    kept = [
        line
        for line in format_table(summary).splitlines()
        if not line.strip() or line.split()[0] in ("planner", "benchmark", "motion")
        or set(line.split()[0]) == {"-"} or (len(line.split()) > 1 and line.split()[1] == "all")
    ]
    lines += ["## The benchmark summary over all objects", "", "```", *kept, "```", ""]
    lines += ["## Holds per object (episodes held / episodes)", ""]
    planners = [g.planner for g in summary.planners]
    lines += [
        "| object | " + " | ".join(planners) + " | *bound* |",
        "|" + " --- |" * (len(planners) + 2),
    ]
    for obj in dict.fromkeys(r["object"] for r in summary.rows):
        cells = []
        for planner in planners:
            mine = [r for r in summary.rows if r["object"] == obj and r["planner"] == planner]
            cells.append(f"{sum(holds_row(r) for r in mine)}/{len(mine)}")
        keys = [k for k in covered if k[0] == obj]
        cells.append(f"{sum(covered[k] is not None for k in keys)}/{len(keys)}")
        lines.append(f"| {obj} | " + " | ".join(cells) + " |")
    lines.append("")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.md").write_text("\n".join(lines))
    rows = read_episodes_csv(Path(args.bench) / "episodes.csv")
    rows = [r for r in rows if (r.object, r.pose, r.seed) in searched]
    by_view = holds_by_view_figure(rows, covered, max_views=args.max_views)
    save_figure(by_view, out / "holds_by_view")
    save_figure(holds_per_object_figure(rows, covered), out / "holds_per_object")
    save_figure(holds_matrix_figure(rows, covered), out / "holds_matrix")
    print("\n".join(lines[:20]))
    print(f"wrote {out / 'comparison.md'} and the figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
