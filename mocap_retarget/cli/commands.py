"""Command line: ``mocap-retarget retarget | info | map | plot | batch | preview | blender-addon``.

Exit codes: 0 success, 1 bad input data (a bad BVH file, a target that cannot be built),
2 bad usage (unknown option, missing argument). Errors are one line on stderr.
Modules are imported when a command needs them, so ``--help`` stays quick.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from pathlib import Path

EXIT_OK, EXIT_DATA, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


# ------------------------------------------------------------------------------ option values
class _Checked(argparse.Action):
    """Store (``append``: add to a list) the option's value as ``convert`` turns it; a value
    ``convert`` refuses (ValueError) is a usage error naming the option and the value, one line
    and exit 2 as argparse's own: ``--tol -1: must be a positive number``."""

    def __init__(self, option_strings, dest, convert=str, append=False, **kwargs):
        self.convert, self.append = convert, append
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            value = self.convert(values)
        except ValueError as exc:
            parser.error(f"{option_string} {values}: {exc}")
        if self.append:
            value = [*(getattr(namespace, self.dest, None) or []), value]
        setattr(namespace, self.dest, value)


def _number(text: str, *, whole: bool = False, low: float = -math.inf, high: float = math.inf,
            low_open: bool = False, what: str = "") -> float | int:
    """``text`` as a finite number (``whole``: an integer) in ``[low, high]`` (``low_open``:
    above ``low``); ValueError says what is expected."""
    kind = "a whole number" if whole else "a number"
    expect = what or (f"{kind} > {low:g}" if low_open else f"{kind} >= {low:g}" if low > -math.inf else kind)
    if high < math.inf and not what:
        expect = f"{kind} from {low:g} to {high:g}"
    try:
        v = int(text, 10) if whole else float(text)
    except ValueError:
        raise ValueError(f"must be {expect}") from None
    if not math.isfinite(v) or v < low or v > high or (low_open and v <= low):
        raise ValueError(f"must be {expect}")
    return v


def _checks() -> dict:
    """The converters of the options that take a value (see :class:`_Checked`)."""
    return {
        "positive": lambda t: _number(t, low=0, low_open=True, what="a positive number"),
        "non_negative": lambda t: _number(t, low=0),
        "fraction": lambda t: _number(t, low=0, high=1),
        "count": lambda t: _number(t, whole=True, low=1),
        "whole": lambda t: _number(t, whole=True, low=0),
    }


def _factor(label: str):
    """``NAME=FACTOR`` of --scale (``label`` 'GROUP') or --scale-bone ('JOINT')."""

    def convert(text: str) -> tuple[str, float]:
        key, sep, value = text.partition("=")
        if not sep or not key:
            raise ValueError(f"expected {label}=FACTOR")
        if label == "GROUP":
            from ..rig.parts import GROUP_NAMES

            if key.lower() not in GROUP_NAMES:
                raise ValueError(f"unknown group {key!r}: use one of {', '.join(GROUP_NAMES)}")
        try:
            _number(value, low=0, low_open=True, what="a positive number")
        except ValueError:
            raise ValueError("the factor must be a positive number") from None
        return key, value

    return convert


def _axis(text: str) -> str:
    """An up axis: x, y or z, signed or not."""
    if text.strip().lower() not in {s + a for s in ("", "+", "-") for a in "xyz"}:
        raise ValueError("must be an axis: x, y, z, -x, -y or -z")
    return text


def _existing_file(text: str) -> str:
    if not Path(text).is_file():
        raise ValueError("no such file" if not Path(text).exists() else "is not a file")
    return text


def _checked(convert, **kwargs) -> dict:
    """``add_argument`` keywords of an option whose value ``convert`` checks."""
    return {"action": _Checked, "convert": convert, **kwargs}


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = _Parser(prog="mocap-retarget",
                description="Retarget BVH motion capture onto skeletons with other proportions "
                            "(distance-based method of Mucherino et al., 2017).")
    p.add_argument("--version", action="version", version=f"mocap-retarget {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("retarget", help="retarget one BVH file",
                       description="Retarget SRC.bvh onto a target skeleton and write OUT.bvh.")
    r.add_argument("source", metavar="SRC.bvh", help="the BVH clip to retarget")
    r.add_argument("-o", "--output", required=True, metavar="OUT.bvh",
                   help="the retargeted BVH file to write (never the input)")
    _target_options(r)
    _solve_options(r)
    _clip_options(r)
    r.add_argument("--report", metavar="R.json", help="write per-frame errors and a summary as JSON")
    r.add_argument("--plot", metavar="P.png", help="draw the per-frame error curves, against rotation copy's")
    r.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
    r.add_argument("--progress-file", metavar="FILE",
                   help="write a line 'STAGE FRACTION' to FILE as each stage starts (read 0, solve 0.1, fit 0.6, "
                        "write 0.8, done 1), for programs that run the command (the Blender add-on)")

    i = sub.add_parser("info", help="print a BVH file's structure",
                       description="Joints, parents, offsets, channels, frames, frame time, body-part "
                                   "groups and bone lengths of a BVH file.")
    i.add_argument("file", metavar="FILE.bvh", help="the BVH file to describe")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.add_argument("--up", default=None, help="up axis (x, y, z, -y...); detected when omitted", **_checked(_axis))

    mp = sub.add_parser("map", help="print the joint map between two skeletons",
                        description="Pair SRC.bvh's joints with RIG.bvh's (other names, joint counts, rest "
                                    "pose), from the body's structure; print the map and what is left unmatched.")
    mp.add_argument("source", metavar="SRC.bvh", help="the source clip's BVH file")
    mp.add_argument("rig", metavar="RIG.bvh", help="the other character's rig (a BVH file, with or without frames)")
    mp.add_argument("--json", action="store_true",
                    help='print {"pairs": {source: rig}, "unmatched_source": [...], "unmatched_target": [...]}')
    mp.add_argument("-o", "--output", metavar="MAP.json", help="write the map as JSON")
    mp.add_argument("--map", dest="user_map", metavar="MAP.json",
                    help="a map whose pairs override and extend the automatic ones", **_checked(_existing_file))

    b = sub.add_parser("batch", help="retarget every BVH file of a folder tree",
                       description="Retarget every *.bvh file under IN_DIR (recursively, any suffix case) "
                                   "into the same tree under OUT_DIR, on local worker processes or on a "
                                   "Dask cluster. Up-to-date outputs are skipped; bad files are reported "
                                   "and skipped. Exit code 0 when every file succeeded, 1 when some failed.")
    b.add_argument("in_dir", metavar="IN_DIR", help="the folder whose *.bvh files (recursively) are retargeted")
    b.add_argument("out_dir", metavar="OUT_DIR", help="the folder the outputs are written to, in the same tree")
    _target_options(b)
    _solve_options(b)
    _clip_options(b)
    b.add_argument("--workers", default=None, metavar="N",
                   help="local worker processes (default: all cores)", **_checked(_checks()["count"]))
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the files on the Dask cluster at ADDRESS (tcp://HOST:PORT); paths must be "
                        "shared by the workers")
    b.add_argument("--report", metavar="BATCH.json", help="write one entry per file as JSON")
    b.add_argument("--force", action="store_true", help="convert again files whose output is up to date")
    b.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")

    pl = sub.add_parser("plot", help="redraw the curves of a report", description="Draw a report's curves.")
    pl.add_argument("report", metavar="R.json", help="a report written by retarget --report")
    pl.add_argument("-o", "--output", required=True, metavar="P.png", help="the PNG image to write")

    v = sub.add_parser("preview", help="animate a source and its retarget side by side (GIF or MP4)",
                       description="Animate SRC.bvh (grey), rotation copy of it on OUT.bvh's skeleton (the "
                                   "baseline) and OUT.bvh side by side, each on its own floor grid, the camera "
                                   "following the body, planted feet and held contacts marked.")
    v.add_argument("source", metavar="SRC.bvh", help="the source clip")
    v.add_argument("result", metavar="OUT.bvh", help="its retarget (retarget's output)")
    v.add_argument("-o", "--output", required=True, metavar="PREVIEW.gif",
                   help="an animated .gif, or an .mp4 when ffmpeg is on PATH")
    v.add_argument("--start", default=0, metavar="FRAME", help="first clip frame shown (default 0)",
                   **_checked(_checks()["whole"]))
    v.add_argument("--end", default=None, metavar="FRAME",
                   help="clip frame the preview stops before (default: the clip's end)", **_checked(_checks()["count"]))
    v.add_argument("--fps", default=None, **_checked(_checks()["positive"]),
                   help="preview frames per second, played in real time (default: the clip's; a GIF plays at "
                        "most 50, so a faster clip is shown every 2nd, 3rd... frame)")
    v.add_argument("--view", choices=PREVIEW_VIEWS, default="persp", help="camera (default persp)")
    v.add_argument("--width", default=960, metavar="PIXELS", help="width of the animation (default 960)",
                   **_checked(lambda t: _number(t, whole=True, low=64, high=8192)))
    v.add_argument("--up", default=None, help="up axis (x, y, z, -y...); detected from the source when omitted",
                   **_checked(_axis))
    v.add_argument("--quiet", action="store_true", help="no summary line")

    ba = sub.add_parser("blender-addon", help="write the Blender add-on's installable zip",
                        description="Write the zip of the Blender add-on (File > Import > BVH, retargeted), "
                                    "to install in Blender 3.4+ with Edit > Preferences > Add-ons > Install.")
    ba.add_argument("-o", "--output", required=True, metavar="ZIP", help="the zip file to write (e.g. out/addon.zip)")
    return p


#: the preview's views (mocap_retarget.measures.preview.VIEWS; not imported here, so --help stays quick)
PREVIEW_VIEWS = ("side", "front", "top", "persp")


def _target_options(r: argparse.ArgumentParser) -> None:
    g = r.add_argument_group("target skeleton")
    g.add_argument("--scale", default=[], metavar="GROUP=FACTOR",
                   help="scale a body-part group: spine, legs, arms, head, hips, shoulders, all (repeatable)",
                   **_checked(_factor("GROUP"), append=True))
    g.add_argument("--scale-bone", default=[], metavar="JOINT=FACTOR",
                   help="scale the bone that ends at JOINT (repeatable)", **_checked(_factor("JOINT"), append=True))
    g.add_argument("--target", metavar="T.bvh", **_checked(_existing_file),
                   help="a file with the source's joints (its bones are taken), or another character's rig: "
                        "other names, joint counts, rest pose or up axis (the output takes its hierarchy; joints "
                        "matched automatically, see `map`)")
    g.add_argument("--map", dest="map_path", metavar="MAP.json",
                   help="with a rig --target: a joint map (as `map --json` prints) whose pairs override and extend "
                        "the automatic ones", **_checked(_existing_file))
    g.add_argument("--target-up", default=None, metavar="AXIS",
                   help="with a rig --target: its up axis (x, y, z, -y...); found from its motion or rest pose",
                   **_checked(_axis))


def _solve_options(r: argparse.ArgumentParser) -> None:
    g = r.add_argument_group("method")
    g.add_argument("--mode", choices=("rotations", "positions"), default="rotations",
                   help="rotations fitted on the target skeleton (default) or solved positions")
    g.add_argument("--method", choices=("distance", "copy"), default="distance",
                   help="distance-geometry method (default) or plain rotation copy")
    g.add_argument("--solver", choices=("spectral", "lbfgs"), default="spectral",
                   help="per-frame minimiser (spectral: the paper's non-monotone spectral gradient)")
    c = _checks()
    g.add_argument("--tol", default=1e-5, help="relative gradient tolerance (default 1e-5)", **_checked(c["positive"]))
    g.add_argument("--max-iter", default=2000, help="iteration cap per frame (default 2000)", **_checked(c["count"]))
    g.add_argument("--start", choices=("warm", "source"), default="warm",
                   help="warm: previous solution moved by the source motion; source: each frame from the "
                        "source posture")
    g.add_argument("--jobs", default=None, **_checked(c["count"]), help="threads per file: solve, fit and writing (default: all cores on long clips; batch: 1, a worker is a core)")
    g.add_argument("--up", default=None, help="up axis (x, y, z, -y...); detected when omitted", **_checked(_axis))
    q = r.add_argument_group("looking like the source (each part can be switched off; see docs/method.md)")
    q.add_argument("--anchor", **_checked(c["non_negative"]), default=0.2, metavar="W",
                   help="weight holding each joint near the rotation copy where no distance asks otherwise "
                        "(0: off; default 0.2)")
    q.add_argument("--bone-weight", **_checked(c["positive"]), default=8.0, metavar="W",
                   help="priority of bones (and of the pairs the target holds rigid) relative to the paper's (1: the paper; default 8)")
    q.add_argument("--contact-weight", **_checked(c["non_negative"]), default=5.0, metavar="W",
                   help="extra priority of pairs the source holds in contact (0: off; default 5)")
    q.add_argument("--smooth", **_checked(c["non_negative"]), default=0.1, metavar="SECONDS",
                   help="time scale of the low-pass on the method's correction of rotation copy (0: off; "
                        "default 0.1)")
    q.add_argument("--temporal", **_checked(c["non_negative"]), default=0.2, metavar="SECONDS",
                   help="time over which a correction that only the anchor holds may change in the solve: "
                        "each frame is pulled towards the previous one's correction (0: off; default 0.2)")
    q.add_argument("--one-way", dest="both_ways", action="store_false",
                   help="onto another rig: solve the clip forward only, not also from its last frame back "
                        "(half the solve's time; may stay in a shallower local minimum)")
    q.add_argument("--no-foot-lock", dest="foot_lock", action="store_false",
                   help="do not hold planted feet still nor keep feet above the floor")
    q.add_argument("--foot-strength", **_checked(c["fraction"]), default=1.0, metavar="F",
                   help="fraction of the planted-foot sliding removed (default 1)")
    q.add_argument("--refine", **_checked(c["whole"]), default=3, metavar="N",
                   help="onto another rig: steps re-solving the distances on the rig's own upper-body "
                        "rotations (0: off; default 3)")


def _fps(text: str) -> float:
    """--fps N: a positive number of frames per second (ValueError says what is wrong)."""
    return _number(text, low=0, low_open=True, what="a positive number of frames per second")


def _frames(text: str) -> tuple[int | None, int | None]:
    """--frames A:B as (A, B) (:func:`~mocap_retarget.ops.frames.parse_frames`)."""
    from ..ops.frames import parse_frames

    return parse_frames(text)


def _clip_options(r: argparse.ArgumentParser) -> None:
    g = r.add_argument_group("preparing the clip (in this order: frames, fps, mirror, the retarget, then in place "
                             "or root motion; see docs/command-line.md)")
    g.add_argument("--frames", default=None, metavar="A:B", **_checked(_frames),
                   help="keep the source's frames A to B-1, as a Python slice (negative counts from the end, "
                        "either may be left out: 100:, :-30)")
    g.add_argument("--fps", default=None, metavar="N", **_checked(_fps),
                   help="resample to N frames per second (slerp of the joints' rotations between frames)")
    g.add_argument("--mirror", action="store_true",
                   help="swap left and right: the clip reflected across the body's side plane")
    travel = g.add_mutually_exclusive_group()
    travel.add_argument("--in-place", action="store_true",
                        help="take the horizontal travel out: the pelvis stays over its first position")
    travel.add_argument("--root-motion", action="store_true",
                        help="move the travel and the facing onto a root joint on the floor (added above the "
                             "hips, or the rig's own floor root), as game engines read root motion")


def _clip_values(args: argparse.Namespace) -> dict:
    """The clip steps asked for (RetargetOptions fields; none when none is)."""
    given = {"frames": args.frames, "fps": args.fps, "mirror": args.mirror, "in_place": args.in_place,
             "root_motion": args.root_motion}
    return {k: v for k, v in given.items() if v not in (None, False)}


def _quality_options(args: argparse.Namespace) -> dict:
    return {"anchor": args.anchor, "bone_weight": args.bone_weight, "contact_weight": args.contact_weight,
            "smooth": args.smooth, "temporal": args.temporal, "both_ways": args.both_ways,
            "foot_lock": args.foot_lock, "foot_strength": args.foot_strength,
            "refine": args.refine}


# ------------------------------------------------------------------------------ commands
def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _check_output(path: str, inputs: list[str], what: str) -> Path:
    from ..errors import MocapError

    out = Path(path)
    for src in inputs:
        if src and (_same_file(out, Path(src)) or out.resolve() == Path(src).resolve()):
            raise MocapError(f"{path}: {what} would overwrite the input {src}")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise MocapError(f"{path}: directory {parent} does not exist")
    if out.is_dir():
        raise MocapError(f"{path}: is a directory")
    return out


@contextlib.contextmanager
def _progress_file(path: str | None):
    """A ``stage(name, fraction)`` callback writing one flushed line per stage to ``path``
    (None without a path)."""
    if not path:
        yield None
        return
    from ..errors import MocapError

    try:
        fh = open(path, "w", encoding="utf-8")
    except OSError as exc:
        raise MocapError(f"{path}: cannot write the progress file: {exc.strerror or exc}") from None

    def stage(name: str, fraction: float) -> None:
        fh.write(f"{name} {fraction:.2f}\n")
        fh.flush()

    with fh:
        yield stage


def _nothing_to_do(args: argparse.Namespace) -> bool:
    """Whether the run changes nothing but the file's writing: no option that changes the
    skeleton (--scale, --scale-bone, --target) nor the clip (--frames, --fps, --mirror,
    --in-place, --root-motion: :func:`_clip_values`)."""
    return not (args.scale or args.scale_bone or args.target or _clip_values(args))


NOTHING_TO_DO = ("note: nothing to retarget (no --scale, --scale-bone or --target): {output} is the source "
                 "re-expressed on its own skeleton")


def cmd_retarget(args: argparse.Namespace) -> int:
    from .heap import heap_kept
    from .jobs import run_retarget


    inputs = [args.source] + [x for x in (args.target, args.map_path) if x]
    _check_output(args.output, inputs, "output")
    for extra, what in ((args.report, "report"), (args.plot, "plot"), (args.progress_file, "progress file")):
        if extra:
            _check_output(extra, inputs + [args.output], what)
    with heap_kept(), _progress_file(args.progress_file) as stage:  # (heap: see .heap)
        summary = run_retarget(
            args.source, args.output, scales=dict(args.scale), bone_scales=dict(args.scale_bone),
            target_path=args.target, mode=args.mode, method=args.method, solver=args.solver, tol=args.tol,
            max_iter=args.max_iter, start=args.start, n_jobs=args.jobs, up=args.up, report_path=args.report,
            plot_path=args.plot, quiet=args.quiet, command=["mocap-retarget"] + sys.argv[1:],
            extra_options={**_quality_options(args), **_clip_values(args)}, stage=stage, map_path=args.map_path,
            target_up=args.target_up, measure=not args.quiet)  # --quiet without --report or --plot: nothing is measured
    if not args.quiet:
        s = summary["summary"]
        sys.stderr.write(
            f"{args.output}: {s['frames']} frames, distance error median {s['distance_error']['median']:.4g}, "
            f"bone error max {s['bone_error']['max']:.2g}, {s.get('frames_per_second', 0):.0f} frames/s\n")
        for w in summary.get("warnings", []):
            sys.stderr.write(f"warning: {w}\n")
    if _nothing_to_do(args):  # even with --quiet: a user who forgot an option must know
        sys.stderr.write(NOTHING_TO_DO.format(output=args.output) + "\n")
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from .jobs import describe

    info = describe(args.file, up=args.up)
    if args.json:
        import json

        sys.stdout.write(json.dumps(info, indent=1, allow_nan=False) + "\n")
        return EXIT_OK
    out = [f"{args.file}: {info['joints']} joints, {info['channels']} channels, {info['frames']} frames, "
           f"frame time {info['frame_time']:g} s ({info['frame_rate']:.4g} fps), up axis {info['up']}"]
    out.append(f"{'joint':<28} {'parent':<22} {'bone':>9}  {'offset':<30} channels")
    for j in info["joint_list"]:
        off = " ".join(f"{v:.4g}" for v in j["offset"])
        out.append(f"{j['name']:<28} {str(j['parent']):<22} {j['bone_length']:>9.4g}  {off:<30} "
                   f"{' '.join(j['channels'])}" + ("  [moving link]" if j["moving"] else "")
                   + ("  [End Site]" if j["end_site"] is not None else ""))
    out.append("groups:")
    for g, names in info["groups"].items():
        out.append(f"  {g:<10} {', '.join(names) if names else '(none)'}")
    sys.stdout.write("\n".join(out) + "\n")
    return EXIT_OK


def cmd_map(args: argparse.Namespace) -> int:
    import json

    from ..bvh import read_bvh
    from ..files import atomic_write_text
    from ..rig.joint_map import find_map

    if args.output:
        _check_output(args.output, [args.source, args.rig] + ([args.user_map] if args.user_map else []), "map")
    joint_map = find_map(read_bvh(args.source), read_bvh(args.rig), args.user_map,
                         source_label=args.source, rig_label=args.rig)
    text = json.dumps(joint_map.to_json(), indent=1) + "\n"
    if args.output:
        atomic_write_text(args.output, text)
    sys.stdout.write(text if args.json else joint_map.table() + "\n")
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    import json

    from ..errors import MocapError
    from ..measures.plot import plot_report

    try:
        report = json.loads(Path(args.report).read_text(encoding="utf-8"))
    except OSError as exc:
        raise MocapError(f"{args.report}: cannot read: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        line = getattr(exc, "lineno", None)
        raise MocapError(f"{args.report}" + (f":{line}" if line else "") + f": not a JSON report ({exc})") from None
    if not isinstance(report, dict) or not isinstance(report.get("per_frame"), dict):
        raise MocapError(f"{args.report}: not a mocap-retarget report (no 'per_frame')")
    base = report.get("baseline")
    if base is not None and not (isinstance(base, dict) and isinstance(base.get("per_frame"), dict)
                                 and isinstance(base.get("summary"), dict)):
        raise MocapError(f"{args.report}: not a mocap-retarget report ('baseline' has no 'per_frame' and 'summary')")
    _check_output(args.output, [args.report], "plot")
    plot_report(report, args.output)
    return EXIT_OK


def cmd_batch(args: argparse.Namespace) -> int:
    from ..errors import UsageError
    from .batch import run_batch, summary_line

    if args.workers is not None and args.scheduler:
        raise UsageError("--workers and --scheduler are exclusive (the cluster has its own workers)")
    if args.report:
        rep = Path(args.report).resolve()
        if Path(args.in_dir).resolve() in rep.parents:
            raise UsageError(f"{args.report}: the batch never writes inside IN_DIR {args.in_dir}")
        _check_output(args.report, [x for x in (args.target, args.map_path) if x], "report")
    res = run_batch(args.in_dir, args.out_dir, scales=dict(args.scale), bone_scales=dict(args.scale_bone),
                    target_path=args.target, map_path=args.map_path, target_up=args.target_up, mode=args.mode, method=args.method, solver=args.solver,
                    tol=args.tol, max_iter=args.max_iter, start=args.start, up=args.up, n_jobs=args.jobs,
                    extra_options={**_quality_options(args), **_clip_values(args)}, workers=args.workers, scheduler=args.scheduler, force=args.force, report_path=args.report,
                    quiet=args.quiet, command=["mocap-retarget"] + sys.argv[1:])
    failed = res.failed
    for e in failed:  # always listed, even with --quiet: they are the result
        sys.stderr.write(f"failed: {e['error']}\n")
    if not args.quiet:
        sys.stderr.write(summary_line(res.report) + "\n")
    if failed:
        sys.stderr.write(f"mocap-retarget: {len(failed)} of {len(res.entries)} file(s) failed\n")
        return EXIT_DATA
    return EXIT_OK


def cmd_preview(args: argparse.Namespace) -> int:
    from ..measures.preview import check_output_format, write_preview

    check_output_format(args.output)  # a bad suffix, or MP4 without ffmpeg: before any work
    _check_output(args.output, [args.source, args.result], "preview")
    info = write_preview(args.source, args.result, args.output, start=args.start, end=args.end, fps=args.fps,
                         view=args.view, width=args.width, up=args.up)
    if not args.quiet:
        sys.stderr.write(f"{args.output}: {info['frames']} frames (clip frames {info['first']}-{info['last']}) at "
                         f"{info['fps']:.4g} fps, {info['panels']} panels, {info['width']}x{info['height']}\n")
        if info["note"]:
            sys.stderr.write(f"note: {info['note']}\n")
    return EXIT_OK


def cmd_blender_addon(args: argparse.Namespace) -> int:
    from .addon_zip import build_addon_zip

    build_addon_zip(_check_output(args.output, [], "add-on zip"))
    sys.stderr.write(f"{args.output}: install it in Blender with Edit > Preferences > Add-ons > Install\n")
    return EXIT_OK


COMMANDS = {"retarget": cmd_retarget, "info": cmd_info, "map": cmd_map, "plot": cmd_plot, "batch": cmd_batch,
            "preview": cmd_preview, "blender-addon": cmd_blender_addon}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mocap-retarget``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(_negative_frames(sys.argv[1:] if argv is None else list(argv)))
    except SystemExit as exc:
        return int(exc.code or 0)
    if not args.command:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    from ..errors import MocapError, UsageError

    try:
        return COMMANDS[args.command](args)
    except UsageError as exc:  # a bad command line, found after parsing: worded as argparse's own
        sys.stderr.write(f"mocap-retarget {args.command}: error: {exc}\n")
        return exc.exit_code
    except MocapError as exc:
        sys.stderr.write(f"mocap-retarget: error: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("mocap-retarget: interrupted\n")
        return 130
    except MemoryError:
        sys.stderr.write("mocap-retarget: error: out of memory\n")
        return EXIT_DATA
    except Exception as exc:  # never a traceback for the user; MOCAP_RETARGET_DEBUG=1 shows it
        if os.environ.get("MOCAP_RETARGET_DEBUG"):
            raise
        sys.stderr.write(f"mocap-retarget: internal error: {type(exc).__name__}: {exc} "
                         "(set MOCAP_RETARGET_DEBUG=1 for a traceback)\n")
        return EXIT_DATA


def _negative_frames(argv: list[str]) -> list[str]:
    """``--frames -60:`` as ``--frames=-60:`` (argparse takes a value that starts with '-' and is
    not a plain number for an option)."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] == "--frames" and i + 1 < len(argv) and argv[i + 1].startswith("-") and ":" in argv[i + 1]:
            out.append(f"--frames={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def run() -> None:
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run()
