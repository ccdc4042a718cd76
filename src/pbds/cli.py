"""The ``pbds`` command line: ``pbds list``, ``pbds demo NAME``, ``pbds bench [WHAT]``.

Errors are one line on stderr and a non-zero exit code (2 for usage, 1 otherwise); ``--debug``
shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pbds.errors import OutputError
from pbds.files import check_output_dir, check_output_file

__all__ = ["main"]

DEMOS: dict[str, str] = {
    "consistency": "Fig. 5a/5b in one panel: PBDS vs RMPflow, three chart schemes on S^2 (PNG)",
    "sphere": "Fig. 5c: 50 trajectories among obstacles on S^2 (PNG, GIF, NPZ, HTML)",
    "planar": "2-D distance attractor among circles and boxes from a grid of starts (PNG)",
    "so3": "SO(3) attitude attractor: angle to goal and body-axis traces (PNG)",
    "mug": "7-DoF Panda grasping a (moving) mug in clutter, --scenario 1..5 (NPZ, PNG, HTML)",
    "velocity-metrics": "Sec. IV-B: velocity-barrier metric vs toggled weight on R (PNG)",
    "shelf": "an MBM bookshelf problem: OMPL plan, plan-guided PBDS, MuJoCo loop (NPZ, PNG, HTML)",
}
BENCHES: dict[str, str] = {
    "perf": "per-call speed, batching and scaling against reference implementations",
    "minima": "local-minima benchmark: PBDS vs APF vs RMPflow on random planar scenes",
    "robustness": "stress suite: generated planar and S^2 scenes, per-class counts",
    "mbm": "MotionBenchMaker Panda problems (--problems DIR): reactive PBDS, mesh-judged",
}
SCENES = {"mug_grasp": "scenarios 1-5 of docs/scenes/mug_grasp.md, or custom placements"}


class CLIError(Exception):
    """A user-facing error: printed as one line."""


def _out_dir(path: str, flag: str = "--out") -> Path:
    """The output folder, checked (not created, nothing written: see ``pbds.files``)."""
    if not path:
        raise CLIError(f"{flag} must not be empty")
    try:
        return check_output_dir(path)
    except OutputError as e:
        raise CLIError(f"{flag}: {e}") from e


def _out_file(path: str, flag: str, suffix: str | None = None) -> Path:
    """An output file named by the user, checked (not created)."""
    if not path:
        raise CLIError(f"{flag} must not be empty")
    if suffix is not None and Path(path).suffix.lower() != suffix:
        raise CLIError(f"{flag} must name a {suffix} file, got {path!r}")
    try:
        return check_output_file(path)
    except OutputError as e:
        raise CLIError(f"{flag}: {e}") from e


def _reject(args: argparse.Namespace, flags: dict[str, str], where: str) -> None:
    """A flag given that does not apply here is an error (flags: attribute -> spelling)."""
    given = [f for a, f in flags.items() if getattr(args, a) is not None]
    if given:
        raise CLIError(f"{given[0]} does not apply to {where}")


def _report(name: str, result: dict[str, Any], formatter: Callable[[dict], str], t0: float) -> None:
    print(formatter(result))
    files = result.get("files", [])
    if isinstance(files, dict):
        files = list(files.values())
    if files:
        print(f"\n{name}: wrote {len(files)} file(s):")
        for f in files:
            print(f"  {f}")
    print(f"({time.perf_counter() - t0:.1f} s)")


def _progress(msg: str) -> None:
    if sys.stderr.isatty():
        print(f"... {msg}", file=sys.stderr, flush=True)


def cmd_list(args: argparse.Namespace) -> int:
    print("demos (pbds demo NAME [--out DIR]):")
    for k, v in DEMOS.items():
        print(f"  {k:17s} {v}")
    print("benchmarks (pbds bench [WHAT]):")
    for k, v in BENCHES.items():
        print(f"  {k:17s} {v}")
    print("scenes (pbds.scenes):")
    for k, v in SCENES.items():
        print(f"  {k:17s} {v}")
    return 0


def _check_demo_flags(args: argparse.Namespace) -> None:
    """Every demo flag validated before any work; flags of other demos are errors."""
    name = args.name
    if name not in DEMOS:
        raise CLIError(f"unknown demo {name!r}; choose from: {', '.join(DEMOS)}")
    if name != "mug":
        _reject(args, {"scenario": "--scenario", "sim": "--sim"}, f"the {name} demo")
    if args.scenario is not None and args.scenario not in (1, 2, 3, 4, 5):
        raise CLIError(f"--scenario must be 1..5, got {args.scenario}")
    if args.sim is None:
        _reject(args, {"video": "--video", "rate": "--rate"}, "a demo without --sim mujoco")
    elif args.sim != "mujoco":
        raise CLIError(f"unknown simulator {args.sim!r}; only 'mujoco' is supported")
    if args.rate is not None and not (np.isfinite(args.rate) and 1.0 <= args.rate <= 1e5):
        raise CLIError(f"--rate must be a control rate in Hz from 1 to 100000, got {args.rate}")
    if args.video is not None:
        _out_file(args.video, "--video", ".mp4")
        _out_file(str(Path(args.video).with_suffix("")) + "_final.png", "--video's snapshot")
        from pbds.sim.render import ffmpeg_executable, gl_backend, gl_backend_problem

        if gl_backend() is None:
            raise CLIError(f"--video: {gl_backend_problem()}")
        if ffmpeg_executable() is None:
            raise CLIError("--video: no ffmpeg (install Debian's ffmpeg or imageio-ffmpeg)")


def cmd_demo(args: argparse.Namespace) -> int:
    _check_demo_flags(args)
    name = args.name
    out = _out_dir(args.out)
    t0 = time.perf_counter()
    _progress(f"running demo {name} into {out}")
    if name in ("consistency", "sphere", "planar", "so3"):
        from pbds.demos import paper

        fn = {
            "consistency": paper.run_consistency,
            "sphere": paper.run_sphere,
            "planar": paper.run_planar,
            "so3": paper.run_so3,
        }[name]
        _report(name, fn(out), paper.format_table, t0)
        return 0
    if name == "shelf":
        import importlib.util

        if importlib.util.find_spec("ompl") is None or importlib.util.find_spec("yaml") is None:
            raise CLIError("pbds demo shelf needs OMPL and PyYAML (pip install 'pbds[plan,mbm]')")
        from pbds.demos import shelf

        _report(name, shelf.run(out), shelf.format_table, t0)
        return 0
    if name == "velocity-metrics":
        from pbds.demos import velocity_metrics

        _report(name, velocity_metrics.run(out), velocity_metrics.format_table, t0)
        return 0
    scenario = 5 if args.scenario is None else args.scenario
    if args.sim:
        from pbds.demos import sim

        rate = 1000.0 if args.rate is None else args.rate
        result = sim.run(scenario, out, video=args.video, rate=rate)
        _report("mug (MuJoCo)", result, sim.format_table, t0)
        return 0
    from pbds.demos import mug

    _report("mug", mug.run(scenario, out), mug.format_table, t0)
    return 0


BENCH_FLAGS = {
    "json": "--json",
    "scenes": "--scenes",
    "per_class": "--per-class",
    "panda": "--panda",
    "markdown": "--markdown",
    "seed": "--seed",
    "problems": "--problems",
    "scenarios": "--scenarios",
    "requests": "--requests",
    "baselines": "--baselines",
    "duration": "--duration",
    "plan": "--plan",
}
BENCH_USES = {
    "perf": ("json",),
    "minima": ("scenes", "seed"),
    "robustness": ("per_class", "panda", "markdown", "seed"),
    "mbm": ("problems", "scenarios", "requests", "baselines", "duration", "plan"),
}
"""Which of ``BENCH_FLAGS`` each benchmark reads (``--quick`` and ``--out``: all of them)."""


def cmd_bench(args: argparse.Namespace) -> int:
    what = args.what or "perf"
    if what not in BENCHES:
        raise CLIError(f"unknown benchmark {what!r}; choose from: {', '.join(BENCHES)}")
    other = {a: f for a, f in BENCH_FLAGS.items() if a not in BENCH_USES[what]}
    _reject(args, other, f"pbds bench {what}")
    t0 = time.perf_counter()
    seed = 0 if args.seed is None else args.seed
    if what == "minima":
        if args.scenes is not None and args.scenes < 1:
            raise CLIError("--scenes must be >= 1")
        out = _out_dir(args.out)
        from pbds.bench import minima

        n = args.scenes if args.scenes is not None else (20 if args.quick else 200)
        result = minima.run(n, seed, out, quick=args.quick)
        _report("bench minima", result, minima.format_table, t0)
        return 0
    if what == "robustness":
        return _bench_robustness(args, seed, t0)
    if what == "mbm":
        return _bench_mbm(args, t0)
    if args.json is not None:
        _out_file(args.json, "--json", ".json")
    out = _out_dir(args.out)
    from pbds.bench import perf

    result = perf.run(quick=args.quick, json_path=args.json, out_dir=str(out))
    _report("bench perf", result, perf.format_table, t0)
    return 0


def _bench_robustness(args: argparse.Namespace, seed: int, t0: float) -> int:
    """``pbds bench robustness``: the stress suite and the Panda perturbations; prints the
    per-class tables and, with ``--markdown PATH`` only, rewrites that file's robustness
    section between its markers (no documentation file is written otherwise)."""
    per = args.per_class if args.per_class is not None else (2 if args.quick else None)
    if per is not None and per < 1:
        raise CLIError(f"--per-class must be >= 1, got {per}")
    panda = args.panda if args.panda is not None else (0 if args.quick else None)
    if panda is not None and panda < 0:
        raise CLIError(f"--panda must be >= 0, got {panda}")
    md = args.markdown
    if md is not None:
        from pbds.bench.robustness import MARK_BEGIN, MARK_END

        path = _out_file(md, "--markdown", ".md")
        if not path.is_file():
            raise CLIError(f"--markdown: no such file {md!r}")
        if not os.access(path, os.R_OK | os.W_OK):
            raise CLIError(f"--markdown: cannot write to {md!r}")
        text = path.read_text()
        if text.count(MARK_BEGIN) != 1 or text.count(MARK_END) != 1:
            raise CLIError(f"--markdown: {md!r} has no robustness section markers")
    out = _out_dir(args.out)
    from pbds.bench import panda_robustness, robustness

    _progress("stress suite: generating and rolling out the scenes")
    result = robustness.run(out, seed=seed, n_per_class=per)
    panda_result = None
    if panda != 0:
        _progress("Panda mug scene under perturbations")
        counts = None if panda is None else (panda,) * len(panda_robustness.CLASSES)
        panda_result = panda_robustness.run(seed, counts)
    command = "pbds bench robustness " + " ".join(args.argv_tail)
    section = robustness.markdown_section(result, panda_result, command.strip())
    print(section)
    if md is not None:
        robustness.write_markdown_section(md, section)
        print(f"\nbench robustness: wrote the robustness section of {md}")
    for f in result.get("files", {}).values():
        print(f"  {f}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


MBM_BASELINES = ("rmpflow", "apf")


def _mbm_requests(text: str | None, quick: bool) -> tuple[int, int]:
    """``--requests A-B`` (or ``N``): 1 <= A <= B (default all; ``--quick``: 1-1)."""
    if text is None:
        return (1, 1) if quick else (1, 9999)
    parts = text.split("-")
    if not (1 <= len(parts) <= 2 and all(p.strip().isdigit() for p in parts)):
        raise CLIError(f"--requests must be A-B or N (problem numbers), got {text!r}")
    a, b = int(parts[0]), int(parts[-1])
    if not 1 <= a <= b:
        raise CLIError(f"--requests needs 1 <= A <= B, got {text!r}")
    return a, b


def _mbm_list(text: str | None, choices: tuple[str, ...], flag: str) -> list[str] | None:
    """A comma-separated ``flag`` value, each item one of ``choices`` (None if absent)."""
    if text is None:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise CLIError(f"{flag} must not be empty")
    for t in items:
        if t not in choices:
            raise CLIError(f"{flag}: unknown name {t!r}; choose from: {', '.join(choices)}")
    return list(dict.fromkeys(items))


def _bench_mbm(args: argparse.Namespace, t0: float) -> int:
    """``pbds bench mbm``: every flag and the problem set checked, then the run (see
    :mod:`pbds.bench.mbm.run`); prints the tables and where the files are."""
    import importlib.util

    from pbds.errors import PBDSError

    for module, package in (("yaml", "pyyaml"), ("mujoco", "mujoco")):
        if importlib.util.find_spec(module) is None:
            raise CLIError(f"pbds bench mbm needs {package} (pip install 'pbds[mbm]')")
    if args.problems is None:
        raise CLIError("pbds bench mbm needs --problems DIR (a folder or a .tar.bz2 archive)")
    from pbds.bench.mbm.loader import SCENARIOS, ProblemSet

    scenarios = _mbm_list(args.scenarios, SCENARIOS, "--scenarios")
    first, last = _mbm_requests(args.requests, args.quick)
    choices = (*MBM_BASELINES, "pbds", "rmpflow-plan") if args.plan else MBM_BASELINES
    baselines = _mbm_list(args.baselines, choices, "--baselines") or []
    if args.plan and importlib.util.find_spec("ompl") is None:
        raise CLIError("pbds bench mbm --plan needs OMPL (pip install 'pbds[plan]')")
    first_name = "pbds-plan" if args.plan else "pbds"
    # plan mode: a long path (cage plans of 10-16 rad) or a replan needs more than 10 s; a
    # run ends early once it rests at its goal (pbds.plan.track.TrackSettings.settle)
    default = 30.0 if args.plan else 10.0
    duration = args.duration if args.duration is not None else (2.0 if args.quick else default)
    if not (np.isfinite(duration) and 0.0 < duration <= 120.0):
        raise CLIError(f"--duration must be in (0, 120] seconds, got {duration}")
    out = _out_dir(args.out)
    try:
        problems = ProblemSet(args.problems)
    except PBDSError as e:
        raise CLIError(f"--problems: {e}") from e
    missing = [s for s in scenarios or () if s not in problems.available]
    if missing:
        raise CLIError(f"--problems: {args.problems!r} has no problems of {', '.join(missing)}")
    selection = problems.select(scenarios or SCENARIOS, first, last)
    if not selection:
        raise CLIError(f"--problems: no problem numbered {first}-{last} in {args.problems!r}")
    from pbds.bench.mbm import run as mbm
    from pbds.bench.mbm.controllers import make_controller

    files, *summaries = mbm.output_files(out, selection, [first_name, *baselines])
    for f in [*(f for fs in files.values() for f in fs), *summaries]:
        _out_file(str(f), "--out")
    try:  # parse every problem before any rollout
        for s, i in selection:
            problems.load(s, i)
    except PBDSError as e:
        raise CLIError(f"--problems: {e}") from e
    _progress(f"{len(selection)} MotionBenchMaker problems into {out}")
    command = "pbds bench mbm " + " ".join(args.argv_tail)
    result = mbm.run(
        problems,
        selection,
        out,
        [first_name, *baselines],
        mbm.Settings(duration=float(duration)),
        make_controller=make_controller,
        command=command.strip(),
    )
    print(mbm.format_tables(result))
    n = len(result["files"])
    print(f"\nbench mbm: wrote {n} files ({len(selection)} trajectories per controller, ", end="")
    print(f"summary.json, summary.md) into {out}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (``pbds ...: error: ...``) and exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="pbds",
        description="Composable geometric motion policies (Pullback Bundle Dynamical Systems).",
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bars (they are drawn on stderr only when it is a terminal)",
    )
    p.add_argument(
        "--pin-cpu",
        action="store_true",
        help="run on one CPU (the first this process may use; taskset for another): a "
        "control loop's setting, see pbds.realtime",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    ls = sub.add_parser("list", help="list demos, benchmarks and scenes")
    ls.set_defaults(func=cmd_list)

    d = sub.add_parser("demo", help="run a demo and write its figures")
    d.add_argument("name", metavar="NAME", help=f"one of: {', '.join(DEMOS)}")
    d.add_argument("--out", default="outputs", help="output directory (default: outputs)")
    d.add_argument("--scenario", type=int, default=None, help="mug: scenario 1..5 (default 5)")
    d.add_argument("--sim", default=None, metavar="ENGINE", help="mug: run in a simulator: mujoco")
    d.add_argument("--video", default=None, metavar="PATH", help="--sim: MP4 of the simulated run")
    d.add_argument(
        "--rate", type=float, default=None, help="--sim: control rate in Hz (default 1000)"
    )
    d.set_defaults(func=cmd_demo)

    b = sub.add_parser("bench", help="run a benchmark (default: perf)")
    b.add_argument("what", nargs="?", metavar="WHAT", help=f"one of: {', '.join(BENCHES)}")
    b.add_argument("--quick", action="store_true", help="a short run (used by the tests)")
    b.add_argument("--json", default=None, metavar="PATH", help="perf: write the results as JSON")
    b.add_argument("--scenes", type=int, default=None, help="minima: number of random scenes")
    b.add_argument("--seed", type=int, default=None, help="minima, robustness: seed (default 0)")
    b.add_argument("--out", default="outputs/bench", help="output directory for files")
    b.add_argument(
        "--per-class",
        type=int,
        default=None,
        metavar="N",
        help="robustness: scenes per class and manifold (default 56: 1,008 scenes)",
    )
    b.add_argument(
        "--panda",
        type=int,
        default=None,
        metavar="N",
        help="robustness: perturbed Panda mug scenes per class (default 12/10/10; 0: skip)",
    )
    b.add_argument(
        "--markdown",
        default=None,
        metavar="PATH",
        help="robustness: a BENCHMARKS.md whose robustness section to rewrite (without it "
        "no documentation file is written)",
    )
    b.add_argument(
        "--problems",
        default=None,
        metavar="DIR",
        help="mbm: the MotionBenchMaker problems, a folder or a .tar.bz2 archive",
    )
    b.add_argument(
        "--scenarios",
        default=None,
        metavar="A,B",
        help="mbm: comma-separated scenarios (default: all seven)",
    )
    b.add_argument(
        "--requests", default=None, metavar="A-B", help="mbm: problem numbers (default: all)"
    )
    b.add_argument(
        "--baselines",
        default=None,
        metavar="LIST",
        help=f"mbm: also run these baselines ({','.join(MBM_BASELINES)}; default none)",
    )
    b.add_argument(
        "--duration",
        type=float,
        default=None,
        help="mbm: rollout duration in s (default 10; with --plan 30, a run "
        "ending early at rest at its goal)",
    )
    b.add_argument(
        "--plan",
        action="store_true",
        default=None,
        help="mbm: plan with OMPL (LBKPIECE1) and track the plan with the reach policy "
        "(pbds.plan; --baselines may then add pbds, the reactive policy, and rmpflow-plan, "
        "RMPflow on the same tasks guided by the same planner)",
    )
    b.set_defaults(func=cmd_bench)
    return p


class _Interrupt:
    """SIGINT while a command runs: the first raises KeyboardInterrupt where Python is (so
    ``pbds.files.atomic_path`` removes its partial file) and is remembered, since a library
    interrupted mid-call may turn it into another exception; a second one exits at once."""

    def __init__(self) -> None:
        self.seen = False

    def __call__(self, signum: int, frame: Any) -> None:
        if self.seen:
            _exit_interrupted()
        self.seen = True
        raise KeyboardInterrupt

    def caused(self, e: BaseException) -> bool:
        """Whether e is the interrupt, or was raised while handling it."""
        chain: BaseException | None = e
        while chain is not None:
            if isinstance(chain, KeyboardInterrupt):
                return True
            chain = chain.__context__
        return self.seen


def _exit_interrupted() -> None:
    """``pbds: interrupted`` and exit status 130 without the interpreter's teardown (JAX's
    and XLA's threads, caught mid-computation, may crash it)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    with contextlib.suppress(Exception):
        os.write(2, b"pbds: interrupted\n")
    os._exit(130)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; ``argv`` None means ``sys.argv[1:]`` (the program itself: then
    an interrupt exits the process with status 130 at once)."""
    program = argv is None
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    what = vars(args).get("what")
    tail = what in ("robustness", "mbm") and what in argv
    args.argv_tail = argv[argv.index(what) + 1 :] if tail else []
    if args.no_progress:
        from pbds import progress

        progress.set_enabled(False)
    interrupt = _Interrupt()
    previous = None
    if program and threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, interrupt)
    try:
        if args.pin_cpu:
            from pbds import realtime

            realtime.pin_cpu()
        return int(args.func(args) or 0)
    except BaseException as e:
        if isinstance(e, SystemExit):
            raise
        if interrupt.caused(e):
            if program:
                _exit_interrupted()
            print("pbds: interrupted", file=sys.stderr)
            return 130
        if not isinstance(e, Exception):
            raise
        if args.debug or os.environ.get("PBDS_DEBUG"):
            raise
        kind = "" if isinstance(e, CLIError) else f"{type(e).__name__}: "
        print(f"pbds: error: {kind}{e}".splitlines()[0], file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


if __name__ == "__main__":
    sys.exit(main())
