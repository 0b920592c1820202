"""The ``shapespectra`` command: decompose, filter, spectrum, info, demo.

Methods, their parameters (with defaults and which methods take them), solver backends and output
formats come from the registries. Other packages add commands through the ``shapespectra.commands``
entry-point group: each entry is a function ``add(subparsers)`` (the service adds ``batch``, the
supervisor ``serve``), so the library never imports them.
"""

from __future__ import annotations

import argparse
import json
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Literal, get_args, get_origin

from .decomposition import Decomposition, decompose
from .errors import MissingExtra, ParameterError, ShapeSpectraError
from .formats import EXPORT_FORMATS, READERS, write_mesh
from .intake import load_mesh
from .methods import DEFAULT_METHOD, METHODS
from .parts import check_method, decompose_parts, glb_parts
from .solver import BACKENDS

EXAMPLE_MESH = Path(__file__).parent / "data" / "cow.obj"


def _progress_bar(label: str):
    from tqdm import tqdm

    bar = tqdm(desc=label, unit="step", leave=True, file=sys.stderr)

    def progress(step: int, total: int) -> None:
        bar.total = total
        bar.n = step
        bar.refresh()

    return bar, progress


def method_params(args: argparse.Namespace) -> dict:
    """The method parameters given on the command line."""
    return {name: getattr(args, name) for name in parameter_flags() if getattr(args, name, None) is not None}


def cmd_decompose(args: argparse.Namespace) -> int:
    mesh = load_mesh(args.mesh)
    parts = None
    if args.parts == "each":
        check_method(args.method)
        if mesh.report.get("format") == "glb":
            parts = glb_parts(Path(args.mesh).read_bytes(), mesh)
        else:
            print(
                f"note: {Path(args.mesh).name} is not a GLB, whose scene tells its meshes apart: decomposed together"
            )
    bar, progress = _progress_bar(f"{args.method} on {Path(args.mesh).name}")
    try:
        params = method_params(args)
        if parts is None:
            dec = decompose(mesh, method=args.method, progress=progress, solver=args.solver, **params)
        else:
            dec = decompose_parts(mesh, parts, args.method, progress, args.solver, **params)
    finally:
        bar.close()
    out = args.output or Path(args.mesh).with_suffix(f".{args.method}.npz").name
    dec.save(out)
    print(f"wrote {out}: {dec.n_bands} bands of {len(mesh.vertices):,} vertices ({args.method})")
    if dec.stop_reason:
        print(f"note: {dec.stop_reason}")
    return 0


def filter_spec(args: argparse.Namespace) -> dict:
    """``{"gains": [...]}``, ``{"transfer": {...}}`` or ``{}`` (all-pass) from the filter flags."""
    if args.gains is not None:
        try:
            return {"gains": [float(g) for g in args.gains.split(",") if g.strip()]}
        except ValueError:
            raise ParameterError("gains", f"must be comma-separated numbers, got {args.gains!r}") from None
    if args.lowpass is not None:
        return {"transfer": {"kind": "lowpass", "cutoff": args.lowpass}}
    if args.highpass is not None:
        return {"transfer": {"kind": "highpass", "cutoff": args.highpass}}
    if args.bandpass is not None:
        return {"transfer": {"kind": "bandpass", "t1": args.bandpass[0], "t2": args.bandpass[1]}}
    if args.bandstop is not None:
        return {"transfer": {"kind": "bandstop", "t1": args.bandstop[0], "t2": args.bandstop[1]}}
    if args.exaggerate is not None:
        t1, t2, gain = args.exaggerate
        return {"transfer": {"kind": "bandpass", "t1": t1, "t2": t2, "gain": gain, "stop": 1.0}}
    if args.transfer is not None:
        try:
            return {"transfer": json.loads(args.transfer)}
        except json.JSONDecodeError as exc:
            raise ParameterError("transfer", f"is not valid JSON ({exc})") from None
    if args.allpass:
        return {}
    raise ParameterError(
        "filter",
        "give one of --gains, --lowpass, --highpass, --bandpass, --bandstop, --exaggerate, "
        "--transfer, or --allpass for the unfiltered shape",
    )


def cmd_filter(args: argparse.Namespace) -> int:
    dec = Decomposition.load(args.decomposition)
    gains = dec.gains(**filter_spec(args))
    filtered = dec.filtered(gains, untangle=not args.no_untangle)
    write_mesh(args.output, filtered.vertices, dec.faces)
    untangled = (
        f"; untangled {filtered.faces_found:,} tangled faces by moving {filtered.vertices_moved:,} vertices"
        if filtered.faces_found
        else ""
    )
    print(f"wrote {args.output} (gains {', '.join(f'{g:.3g}' for g in gains)}{untangled})")
    return 0


def cmd_spectrum(args: argparse.Namespace) -> int:
    from .plot import save_spectrum

    dec = Decomposition.load(args.decomposition)
    save_spectrum(dec.table, args.output)
    print(f"wrote {args.output}")
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    from .paper import FIGURES, run_figures
    from .paper.render import require_matplotlib

    require_matplotlib()  # (before any figure's work: the panels need it)
    for name in args.figures:
        if name != "all":
            FIGURES.lookup(name)
    results = run_figures(args.figures, args.out, args.mesh, smoke=args.smoke)
    for name, result in results.items():
        print(f"{name}: {result['seconds']:.1f} s, {Path(args.out) / name}.json")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    dec = Decomposition.load(args.decomposition)
    n, C = dec.n_vertices, dec.residual.shape[1]
    print(f"method      {dec.method} (algorithm version {dec.version})")
    print(f"vertices    {n:,}   faces {len(dec.faces):,}   channels {C} (bands on {dec.table.bands_on})")
    print(f"params      {json.dumps(dec.params)}")
    print(f"steps run   {dec.steps_run}" + (f"   ({dec.stop_reason})" if dec.stop_reason else ""))
    print(f"solver      {dec.solver or 'not recorded'}")
    checks = dec.table.checks
    if checks:
        print(
            f"checked     all-pass {checks['allpass_error']:.2g} of the shape's size, "
            f"largest band {checks['largest_band']:.3g} shapes"
        )
    energies = dec.band_energies
    total = energies.sum() or 1.0
    print(f"\n{'band':>4}  {'t_start':>10}  {'t_end':>10}  {'energy':>10}  share")
    for b, ((t0, t1), e) in enumerate(zip(dec.band_times, energies, strict=True)):
        print(f"{b:>4}  {t0:>10.3g}  {t1:>10.3g}  {e:>10.3g}  {'#' * int(round(40 * e / total))}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Decompose the bundled cow with m3 and write it smoothed and exaggerated (the presets)."""
    from .plot import save_spectrum

    def spectrum(path: Path) -> bool:
        try:
            save_spectrum(dec.table, path)
        except MissingExtra as exc:  # a library-only install: the meshes are what the demo is for
            print(f"{path.name} not drawn: {exc}", file=sys.stderr)
            return False
        return True

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    mesh = load_mesh(EXAMPLE_MESH)
    bar, progress = _progress_bar("m3 on the example cow")
    try:
        dec = decompose(mesh, method="m3", progress=progress)
    finally:
        bar.close()
    presets = dec.table.presets()
    written = {
        "cow.m3.npz": lambda path: dec.save(path),
        "cow-original.glb": lambda path: write_mesh(path, mesh.vertices, mesh.faces),
        "cow-smooth.glb": lambda path: write_mesh(path, dec.filtered(presets["smooth"]).vertices, dec.faces),
        "cow-exaggerated.glb": lambda path: write_mesh(
            path, dec.filtered(presets["exaggerate"]).vertices, dec.faces
        ),
        "cow-spectrum.png": spectrum,
    }
    for name, write in written.items():
        if write(out / name) is not False:
            print(out / name)
    return 0


def add_filter_flags(p: argparse.ArgumentParser) -> None:
    """The filter options (one of them, or ``--allpass``)."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("--gains", help="comma-separated gain per band, finest first, e.g. 0,0,1,1,2")
    group.add_argument("--lowpass", type=float, metavar="T", help="remove detail finer than time T (smooth)")
    group.add_argument("--highpass", type=float, metavar="T", help="keep only detail finer than time T")
    group.add_argument("--bandpass", type=float, nargs=2, metavar=("T1", "T2"), help="keep only times T1..T2")
    group.add_argument("--bandstop", type=float, nargs=2, metavar=("T1", "T2"), help="remove times T1..T2")
    group.add_argument(
        "--exaggerate",
        type=float,
        nargs=3,
        metavar=("T1", "T2", "GAIN"),
        help="multiply times T1..T2 by GAIN, keep the rest",
    )
    group.add_argument(
        "--transfer",
        help='a transfer function as JSON, e.g. \'{"kind": "piecewise", "points": [[0, 2], [0.01, 1]]}\'',
    )
    group.add_argument("--allpass", action="store_true", help="no filter: every gain 1 (the input back)")
    p.add_argument(
        "--no-untangle",
        action="store_true",
        help="keep the faces the filter turns over (default: they are mended, moving only the vertices around them)",
    )


def parameter_flags() -> dict[str, dict]:
    """Every parameter of every method: its argparse options, with a help naming defaults and methods."""
    flags: dict[str, dict] = {}
    descriptions: dict[str, list[str]] = {}
    for method in METHODS.values():
        for name, field in method.Params.model_fields.items():
            entry = flags.setdefault(name, {"defaults": {}})
            descriptions.setdefault(name, []).append(field.description or name)
            entry["defaults"].setdefault(_shown(field.default), []).append(method.name)
            annotation = field.annotation
            if get_origin(annotation) is Literal:
                choices = list(get_args(annotation))  # every method's, where they share a name
                entry.update(
                    type=type(choices[0]), choices=list(dict.fromkeys([*entry.get("choices", []), *choices]))
                )
            else:
                types = [a for a in get_args(annotation) if a is not type(None)] or [annotation]
                entry["type"] = types[0]
    for name, entry in flags.items():
        defaults = entry.pop("defaults")
        said = descriptions[name]
        given = {value: methods for value, methods in defaults.items() if value is not None}
        uses = (
            "default " + "; ".join(f"{value} ({', '.join(methods)})" for value, methods in given.items())
            if given
            else "for " + ", ".join(defaults[None])
        )
        entry["help"] = f"{max(said, key=said.count)}; {uses}"
    return flags


def _shown(value) -> str | None:
    if value is None:
        return None
    return f"{value:g}" if isinstance(value, float) else str(value)


def add_param_flags(p: argparse.ArgumentParser) -> None:
    """``-m/--method`` and every method parameter as ``--name``."""
    summaries = "; ".join(f"{m.name}: {m.summary}" for m in METHODS.values())
    p.add_argument(
        "-m",
        "--method",
        choices=list(METHODS),
        default=DEFAULT_METHOD,
        help=f"default {DEFAULT_METHOD}. {summaries}",
    )
    group = p.add_argument_group("method parameters (each applies to the methods named in its help)")
    for name, options in parameter_flags().items():
        metavar = None if "choices" in options else name.upper()
        group.add_argument(f"--{name.replace('_', '-')}", dest=name, metavar=metavar, **options)


class OneLineParser(argparse.ArgumentParser):
    """A parser whose mistakes are one line on stderr and exit 2 (argparse prints its whole usage
    first); its subcommands' parsers are of this class too."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="shapespectra",
        description="Nonlinear spectral processing of 3D shapes (Brokman & Gilboa, SSVM 2021).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    formats = ", ".join(EXPORT_FORMATS)

    p = sub.add_parser("decompose", help="decompose a mesh into spectral bands (.npz)")
    p.add_argument("mesh", help=f"a mesh file: {', '.join(READERS)}")
    p.add_argument("-o", "--output", help="output .npz (default: MESH.METHOD.npz here)")
    p.add_argument(
        "--solver", choices=BACKENDS, help="sparse solver backend (default: the fastest installed)"
    )
    p.add_argument(
        "--parts",
        choices=("together", "each"),
        default="together",
        help="a GLB scene of several meshes as one shape (default), or each mesh on its own (the flows)",
    )
    add_param_flags(p)
    p.set_defaults(run=cmd_decompose)

    p = sub.add_parser("filter", help="filter a decomposition and write the mesh")
    p.add_argument("decomposition", help="a .npz written by `shapespectra decompose`")
    add_filter_flags(p)
    p.add_argument(
        "-o", "--output", required=True, help=f"output mesh; the format follows the suffix ({formats})"
    )
    p.set_defaults(run=cmd_filter)

    p = sub.add_parser("spectrum", help="plot S(t) with the band boundaries")
    p.add_argument("decomposition")
    p.add_argument("-o", "--output", required=True, help="image file (.png, .svg, .pdf)")
    p.set_defaults(run=cmd_spectrum)

    p = sub.add_parser("info", help="print a decomposition's method, parameters and band table")
    p.add_argument("decomposition")
    p.set_defaults(run=cmd_info)

    p = sub.add_parser("demo", help="decompose and filter the bundled example mesh")
    p.add_argument(
        "-o", "--output", default="shapespectra-demo", help="output folder (default shapespectra-demo)"
    )
    p.set_defaults(run=cmd_demo)

    p = sub.add_parser("paper", help="the paper's figures, drawn and their claims measured (PNG and JSON)")
    p.add_argument(
        "figures", nargs="*", default=["all"], metavar="FIGURE", help="fig1 ... fig6, or all (default)"
    )
    p.add_argument("-o", "--out", required=True, help="output folder")
    p.add_argument("--mesh", help="run every figure on this mesh instead of the paper's")
    p.add_argument(
        "--smoke", action="store_true", help="every figure small, in seconds (the test suite's run)"
    )
    p.set_defaults(run=cmd_paper)

    for entry in entry_points(group="shapespectra.commands"):
        entry.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ShapeSpectraError as exc:
        print(f"shapespectra: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f" {exc.filename}" if exc.filename else ""
        print(f"shapespectra: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("shapespectra: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
