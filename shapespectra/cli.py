"""The ``shapespectra`` command: decompose, filter, spectrum, info, demo."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .decomposition import Decomposition, decompose
from .errors import ShapeSpectraError
from .export import EXPORT_FORMATS, write_mesh
from .mesh import load_mesh
from .params import METHODS, param_types

EXAMPLE_MESH = Path(__file__).parent / "data" / "cow.obj"


def _progress_bar(label: str):
    from tqdm import tqdm

    bar = tqdm(desc=label, unit="step", leave=True, file=sys.stderr)

    def progress(step: int, total: int) -> None:
        bar.total = total
        bar.n = step
        bar.refresh()

    return bar, progress


def cmd_decompose(args: argparse.Namespace) -> int:
    mesh = load_mesh(args.mesh)
    params = {name: getattr(args, name) for name in param_types() if getattr(args, name) is not None}
    bar, progress = _progress_bar(f"{args.method} on {Path(args.mesh).name}")
    try:
        dec = decompose(mesh, method=args.method, progress=progress, solver=args.solver, **params)
    finally:
        bar.close()
    out = args.output or Path(args.mesh).with_suffix(f".{args.method}.npz").name
    dec.save(out)
    print(f"wrote {out}: {dec.n_bands} bands of {len(mesh.vertices):,} vertices ({args.method})")
    if dec.stop_reason:
        print(f"note: {dec.stop_reason}")
    return 0


def _filter_spec(args: argparse.Namespace) -> dict:
    if args.gains is not None:
        return {"gains": [float(g) for g in args.gains.split(",") if g.strip()]}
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
        return {"transfer": json.loads(args.transfer)}
    return {}


def cmd_filter(args: argparse.Namespace) -> int:
    dec = Decomposition.load(args.decomposition)
    spec = _filter_spec(args)
    gains = dec.gains(**spec)
    write_mesh(args.output, dec.synthesize(gains), dec.faces)
    print(f"wrote {args.output} (gains {', '.join(f'{g:.3g}' for g in gains)})")
    return 0


def cmd_spectrum(args: argparse.Namespace) -> int:
    from .plot import save_spectrum

    dec = Decomposition.load(args.decomposition)
    save_spectrum(dec, args.output)
    print(f"wrote {args.output}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    dec = Decomposition.load(args.decomposition)
    n, C = dec.residual.shape
    print(f"method      {dec.method} (algorithm version {dec.version})")
    print(f"vertices    {n:,}   faces {len(dec.faces):,}   channels {C}")
    print(f"params      {json.dumps(dec.params)}")
    print(f"steps run   {dec.steps_run}" + (f"   ({dec.stop_reason})" if dec.stop_reason else ""))
    energies = dec.band_energies
    total = energies.sum() or 1.0
    print(f"\n{'band':>4}  {'t_start':>10}  {'t_end':>10}  {'energy':>10}  share")
    for b, ((t0, t1), e) in enumerate(zip(dec.band_times, energies, strict=True)):
        print(f"{b:>4}  {t0:>10.3g}  {t1:>10.3g}  {e:>10.3g}  {'#' * int(round(40 * e / total))}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Decompose the bundled cow with m3 and write a smoothed and an exaggerated GLB."""
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    mesh = load_mesh(EXAMPLE_MESH)
    bar, progress = _progress_bar("m3 on the example cow")
    try:
        dec = decompose(mesh, method="m3", progress=progress)
    finally:
        bar.close()
    from .plot import save_spectrum

    B = dec.n_bands
    dec.save(out / "cow.m3.npz")
    smooth = np.where(np.arange(B) < B // 2, 0.0, 1.0)  # drop the fine half of the spectrum
    exaggerated = np.where(np.arange(B) >= B // 2, 2.0, 1.0)  # double the coarse details
    write_mesh(out / "cow-original.glb", mesh.vertices, mesh.faces)
    write_mesh(out / "cow-smooth.glb", dec.synthesize(smooth), dec.faces)
    write_mesh(out / "cow-exaggerated.glb", dec.synthesize(exaggerated), dec.faces)
    save_spectrum(dec, out / "cow-spectrum.png")
    for name in (
        "cow.m3.npz",
        "cow-original.glb",
        "cow-smooth.glb",
        "cow-exaggerated.glb",
        "cow-spectrum.png",
    ):
        print(out / name)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from service.serve import serve

    return serve(args.host, args.port, args.workers)


def cmd_batch(args: argparse.Namespace) -> int:
    from .batch_client import run_batch

    params = {name: getattr(args, name) for name in param_types() if getattr(args, name) is not None}
    written = run_batch(
        args.server, args.meshes, args.method, params, _filter_spec(args), args.out, args.format
    )
    for path in written:
        print(path)
    return 0 if len(written) == len(args.meshes) else 1


def _add_filter_flags(p: argparse.ArgumentParser) -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument("--gains", help="comma-separated gain per band, e.g. 0,0,1,1,2")
    group.add_argument("--lowpass", type=float, metavar="T", help="remove detail finer than time T")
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


def _add_param_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("-m", "--method", choices=METHODS, default="m1")
    for name, kind in param_types().items():
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=kind, help=f"method parameter {name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shapespectra",
        description="Nonlinear spectral processing of 3D shapes (Brokman & Gilboa, SSVM 2021).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("decompose", help="decompose a mesh into spectral bands (.npz)")
    p.add_argument("mesh", help="OBJ, PLY, STL, OFF, GLB or glTF file")
    p.add_argument("-o", "--output", help="output .npz (default: MESH.METHOD.npz here)")
    p.add_argument("--solver", choices=("pardiso", "qdldl", "superlu"), help="sparse solver backend")
    _add_param_flags(p)
    p.set_defaults(run=cmd_decompose)

    p = sub.add_parser("filter", help="filter a decomposition and write the mesh")
    p.add_argument("decomposition")
    _add_filter_flags(p)
    p.add_argument("-o", "--output", required=True, help=f"output mesh ({', '.join(EXPORT_FORMATS)})")
    p.set_defaults(run=cmd_filter)

    p = sub.add_parser("spectrum", help="plot S(t) with the band boundaries")
    p.add_argument("decomposition")
    p.add_argument("-o", "--output", required=True, help="image file (.png, .svg, .pdf)")
    p.set_defaults(run=cmd_spectrum)

    p = sub.add_parser("info", help="print a decomposition's method, parameters and band table")
    p.add_argument("decomposition")
    p.set_defaults(run=cmd_info)

    p = sub.add_parser("demo", help="decompose and filter the bundled example mesh")
    p.add_argument("-o", "--output", default="shapespectra-demo", help="output folder")
    p.set_defaults(run=cmd_demo)

    p = sub.add_parser(
        "serve", help="run the HTTP service, its workers and (without REDIS_URL) an embedded Redis"
    )
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, help="worker processes (default: WORKER_COUNT, 1)")
    p.set_defaults(run=cmd_serve)

    p = sub.add_parser(
        "batch", help="upload meshes to a service, decompose and filter them all, save the results"
    )
    p.add_argument("meshes", nargs="+", metavar="MESH")
    p.add_argument("--server", required=True, help="the service's URL, e.g. http://127.0.0.1:8000")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--format", choices=EXPORT_FORMATS, default="glb")
    _add_param_flags(p)
    _add_filter_flags(p)
    p.set_defaults(run=cmd_batch)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ShapeSpectraError, json.JSONDecodeError) as exc:
        print(f"shapespectra: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
