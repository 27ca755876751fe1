"""``gesturegen study make|serve|simulate|analyze|power``: human evaluation studies."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from gesturegen.errors import UserError

NAME = "study"
HELP = "human evaluation studies: make stimuli, serve them to raters, simulate, analyze, plan"

INSTALL_HINT = 'pip install "gesturegen[studio]"'
REQUIRED = {"fastapi": "fastapi", "uvicorn": "uvicorn"}  # import name -> distribution
TYPES = ("pairwise", "rating", "match")


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="study_command", metavar="SUBCOMMAND")

    make = sub.add_parser(
        "make",
        help="render the stimuli and write a study folder",
        description="Render one video per stimulus of a balanced design and write the study "
        "folder (study.json, stimuli/, private/key.json, an empty responses.sqlite).",
    )
    make.add_argument("dir", metavar="DIR", help="the study folder to create (new or empty)")
    make.add_argument("--type", required=True, choices=TYPES, dest="study_type")
    make.add_argument(
        "--condition",
        action="append",
        required=True,
        metavar="NAME=PATH",
        help="a condition: a folder of <clip>.npz (gesturegen generate), a corpus folder of "
        "<clip>/motion.npz + audio.wav, or one .npz (repeat for every condition)",
    )
    make.add_argument("--clips", metavar="A,B,...", help="clips to use (default: all in common)")
    make.add_argument("--seed", type=int, default=0, help="seed of the randomisation")
    make.add_argument(
        "--control",
        action="store_true",
        help="match only: add 'which label description fits?' trials from the label tables",
    )
    make.add_argument(
        "--audio-dir", metavar="DIR", help="folder of <clip>.wav for motion files without audio"
    )
    make.add_argument(
        "--checks", type=int, default=2, metavar="N", help="attention checks per rater (default 2)"
    )
    make.add_argument(
        "--sequences",
        type=int,
        metavar="N",
        help="rater sequences (default: one balanced set, 2 x clips for pairwise/match)",
    )
    make.set_defaults(_study=_make)

    serve = sub.add_parser(
        "serve",
        help="serve a study to raters in the browser (extra studio)",
        description="Serve the consent page, the trials and the thank-you page; answers go to "
        "DIR/responses.sqlite. For remote raters put it behind a tunnel or reverse proxy.",
    )
    serve.add_argument("dir", metavar="DIR", help="a folder made by `gesturegen study make`")
    serve.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default: localhost)"
    )
    serve.add_argument("--port", type=int, default=8780, help="port (default 8780)")
    serve.add_argument("--no-browser", action="store_true", help="do not open a browser")
    serve.add_argument("--completion-code", metavar="CODE", help="code shown on the thank-you page")
    serve.set_defaults(_study=_serve)

    sim = sub.add_parser(
        "simulate",
        help="add simulated raters with known condition strengths (planning, tests)",
        description="Answer the study's trials with simulated raters whose preferences follow "
        "known condition strengths (logit scale); stored as source 'simulated'.",
    )
    sim.add_argument("dir", metavar="DIR", help="a folder made by `gesturegen study make`")
    sim.add_argument("--raters", type=int, required=True, metavar="N", help="raters to add")
    sim.add_argument("--seed", type=int, default=0, help="seed of the simulation")
    sim.add_argument(
        "--strength",
        required=True,
        metavar="NAME=VALUE,...",
        help="strength of every condition, e.g. mocap=1,model=0.5",
    )
    sim.add_argument(
        "--careless", type=float, default=0.1, metavar="F", help="share of careless raters"
    )
    sim.add_argument("--noise", type=float, default=1.0, metavar="S", help="answer noise scale")
    sim.set_defaults(_study=_simulate)

    ana = sub.add_parser(
        "analyze",
        help="analyse the responses: ranking, tests, report.json/md, ranking plot",
        description="Exclude raters who fail attention checks, rank the conditions with "
        "bootstrap intervals and significance tests; writes report.json, report.md and "
        "ranking.png/svg into OUT.",
    )
    ana.add_argument("dir", metavar="DIR", help="a study folder with responses")
    ana.add_argument("--out", required=True, metavar="OUT", help="folder for the report")
    ana.add_argument("--boot", type=int, default=1000, metavar="N", help="bootstrap resamples")
    ana.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    ana.set_defaults(_study=_analyze)

    power = sub.add_parser(
        "power",
        help="how many raters a study needs to detect a difference (by simulation)",
        description="Simulate whole studies at several rater counts and report the share that "
        "finds the difference (power), and the raters needed for --power.",
    )
    power.add_argument(
        "--difference",
        type=float,
        required=True,
        metavar="D",
        help="strength difference between the conditions (logit scale)",
    )
    power.add_argument("--type", default="pairwise", choices=TYPES, dest="study_type")
    power.add_argument("--raters", default="4,8,16,32", metavar="N,N,...", help="rater counts")
    power.add_argument("--conditions", type=int, default=2, metavar="K", help="conditions")
    power.add_argument("--clips", type=int, default=4, metavar="N", help="clips per study")
    power.add_argument(
        "--repeats", type=int, default=100, metavar="R", help="simulated studies per count"
    )
    power.add_argument("--power", type=float, default=0.8, metavar="P", help="target power")
    power.add_argument("--seed", type=int, default=0, help="seed of the simulation")
    power.add_argument(
        "--careless", type=float, default=0.1, metavar="F", help="share of careless raters"
    )
    power.set_defaults(_study=_power)


def run(args: argparse.Namespace) -> int:
    handler = getattr(args, "_study", None)
    if handler is None:
        raise UserError("give a subcommand: make, serve, simulate, analyze or power (see --help)")
    return int(handler(args) or 0)


def parse_conditions(items: list[str]) -> dict[str, Path]:
    """``["NAME=PATH", ...]`` -> ``{NAME: PATH}`` in the order given.

    Raises:
        UserError: an item without ``=``, an empty name or path, a name given twice.
    """
    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        name, path = name.strip(), path.strip()
        if not sep or not name or not path:
            raise UserError(f"--condition {item!r}: expected NAME=PATH")
        if name in out:
            raise UserError(f"--condition {name}: given twice")
        out[name] = Path(path)
    return out


def _int_list(text: str, flag: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise UserError(f"{flag} {text!r}: expected whole numbers separated by commas") from None
    if not values or any(v < 1 for v in values):
        raise UserError(f"{flag} {text!r}: expected positive whole numbers, e.g. 4,8,16")
    return values


def _make(args: argparse.Namespace) -> int:
    from gesturegen.study.make import make_study

    conditions = parse_conditions(args.condition)
    clips = None
    if args.clips is not None:
        clips = [c.strip() for c in args.clips.split(",")]
    if args.checks < 0:
        raise UserError(f"--checks must be >= 0, got {args.checks}")
    if args.sequences is not None and args.sequences < 1:
        raise UserError(f"--sequences must be >= 1, got {args.sequences}")
    made = make_study(
        args.dir,
        args.study_type,
        conditions,
        clips,
        seed=args.seed,
        audio_dir=args.audio_dir,
        control=args.control,
        checks_per_sequence=args.checks,
        n_sequences=args.sequences,
        progress=True,
    )
    print(made.summary())
    print(f"next: gesturegen study serve {args.dir}")
    return 0


def _serve(args: argparse.Namespace) -> int:
    missing = [d for m, d in REQUIRED.items() if importlib.util.find_spec(m) is None]
    if missing:
        raise UserError(
            f"study serve needs the studio extra (missing {', '.join(missing)}): {INSTALL_HINT}"
        )
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be 0 to 65535, got {args.port}")
    from gesturegen.study.server import run_study_server

    run_study_server(
        args.dir,
        args.host,
        args.port,
        open_browser=not args.no_browser,
        completion_code=args.completion_code,
    )
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from gesturegen.study.simulate import parse_strengths, simulate_study

    if args.raters < 1:
        raise UserError(f"--raters must be >= 1, got {args.raters}")
    if not 0 <= args.careless <= 1:
        raise UserError(f"--careless must be 0 to 1, got {args.careless}")
    if not args.noise >= 0:
        raise UserError(f"--noise must be >= 0, got {args.noise}")
    result = simulate_study(
        args.dir,
        args.raters,
        args.seed,
        parse_strengths(args.strength),
        careless=args.careless,
        noise=args.noise,
    )
    print(result.summary())
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from gesturegen.study.analysis import analyze_study

    if args.boot < 1:
        raise UserError(f"--boot must be >= 1, got {args.boot}")
    report = analyze_study(args.dir, args.out, n_boot=args.boot, seed=args.seed, progress=True)
    for line in ranking_lines(report):
        print(line)
    out = Path(args.out)
    files = report.get("files") or [out / "report.json", out / "report.md", out / "ranking.png"]
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def ranking_lines(report: dict) -> list[str]:
    """The ranking of an analysis report: a header naming the measure, one line per condition.

    ``report["ranking"]`` rows (best first) hold ``condition``, ``strength`` and its interval
    ``low`` .. ``high`` (None where it cannot be estimated).
    """
    rows = report.get("ranking", [])
    width = max((len(str(r.get("condition", ""))) for r in rows), default=0)
    lines = [f"ranking ({report.get('ranking_measure', 'strength')}):"]
    for i, row in enumerate(rows, 1):
        line = f"  {i}. {str(row.get('condition', '?')):<{width}}  {_fmt(row.get('strength'))}"
        if row.get("low") is not None and row.get("high") is not None:
            line += f"  [{_fmt(row['low'])}, {_fmt(row['high'])}]"
        lines.append(line)
    return lines


def _fmt(value: object) -> str:
    return "n/a" if value is None else f"{value:.3g}" if isinstance(value, float) else str(value)


def _power(args: argparse.Namespace) -> int:
    from gesturegen.study.power import raters_needed

    raters = _int_list(args.raters, "--raters")
    if args.conditions < 2:  # power separates two conditions, whatever the study type
        raise UserError(f"--conditions must be >= 2, got {args.conditions}")
    if args.clips < 1:
        raise UserError(f"--clips must be >= 1, got {args.clips}")
    if args.repeats < 1:
        raise UserError(f"--repeats must be >= 1, got {args.repeats}")
    if not 0 < args.power < 1:
        raise UserError(f"--power must be between 0 and 1, got {args.power}")
    if not 0 <= args.careless <= 1:
        raise UserError(f"--careless must be 0 to 1, got {args.careless}")
    result = raters_needed(
        args.difference,
        args.power,
        raters,
        study_type=args.study_type,
        n_conditions=args.conditions,
        clips=args.clips,
        repeats=args.repeats,
        seed=args.seed,
        careless=args.careless,
        progress=True,
    )
    for point in result.curve:
        print(
            f"{point.raters:4d} raters: power {point.power:.2f} "
            f"(95 % {point.low:.2f}..{point.high:.2f}, {point.repeats} simulated studies)"
        )
    print(result.summary())
    return 0
