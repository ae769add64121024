"""Command line: ``viewgrasp run | objects | verify | graspable | benchmark | summary | show``.

Parses flags, builds a config, calls the library, prints.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ._errors import ConfigError, MeshError, ViewgraspError
from .episode import EpisodeConfig, EpisodeResult, ViewRecord
from .grasp.registry import ANTIPODAL_OPTIONS, DEFAULT_DETECTOR, QUALITY_UNITS, base_detector
from .planners import PLANNERS
from .robot.registry import ROBOTS
from .sim.collision_shape import DEFAULT_SHAPE, SHAPES

NO_QUANTISE_HELP = (
    "keep depth and poses as floats instead of the D435's 1 mm units and the arm's 0.1 mm / "
    "0.1 mrad grid (the episode then differs between machines in its last bits, and grows apart)"
)
STABLE_VIEWS_HELP = (
    "stop rule: 1 (the report's) stops at the first grasp; N stops on a grasp accepted in each"
    " of the last N views, as active_grasp does (1)"
)
PLANNER_HELP = (
    "next-view planner: pca, the report's method (the default); fixed, the report's four-view"
    " path; README, 'Next-best-view planners', compares them all (pca)"
)
PHYSICS_SHAPE_HELP = (
    "the collision shape the settling and the lift simulate the object with: vhacd (V-HACD's"
    " defaults) or vhacd-fine (hulls closer to the mesh; README, 'The simulated object is"
    " fatter than the true one') (vhacd)"
)
DETECTOR_HELP = (
    f"grasp detector ({DEFAULT_DETECTOR}; report: the report's 300 deg rule; antipodal2: without"
    " fingertip grasps; antipodal: the default before antipodal2; antipodal2-OPT[-OPT] changes"
    " options, OPT in"
    f" {', '.join(ANTIPODAL_OPTIONS)})"
)

def _int_in(lo: int, hi: int | None, what: str) -> Callable[[str], int]:
    """An argparse type: a whole number in [lo, hi] (no upper bound when hi is None)."""

    def parse(text: str) -> int:
        valid = f"{lo}-{hi}" if hi is not None else f">= {lo}"
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what} {valid}, got '{text}'") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{what} {value} is out of range; valid: {valid}")
        return value

    return parse


_positive_int = _int_in(1, None, "a whole number")
_pose_index = _int_in(0, 9, "a pose index")
_seed = _int_in(0, None, "a seed")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="viewgrasp",
        description="Move an eye-in-hand depth camera around an unknown object until the fused"
        " cloud holds a parallel-jaw grasp.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run one episode and write its JSON record")
    run.add_argument("--object", required=True, help="catalogue name, alias or mesh file path")
    run.add_argument("--pose", type=_pose_index, default=0, help="spawn pose 0-9 (default 0)")
    run.add_argument(
        "--planner", choices=sorted(PLANNERS), default="pca", help=PLANNER_HELP
    )
    run.add_argument("--max-views", type=_positive_int, default=10, help="view limit (10)")
    run.add_argument("--seed", type=_seed, default=0, help="seed for noise and RANSAC (0)")
    run.add_argument(
        "--scale",
        type=_positive_float,
        default=1.0,
        help="factor from the mesh's units to metres (0.001 for a file in millimetres; it scales"
        " a catalogue object too: --object mug --scale 0.5 is a half-size mug) (1)",
    )
    run.add_argument("--no-noise", action="store_true", help="switch the depth noise off")
    run.add_argument(
        "--detector",
        default=DEFAULT_DETECTOR,
        help=DETECTOR_HELP,
    )
    run.add_argument(
        "--no-settle",
        action="store_true",
        help="keep the static placement instead of letting the object fall to rest (physics)",
    )
    run.add_argument("--no-quantise", action="store_true", help=NO_QUANTISE_HELP)
    run.add_argument("--stable-views", type=_positive_int, default=1, help=STABLE_VIEWS_HELP)
    _physics_shape_argument(run)
    run.add_argument(
        "--verify",
        action="store_true",
        help="after the episode, check its grasp on the true mesh and lift it in physics",
    )
    run.add_argument("--out", default="runs", help="folder for the episode JSON (runs)")
    _robot_argument(run)

    run.add_argument(
        "--report",
        action="store_true",
        help="also write an offline HTML 3D view of the episode and a PNG snapshot",
    )

    bench = sub.add_parser(
        "benchmark", help="run the report's experiment grid: objects x poses x planners x seeds"
    )
    bench.add_argument(
        "--objects",
        default="report",
        help="report (the report's five) | ycb | ycb-other (YCB but the report's five) |"
        " NAME,NAME,... names, mesh paths, folders of meshes, patterns such as 'scans/*.ply',"
        " sets (report)",
    )
    bench.add_argument("--poses", default="0-9", help="spawn poses, e.g. 0-9 or 0,4 (0-9)")
    bench.add_argument(
        "--planners", default="pca,fixed", help="comma separated, or all (pca,fixed)"
    )
    bench.add_argument("--seeds", default="0", help="seeds, e.g. 0-4 (0)")
    bench.add_argument("--max-views", type=_positive_int, default=10, help="view limit (10)")
    bench.add_argument(
        "--detector",
        default=DEFAULT_DETECTOR,
        help=DETECTOR_HELP,
    )
    bench.add_argument("--no-settle", action="store_true", help="static placement, no physics")
    bench.add_argument("--no-quantise", action="store_true", help=NO_QUANTISE_HELP)
    bench.add_argument("--stable-views", type=_positive_int, default=1, help=STABLE_VIEWS_HELP)
    _physics_shape_argument(bench)
    bench.add_argument(
        "--verify", action="store_true", help="check each grasp on the true mesh and lift it"
    )
    bench.add_argument("--out", required=True, help="the benchmark folder")
    bench.add_argument(
        "--workers", type=_positive_int, default=None, help="processes (default: the cores)"
    )
    bench.add_argument(
        "--resume", action="store_true", help="run only what the folder does not hold yet"
    )
    bench.add_argument(
        "--backend", choices=["process", "ray"], default="process", help="where episodes run"
    )
    bench.add_argument("--address", default=None, help="Ray cluster address (--backend ray)")
    bench.add_argument(
        "--retry-errors", action="store_true", help="with --resume, re-run episodes that raised"
    )
    bench.add_argument(
        "--resume-other-code",
        action="store_true",
        help="with --resume, go on although other code (another source digest) ran the folder",
    )
    bench.add_argument("--no-noise", action="store_true", help="switch the depth noise off")
    bench.add_argument("--quiet", action="store_true", help="no progress lines")
    _robot_argument(bench)
    bench.add_argument("--no-plots", action="store_true", help="skip the plots")
    feasibility_help = (
        "a feasibility CSV (benchmarks/feasibility.py): the summary adds holds over feasible"
        " episodes"
    )
    bench.add_argument("--feasibility", default=None, help=feasibility_help)

    summary = sub.add_parser("summary", help="print a benchmark folder's summary again")
    summary.add_argument(
        "folder",
        nargs="+",
        help="a folder written by `viewgrasp benchmark`; several (run with the same settings,"
        " e.g. one seed each): their episodes pooled into one summary, printed",
    )
    summary.add_argument("--plots", action="store_true", help="also (re)draw the plots")
    summary.add_argument(
        "--errors", action="store_true", help="print the tracebacks of the episodes that raised"
    )
    summary.add_argument("--feasibility", default=None, help=feasibility_help)

    show = sub.add_parser(
        "show", help="write an offline HTML 3D view and a PNG snapshot of an episode"
    )
    show.add_argument("episode", help="an episode JSON written by `viewgrasp run`")
    show.add_argument(
        "--rerun",
        default=None,
        help="write a Rerun recording (.rrd) instead of the page (pip install 'viewgrasp[rerun]')",
    )

    ros = sub.add_parser(
        "ros", help="run the explorer as a ROS 1 node (depth + CameraInfo + TF in, views out)"
    )
    ros.add_argument("--planner", default="pca", help=PLANNER_HELP)
    ros.add_argument("--detector", default=None, help=f"grasp detector ({DEFAULT_DETECTOR})")
    ros.add_argument("--world-frame", default="world", help="TF frame of the world (world)")
    ros.add_argument(
        "--camera-frame",
        default="camera_depth_optical_frame",
        help="TF frame of the depth camera's optics (the RealSense driver's:"
        " camera_depth_optical_frame)",
    )
    ros.add_argument(
        "--depth-topic",
        default="/camera/depth/image_rect_raw",
        help="sensor_msgs/Image, 16UC1 mm or 32FC1 m (the RealSense driver's"
        " /camera/depth/image_rect_raw)",
    )
    ros.add_argument(
        "--info-topic",
        default="/camera/depth/camera_info",
        help="its sensor_msgs/CameraInfo (/camera/depth/camera_info)",
    )
    ros.add_argument("--max-views", type=int, default=10, help="view limit (10)")
    ros.add_argument(
        "--view-tolerance-m",
        type=float,
        default=0.02,
        help="a frame counts as the requested view within this distance of it (0.02 m)",
    )
    ros.add_argument(
        "--view-tolerance-deg",
        type=float,
        default=5.0,
        help="... and this angle (5 deg); 'inf' for both: every new frame is a view",
    )
    ros.add_argument(
        "--substitute-after-s",
        type=float,
        default=1.0,
        help="a camera still this long away from the last view is where the controller took it"
        " instead (a view out of reach): that frame counts (1.0 s; 'inf': never)",
    )

    export = sub.add_parser(
        "export",
        help="write an episode as MCAP (ROS 2 messages, for Foxglove and ros2 bag)",
    )
    export.add_argument("episode", help="an episode JSON written by `viewgrasp run`")
    export.add_argument(
        "--mcap", required=True, help="the .mcap file to write (pip install 'viewgrasp[mcap]')"
    )

    verify = sub.add_parser(
        "verify", help="re-check a saved episode's grasp (true mesh geometry, physics lift)"
    )
    verify.add_argument("episode", help="an episode JSON written by `viewgrasp run`")
    verify.add_argument("--no-lift", action="store_true", help="geometric check only")

    graspable = sub.add_parser(
        "graspable",
        help="does any grasp of the Panda gripper hold on this object, pose by pose? (a search"
        " on its true mesh, checked by the referee: truth/grasp_search.py)",
        description="Searches the true mesh of the settled object for a grasp the referee passes "
        "(verified on the mesh, lifted in physics), pose by pose. Columns: holds (yes, or no "
        "when no grasp held); width, the first holding grasp's width between the contacts "
        "(cm; mm under 1 cm); held back, how far the hand was held back along its approach "
        "from the contacts on the grasp target so that the fingertips clear the table (a flat"
        " object held by the tips of the pads) [mm]; checked / lifted, how many candidates "
        "the search checked on the mesh and lift-tested; time [s]; settling, how the object "
        "came to rest (a pose that cannot settle is a row of '-'). This is what the gripper "
        "can do with the whole object known, not what the explorer sees: the bound of every "
        "episode.",
    )
    graspable.add_argument("object", help="catalogue name, alias or mesh file")
    graspable.add_argument("--poses", default="0-9", help="spawn poses, e.g. 0-9 or 0,4 (0-9)")
    graspable.add_argument(
        "--scale", type=_positive_float, default=1.0, help="mesh scale, 0.001 for mm (1)"
    )
    graspable.add_argument("--seed", type=_seed, default=0, help="settling and lift seed (0)")
    _physics_shape_argument(graspable)
    graspable.add_argument("--json", default="", help="also write the results to this file")
    graspable.add_argument(
        "--feasible-csv",
        default="",
        help="also add the poses to this feasibility table (object, pose, seed, feasible; rows"
        " of the same key replaced), for `benchmark --feasibility` and `summary --feasibility`:"
        " the summary's holds / feasible for your own meshes",
    )

    objects = sub.add_parser("objects", help="list the object catalogue with sizes")
    objects.add_argument(
        "--source",
        choices=["ycb", "pybullet", "all"],
        default="all",
        help="which source to list (all)",
    )
    objects.add_argument(
        "--no-random",
        action="store_true",
        help="leave out pybullet_data's 1,000 random_urdfs (listed by default)",
    )
    return parser


def _robot_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot",
        choices=ROBOTS,
        default="panda",
        help="panda: the camera on a Panda arm (IK, motion planning, the arm in view);"
        " free: a free-flying camera that reaches every view (panda)",
    )


def _print_view(record: ViewRecord) -> None:
    x, y, z = record.camera_position_world
    q = "-" if record.best_quality_deg is None else f"{record.best_quality_deg:6.1f}"
    move = record.motion
    reach = str(move.get("fallback", "-"))
    plan_ms = float(move.get("ik_ms", 0.0)) + float(move.get("planning_ms", 0.0))
    hidden = record.occlusion.get("hidden_fraction")
    arm = "-" if hidden is None else f"{hidden:.0%}"
    print(
        f"{record.view:>4}  ({x:+.3f}, {y:+.3f}, {z:+.3f})  {record.points_seen:>6}"
        f"  {record.fused_points:>6}  {q:>7}  {record.timings_ms.get('total', 0.0):8.1f}"
        f"  {reach:>8}  {plan_ms:7.1f}  {arm:>6}",
        flush=True,
    )


def _width_text(width_m: float) -> str:
    """A grasp's width for a person: centimetres, millimetres under 1 cm (a 1.45 mm pinch
    is not "0.1 cm")."""
    return f"{width_m * 100:.1f} cm" if width_m >= 0.00995 else f"{width_m * 1000:.1f} mm"


def _cmd_run(args: argparse.Namespace) -> int:
    from .sim.objects import resolve_object
    from .state_machine import run_episode

    spec = resolve_object(args.object, scale=args.scale)  # fail before printing anything
    config = EpisodeConfig(
        # A mesh file by its absolute path, so that the record replays from any folder.
        object=str(spec.path) if spec.source == "file" else args.object,
        pose=args.pose,
        planner=args.planner,
        max_views=args.max_views,
        seed=args.seed,
        noise=not args.no_noise,
        scale=args.scale,
        detector=args.detector,
        settle=not args.no_settle,
        quantise=not args.no_quantise,
        stable_views=args.stable_views,
        physics_shape=args.physics_shape,
        robot=args.robot,
    )
    # A broken mesh or a bad masses.json fails here too, before the header; parsed as the
    # episode will resolve it (by its absolute path), so the episode's loads reuse this parse.
    _check_mesh_files([config.object], scale=config.scale)
    _require_writable(args.out, directory=True)
    print(f"object {args.object}  pose {args.pose}  planner {args.planner}  seed {args.seed}")
    print(f"robot {config.robot}")
    print(
        "view  camera position (m)         points   fused  quality  time(ms)     move  plan(ms)"
        "  hidden"
    )
    result = run_episode(config, on_view=_print_view)
    if args.verify:
        from .truth.verify import verify_episode

        result = verify_episode(result)
    replaced = _replaced_settings(Path(args.out) / result.file_name(), config)
    path = result.write_json(args.out)
    grasp = result.grasp
    if result.success and grasp is not None:
        print(
            f"outcome DONE after {result.views} view(s): grasp width"
            f" {_width_text(grasp['width_m'])}, quality {grasp['quality_deg']:.2f}"
            f" {QUALITY_UNITS.get(base_detector(config.detector), '')}"
        )
    else:
        print(f"outcome {result.outcome} after {result.views} view(s): {result.stop_detail}")
    if args.verify:
        _print_verification(result)
    print(f"episode written to {path}")
    if replaced:  # the file name holds object, pose, planner and seed only
        print(f"  (it replaced an episode of other settings, {replaced}: give another --out to"
              " keep both)")  # fmt: skip
    if args.report:
        from .viz.report import write_episode_report

        html, png = write_episode_report(path)
        print(f"3D view written to {html} and {png}")
    return 0 if result.stop_reason != "error" else 1


def _print_verification(result: EpisodeResult) -> None:
    v = result.verification
    verified = {True: "yes", False: "no", None: "-"}[result.grasp_verified]
    lifted = {True: "yes", False: "no", None: "-"}[result.grasp_lifted]
    print(f"grasp verified on the true mesh: {verified} ({v.get('verified_reason', '-')})")
    print(f"grasp lifted in physics: {lifted} ({v.get('lifted_reason', '-')})")
    if result.grasp is None:
        print(f"holds: no (no grasp: {result.outcome})")
    elif result.grasp_verified and result.grasp_lifted:
        print(f"holds: yes, after {result.views} view(s)")
    elif result.grasp_verified and result.grasp_lifted is None:
        print("holds: unknown (verified on the true mesh; the lift was not run: --no-lift)")
    else:
        why = v.get("verified_reason") if not result.grasp_verified else v.get("lifted_reason")
        print(f"holds: no (the stop was wrong: {why})")


def _replaced_settings(path: Path, config: EpisodeConfig) -> str:
    """What differs between ``config`` and the episode already at ``path`` ("" if none is, or
    it is unreadable: it is replaced either way)."""
    from .episode import read_episode
    from .sim.objects import resolve_object

    if not path.is_file():
        return ""
    try:
        old = read_episode(path).config
        # The object as resolved: `bowl` and `024_bowl` write the same file for the same object.
        same_object = resolve_object(old.object).name == resolve_object(config.object).name
    except ViewgraspError:
        return ""
    diffs = [
        f"{f.name} {getattr(old, f.name)!r}"
        for f in dataclasses.fields(config)
        if getattr(old, f.name) != getattr(config, f.name)
        and not (f.name == "object" and same_object)
    ]
    return ", ".join(diffs)


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from .bench import grid as bm
    from .bench.results import format_table

    settings = bm.BenchmarkSettings(
        max_views=args.max_views,
        detector=args.detector,
        settle=not args.no_settle,
        quantise=not args.no_quantise,
        stable_views=args.stable_views,
        physics_shape=args.physics_shape,
        noise=not args.no_noise,
        verify=args.verify,
        robot=args.robot,
    )
    _require_writable(args.out, directory=True)
    objects = bm.parse_objects(args.objects)
    _check_mesh_files(objects)
    if args.feasibility:
        from .bench.results import episode_seat_lines
        from .truth.verify import default_geometric_config

        line = default_geometric_config().seat_line  # the one the episodes will be judged with
        stored = (Path(args.out) / "results.sqlite").is_file()
        judged = episode_seat_lines(args.out) if stored else {}  # a folder resumed
        _attach_feasibility(args.out, args.feasibility, settings.physics_shape, judged, line)
    summary = bm.run_benchmark(
        args.out,
        objects=objects,
        poses=bm.parse_int_range(args.poses, name="--poses", maximum=9),
        planners=bm.parse_names(args.planners, PLANNERS, name="planner"),
        seeds=bm.parse_int_range(args.seeds, name="--seeds"),
        settings=settings,
        workers=args.workers,
        resume=args.resume,
        retry_errors=args.retry_errors,
        other_code=args.resume_other_code,
        backend=args.backend,
        address=args.address,
        quiet=args.quiet,
    )
    print(format_table(summary))
    if not args.no_plots:
        _plots(args.out)
    return 0


def _physics_shape_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--physics-shape", choices=list(SHAPES), default=DEFAULT_SHAPE, help=PHYSICS_SHAPE_HELP
    )


def _plots(folder: str) -> None:
    from .viz.plot_all import plot_all

    for path in plot_all(folder):
        if path.suffix == ".png":
            print(f"plot written to {path}")


def _attach_feasibility(
    folder: str,
    path: str,
    physics_shape: str,
    judged: Mapping[str | None, int],
    upcoming: str | None = None,
) -> None:
    """Copy a checked feasibility CSV into the benchmark folder (its summary reads it there).
    ``judged``: how many of the folder's stored episodes the referee judged with each seat line
    (None: not recorded); ``upcoming``: the line the episodes about to run will be judged with.
    The table's rows must have been judged with that same one line."""
    from .bench.results import (
        FEASIBILITY_FILE,
        feasibility_seat_lines,
        read_feasibility,
        write_text_atomic,
    )

    if physics_shape != DEFAULT_SHAPE:
        raise ConfigError(
            f"--feasibility with --physics-shape {physics_shape}: the feasibility tables (the"
            " search on the true mesh, the detectors' bound, `graspable --feasible-csv`) settle"
            f" the objects with the default shape ({DEFAULT_SHAPE}), whose rest poses differ;"
            " run without --feasibility"
        )
    read_feasibility(path)  # a clear error before anything is written
    table = feasibility_seat_lines(path)
    episodes = {k for k in judged if k is not None} | ({upcoming} if upcoming else set())
    said = " and ".join(map(repr, sorted(table)))
    why = " (a grasp one line verifies, the other may not)"
    fix = (
        " benchmarks/feasibility.py and benchmarks/grasp_search.py take --seat-line; a table"
        " without the column counts as 'centres', the referee's rule until late 2026-12-24 (one"
        " `graspable --feasible-csv` wrote before 2026-12-25 was judged with 'best': add a"
        " seat_line column)"
    )
    if len(table) > 1:
        raise ConfigError(
            f"--feasibility {path} mixes rows judged with the referee's seat lines {said} (its"
            f" seat_line column){why}: use a table of one line;{fix}"
        )
    if len(episodes) > 1:
        counts = ", ".join(f"{n} with {k!r}" for k, n in judged.items() if k is not None)
        upcoming_text = f", those to run with {upcoming!r}" if upcoming else ""
        raise ConfigError(
            f"the episodes of '{folder}' were judged with the referee's seat lines {counts}"
            f"{upcoming_text}{why}: no one table fits them; run them into one folder per line"
        )
    if table and episodes and episodes != table:
        line = next(iter(episodes))
        tense = "will be" if upcoming and not any(judged.values()) else "are"
        raise ConfigError(
            f"--feasibility {path} was judged with the referee's seat line {said} (its"
            f" seat_line column; none: 'centres'), the episodes {tense} judged with {line!r}"
            f"{why}: use a table of {line!r};{fix}"
        )
    if judged.get(None) and table:
        print(
            f"viewgrasp: note: {judged[None]} episode(s) in '{folder}' do not record the"
            f" referee's seat line (run before it was recorded); {path} was judged with"
            f" {said}, which is not checked against them",
            file=sys.stderr,
        )
    Path(folder).mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(folder) / FEASIBILITY_FILE, Path(path).read_text())


def _cmd_summary(args: argparse.Namespace) -> int:
    from .bench.results import (
        BenchmarkError,
        format_table,
        summarize,
        summarize_pooled,
        write_summary,
    )

    folder, *more = args.folder
    if args.errors:
        from .bench.grid import stored_errors

        for name in args.folder:
            found = stored_errors(name)
            print(f"{name}: {len(found)} episode(s) raised")
            for key, text in found:
                print(f"\n--- {key.object} pose {key.pose} {key.planner} seed {key.seed}\n{text}")
        return 0
    if more:
        if args.feasibility or args.plots:
            raise ConfigError(
                "summary: --feasibility and --plots take one folder; with several"
                " folders the pooled summary is printed only"
            )
        print(format_table(summarize_pooled(args.folder)))
        return 0
    if args.feasibility:
        from .bench.results import episode_seat_lines, read_meta

        shape = read_meta(Path(folder)).get("settings", {}).get("physics_shape", DEFAULT_SHAPE)
        _attach_feasibility(folder, args.feasibility, shape, episode_seat_lines(folder))
    summary = summarize(folder)
    try:  # the files again, from results.sqlite: a run killed part-way wrote none yet
        write_summary(folder, summary)
    except BenchmarkError as exc:  # a folder one may only read: the table is still printed
        why = exc.__cause__ or exc
        print(f"viewgrasp: note: the summary files are not written into '{folder}': {why}",
              file=sys.stderr)  # fmt: skip
    print(format_table(summary))
    if args.plots:
        _plots(folder)
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    if args.rerun:
        return _show_rerun(args.episode, args.rerun)
    from .viz.report import write_episode_report

    html, png = write_episode_report(args.episode)
    print(f"3D view written to {html} and {png}")
    return 0


def _cmd_ros(args: argparse.Namespace) -> int:
    from .ros_node import run_node

    run_node(
        planner=args.planner, detector=args.detector, world_frame=args.world_frame,
        camera_frame=args.camera_frame, depth_topic=args.depth_topic,
        info_topic=args.info_topic, max_views=args.max_views,
        view_tolerance_m=args.view_tolerance_m, view_tolerance_deg=args.view_tolerance_deg,
        substitute_after_s=args.substitute_after_s,
    )  # fmt: skip
    return 0


def _episode_and_cloud(episode: str) -> tuple[EpisodeResult, dict[str, Any] | None, Path]:
    """An episode record, its fused cloud (None when its ``.cloud.npz`` is missing) and where
    that cloud is looked for."""
    import numpy as np

    from .episode import cloud_path, read_episode

    npz = cloud_path(episode)
    return read_episode(episode), (dict(np.load(npz)) if npz.exists() else None), npz


def _show_rerun(episode: str, out: str) -> int:
    from .viz.rerun_export import export_rerun

    result, cloud, npz = _episode_and_cloud(episode)
    _require_writable(out)
    _require_not_input(out, episode, npz)
    print(f"replaying {result.views} view(s) of {episode} for their depth images and maps ...")
    path = export_rerun(result, cloud, out)
    print(f"Rerun recording written to {path}; open it with `rerun {path}`")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .viz.mcap_export import export_mcap

    result, cloud, npz = _episode_and_cloud(args.episode)
    _require_writable(args.mcap)
    _require_not_input(args.mcap, args.episode, npz)
    print(f"replaying {result.views} view(s) of {args.episode} for their depth images ...")
    out = export_mcap(result, cloud, args.mcap)
    note = "" if cloud is not None else f" (the fused cloud rebuilt by the replay: no {npz})"
    print(f"MCAP written to {out}{note}; open it in Foxglove or play it with `ros2 bag play`")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from .episode import read_episode
    from .truth.verify import verify_episode

    recorded = read_episode(args.episode)
    result = verify_episode(recorded, lift=not args.no_lift)
    print(f"episode {args.episode}: {result.outcome} after {result.views} view(s)")
    _print_verification(result)
    said = {True: "yes", False: "no"}
    differ = []  # the checks both the record and this run made, where they disagree
    if recorded.grasp_verified is not None and recorded.grasp_verified != result.grasp_verified:
        differ.append(f"verified {said[recorded.grasp_verified]}")
    if None not in (recorded.grasp_lifted, result.grasp_lifted) and (
        recorded.grasp_lifted != result.grasp_lifted
    ):
        mass = (recorded.verification.get("lift") or {}).get("mass_kg")
        at = "" if mass is None else f" at {mass:.3g} kg"
        differ.append(f"lifted {said[bool(recorded.grasp_lifted)]}{at}")
    if differ:
        print(
            f"note: the record says {', '.join(differ)}; this check differs (the code, a"
            " masses.json or the referee changed since); the record is not rewritten"
        )
    return 0


def _cmd_graspable(args: argparse.Namespace) -> int:
    import json

    from .bench.grid import parse_int_range
    from .grasp.base import Grasp
    from .sim.objects import load_mesh, resolve_object
    from .truth.feasibility import settled_object
    from .truth.grasp_search import held_back_m, search_holding_grasp
    from .truth.lift import lift_config_for

    poses = parse_int_range(args.poses, name="--poses", minimum=0, maximum=9)
    # A wrong name or mesh (one in millimetres too) fails before any work or output.
    load_mesh(resolve_object(args.object, scale=args.scale))
    if args.feasible_csv and args.scale != 1.0:
        raise ConfigError(
            "--feasible-csv takes a mesh in metres (--scale 1): benchmark takes meshes as they"
            " are, so a scaled mesh's rows would match no episode"
        )
    if args.feasible_csv and args.physics_shape != DEFAULT_SHAPE:
        raise ConfigError(
            f"--feasible-csv with --physics-shape {args.physics_shape}: the feasibility tables"
            f" are of the default shape ({DEFAULT_SHAPE}), which benchmark --feasibility takes"
        )
    lift_config = lift_config_for(args.physics_shape)
    for out in (args.json, args.feasible_csv):
        if out:
            _require_writable(out)
    if args.feasible_csv and Path(args.feasible_csv).is_file():
        from .bench.results import read_feasibility

        if read_feasibility(args.feasible_csv):  # a table it would add to, checked first
            _search_line_fits(args.feasible_csv)
    rows = []
    print(f"{'pose':>4}  {'holds':<5}  {'width':>7}  {'held back':>9}  {'checked':>7}"
          f"  {'lifted':>6}  {'time':>6}  settling")  # fmt: skip
    for pose in poses:
        spec, placed, status = settled_object(
            args.object, pose, args.seed, scale=args.scale, physics_shape=args.physics_shape
        )
        row: dict[str, Any] = {"object": spec.name, "pose": pose, "settle_status": status}
        if placed is None:
            print(f"{pose:>4}  {'-':<5}" + "".join(f"  {'-':>{w}}" for w in (7, 9, 7, 6, 6))
                  + f"  {status}")  # fmt: skip
            rows.append({**row, "holds": None})
            continue
        found = search_holding_grasp(placed, seed=args.seed, lift_config=lift_config).to_dict()
        row.update(found)
        rows.append(row)
        grasp = found["grasp"]
        width = _width_text(grasp["width_m"]) if grasp else "-"
        back = f"{held_back_m(Grasp.from_dict(grasp)) * 1000:.0f} mm" if grasp else "-"
        print(
            f"{pose:>4}  {'yes' if found['holds'] else 'no':<5}  {width:>7}  {back:>9}"
            f"  {found['checked']:>7}  {found['lifted']:>6}  {found['wall_time_s']:5.1f}s"
            f"  {status}",
            flush=True,
        )
    held = sum(bool(r.get("holds")) for r in rows)
    print(f"{spec.name}: a holding grasp in {held} of {len(rows)} pose(s)")
    if args.json:
        try:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
        except OSError as exc:
            raise ConfigError(
                f"cannot write --json {args.json}: {exc.strerror} (the results are printed above)"
            ) from None
        print(f"results written to {args.json}")
    if args.feasible_csv:
        _add_feasibility(args.feasible_csv, args.object, args.seed, rows)
        print(f"feasibility added to {args.feasible_csv}")
    return 0


def _add_feasibility(path: str, name: str, seed: int, rows: list[dict[str, Any]]) -> None:
    """Add the searched poses to a feasibility table (object as a benchmark stores it, pose,
    seed, feasible), replacing its rows of the same keys; a pose that could not settle is
    left out (its episodes end settle_failed, and no bound covers them)."""
    from .bench.grid import canonical_object
    from .bench.results import read_feasibility, write_feasibility
    from .truth.verify import default_geometric_config

    table = read_feasibility(path) if Path(path).is_file() else {}
    line = _search_line_fits(path) if table else default_geometric_config().seat_line
    key_object = canonical_object(name)
    for row in rows:
        if row.get("holds") is not None:
            table[(key_object, int(row["pose"]), seed)] = bool(row["holds"])
    write_feasibility(path, table, line)


def _search_line_fits(path: str) -> str:
    """The referee's seat line, which the search judges with, after checking that the
    feasibility table ``path`` holds rows of that line only (``ConfigError`` otherwise)."""
    from .bench.results import feasibility_seat_lines
    from .truth.verify import default_geometric_config

    line = default_geometric_config().seat_line
    if other := feasibility_seat_lines(path) - {line}:
        raise ConfigError(
            f"--feasible-csv {path} holds rows judged with the referee's seat line"
            f" {' and '.join(map(repr, sorted(other)))} (its seat_line column; none:"
            f" 'centres'; one that graspable wrote before 2026-12-25 was judged with 'best': add"
            f" the column), this search judges with {line!r}: one table, one line; write to a"
            " new file"
        )
    return line


def _cmd_objects(args: argparse.Namespace) -> int:
    from .sim.objects import ALIASES, catalogue, object_size_m

    inverse = {v: k for k, v in ALIASES.items()}
    print(f"{'name':<22} {'alias':<10} {'source':<9} size x, y, z (cm)")
    for name, spec in catalogue().items():
        if args.source != "all" and spec.source != args.source:
            continue
        if args.no_random and name.startswith("random_"):
            continue
        try:
            x, y, z = object_size_m(spec)
            size = f"{x * 100:5.1f} {y * 100:5.1f} {z * 100:5.1f}"
        except ViewgraspError as exc:
            size = f"unreadable: {exc}"
        print(f"{name:<22} {inverse.get(name, ''):<10} {spec.source:<9} {size}", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "run":
            return _cmd_run(args)
        commands = {
            "verify": _cmd_verify,
            "graspable": _cmd_graspable,
            "benchmark": _cmd_benchmark,
            "summary": _cmd_summary,
            "show": _cmd_show,
            "export": _cmd_export,
            "ros": _cmd_ros,
        }
        return commands.get(args.command, _cmd_objects)(args)
    except ViewgraspError as exc:
        print(f"viewgrasp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        resume = (
            "; the finished episodes are saved: the same command with --resume goes on"
            if args.command == "benchmark"
            else ""
        )
        print(f"viewgrasp: interrupted{resume}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `viewgrasp objects | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except ConnectionError as exc:  # e.g. --backend ray --address that does not answer
        print(f"viewgrasp: error: connection failed: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written (a full disk, no access)
        where = f" '{exc.filename}'" if exc.filename else ""
        print(f"viewgrasp: error: cannot read or write{where}: {exc.strerror or exc}",
              file=sys.stderr)  # fmt: skip
        return 2


def _check_mesh_files(objects: Sequence[str], scale: float = 1.0) -> None:
    """Before any work, every broken or millimetre mesh file and bad ``masses.json`` entry among
    ``objects`` in one ``MeshError`` (a folder of scans is fixed in one go); a mesh that is not
    watertight is a warning on stderr (the truth checks assume a closed surface)."""
    from .sim.masses import known_mass_kg, unmatched_mass_names
    from .sim.objects import load_mesh, resolve_object

    problems: list[str] = []
    folders: set[Path] = set()
    for name in objects:
        spec = resolve_object(name, scale=scale)
        if spec.source != "file":
            continue
        folders.add(Path(spec.path).parent)
        try:
            mesh = load_mesh(spec)
            known_mass_kg(spec)
        except MeshError as exc:
            if str(exc) not in problems:  # a bad masses.json is one problem, not one a mesh
                problems.append(str(exc))
            continue
        if not mesh.is_watertight:
            print(
                f"viewgrasp: warning: mesh '{spec.path}' is not watertight (holes or open"
                " edges): the truth checks take its surface as closed, so its verdicts may be"
                " wrong",
                file=sys.stderr,
            )
    for folder in sorted(folders):
        if unmatched := unmatched_mass_names(folder):
            print(f"viewgrasp: warning: {unmatched} (ignored)", file=sys.stderr)
    if len(problems) == 1:
        raise MeshError(problems[0])
    if problems:
        raise MeshError(f"{len(problems)} meshes cannot be used:\n  " + "\n  ".join(problems))


def _require_writable(path: str, *, directory: bool = False) -> None:
    """Refuse, before any work, an output that cannot be written: ``path`` a file to create or,
    with ``directory``, a folder; the folders on the way are made when missing, so the nearest
    one that exists must be a folder one may write into."""
    if not str(path).strip():
        raise ViewgraspError("the output path is empty; give a file or folder to write")
    target = Path(path)
    if directory and target.exists() and not target.is_dir():
        raise ViewgraspError(f"--out '{path}' is a file; give a folder for the episodes")
    if not directory and target.is_dir():
        raise ViewgraspError(f"'{path}' is a folder; give the file to write")
    parent = target if directory else target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ViewgraspError(f"cannot write '{path}': '{parent}' is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ViewgraspError(f"cannot write '{path}': no permission to write into '{parent}'")
    try:  # what the permission bits do not say (root, /proc, a read-only mount): try it
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise ViewgraspError(
            f"cannot write '{path}': '{parent}' takes no files ({exc.strerror})"
        ) from None


def _require_not_input(out: str, *inputs: str | Path) -> None:
    """Refuse an output that would overwrite one of the command's inputs (the episode record
    or its fused cloud)."""
    target = Path(out).resolve()
    for source in inputs:
        if Path(source).resolve() == target:
            raise ViewgraspError(
                f"'{out}' is the input '{source}': writing there would overwrite it; give"
                " another file"
            )


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
