"""vibroimpact: simulate a pinned-pinned beam striking a rigid stop, and sweep its parameters.

Commands: simulate, sweep, continue, plot, reproduce, convergence, examples (``vibroimpact
COMMAND --help``).
Every user error (bad scene, bad option, unwritable output) ends as one line on stderr and
exit status 2, before any work starts and without leaving an output file behind; a simulation
that ends with a status other than ok is written, and the command exits with status 1.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

EXIT_USAGE = 2
EXIT_RUN_FAILED = 1
DESCRIPTION = ("Simulate a pinned-pinned Euler-Bernoulli beam striking a rigid stop "
               "(impulse restitution, collocation or penalty impact laws), and sweep its "
               "parameters into netCDF datasets. Vyasarayani, McPhee & Birkett, J. Appl. Mech. "
               "77, 2010.")
EPILOG = ("Run 'vibroimpact COMMAND --help' for a command's options. Scene and sweep files are "
          "TOML; the README lists every key, its default and the allowed values.")


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        message = " ".join(message.splitlines())     # an argument may hold a line break
        self.exit(EXIT_USAGE, f"vibroimpact: error: {message} (see 'vibroimpact --help')\n")


def _build_parser():
    from .scene import METHODS

    parser = _Parser(prog="vibroimpact", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("-V", "--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sim = sub.add_parser("simulate", help="simulate one scene: print its impacts, optionally "
                         "write them to a netCDF dataset",
                         description="Simulate one scene file and print a table of its impacts; "
                         "with -o, also write the whole run to a netCDF dataset.")
    sim.add_argument("scene", help="scene file (TOML), or the name of a shipped example "
                     "(see 'vibroimpact examples')")
    sim.add_argument("-o", "--output", default=None,
                     help="netCDF file to write (default: none, print the table only)")
    sim.add_argument("--t-end", type=float, default=None, metavar="T",
                     help="simulated time, overrides solver.t_end (> 0)")
    sim.add_argument("--method", default=None,
                     help=f"overrides solver.method: one of {', '.join(METHODS)} (exact: closed "
                     "form between events; dopri5 is scipy's RK45 / MATLAB's ode45)")
    sim.add_argument("--dt", type=float, default=None,
                     help="time step for rk4 and scan, overrides solver.dt (> 0)")
    sim.add_argument("--rtol", type=float, default=None,
                     help="relative tolerance of dopri5, overrides solver.rtol (scene default 1e-6)")
    sim.add_argument("--atol", type=float, default=None,
                     help="absolute tolerance of dopri5, overrides solver.atol (scene default 1e-9)")
    sim.add_argument("--quiet", action="store_true",
                     help="print nothing unless the run fails")
    swp = sub.add_parser("sweep", help="run a sweep file (bifurcation or timing) into a netCDF dataset",
                         description="Run a sweep file: a bifurcation diagram over one or two "
                         "scene parameters, or a timing study of laws, methods and modes.")
    swp.add_argument("sweep", help="sweep file (TOML), or the name of a shipped example "
                     "(see 'vibroimpact examples')")
    swp.add_argument("-o", "--output", required=True,
                     help="netCDF file to write (a bifurcation sweep writes it as its chunks "
                     "finish: an interrupted run leaves the finished points in it; a name "
                     "ending in .zarr: a zarr store, pip install 'vibroimpact[zarr]')")
    swp.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                     help="local worker processes (default 1)")
    swp.add_argument("--resume", action="store_true",
                     help="continue an interrupted run: compute only the points not run yet in "
                     "OUTPUT (timing sweeps: reuse the chunks in OUTPUT.parts/)")
    swp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on an existing Dask cluster, e.g. tcp://host:8786")
    swp.add_argument("--dask-local", type=_positive_int, default=None, metavar="N",
                     help="start a local Dask cluster of N worker processes")
    swp.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    _add_continue_parser(sub)
    fig = sub.add_parser("plot", help="draw the figure of a dataset written by vibroimpact "
                         "(its caption beside it, in OUTPUT's stem .txt)",
                         description="Draw the figure of a simulation, sweep or convergence "
                         "dataset; the caption goes beside it (OUTPUT's stem .txt, and the "
                         "image's metadata).")
    fig.add_argument("dataset", help="netCDF file written by 'vibroimpact simulate', 'sweep' "
                                     "or 'convergence'")
    fig.add_argument("-o", "--output", required=True,
                     help="figure file: .png, .pdf, .svg or .jpg")
    fig.add_argument("--over", action="append", default=None, metavar="DATASET",
                     help="with a continuation dataset only: draw over it a bifurcation sweep "
                     "of the same parameter (the brute-force diagram) or another branch; "
                     "may be given several times")
    fig.add_argument("--dpi", type=_positive_int, default=200,
                     help="resolution of a raster figure, 10 to 1000 (default 200)")
    fig.add_argument("--quiet", action="store_true", help="print nothing on success")
    _add_reproduce_parser(sub)
    _add_convergence_parser(sub)
    _add_examples_parser(sub)
    return parser


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid integer {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _check_output_path(path, option="-o", store=False):
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ValueError(f"{option} {path}: directory {directory!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise ValueError(f"{option} {path}: directory {directory!r} is not writable")
    if os.path.isdir(path) and not store:
        raise ValueError(f"{option} {path}: is a directory, expected a file name")


FIGURE_FORMATS = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def _check_figure_path(option, path):
    """A writable figure file name whose extension matplotlib can write."""
    _check_output_path(path, option)
    ext = os.path.splitext(path)[1].lower()
    if ext not in FIGURE_FORMATS:
        raise ValueError(f"{option} {path}: unknown figure format {ext or '(none)'!r} "
                         "(use .png, .pdf, .svg or .jpg)")


def _impact_table(ds, rows=8):
    """A short text table: the first and last impacts."""
    n = ds.sizes["impact"]
    contacts = "contact_duration" in ds      # penalty law: one row per contact
    if n == 0:
        return "no contacts" if contacts else "no impacts"
    lines = [f"{'#':>6} {'start' if contacts else 'time':>18} {'v before':>12} {'v after':>12} "
             f"{'energy after':>14}" + (f" {'duration':>11} {'depth':>11}" if contacts else "")]
    shown = list(range(min(n, rows)))
    if n > rows:
        shown += list(range(max(rows, n - 3), n))
    previous = -1
    for i in shown:
        if i != previous + 1:
            lines.append(f"{'...':>6}")
        previous = i
        row = (f"{i + 1:>6} {ds.impact_time.values[i]:>18.12f} "
               f"{ds.velocity_before.values[i]:>12.6f} {ds.velocity_after.values[i]:>12.6f} "
               f"{ds.energy_after.values[i]:>14.8f}")
        if contacts:
            row += (f" {ds.contact_duration.values[i]:>11.4e} "
                    f"{ds.max_penetration.values[i]:>11.4e}")
        lines.append(row)
    return "\n".join(lines)


def _simulate(args):
    from . import load_scene, simulate
    from .examples import resolve
    from .io import write_netcdf
    from .scene import with_value

    scene = load_scene(resolve(args.scene))
    if args.t_end is not None:
        scene = with_value(scene, "solver.t_end", args.t_end)
    for key in ("dt", "rtol", "atol", "method"):      # method last: rk4/scan need dt set
        if getattr(args, key) is not None:
            scene = with_value(scene, f"solver.{key}", getattr(args, key))
    if args.output is not None:
        _check_output_path(args.output)
    start = time.perf_counter()
    ds = simulate(scene)
    elapsed = time.perf_counter() - start
    if args.output is not None:
        write_netcdf(ds, args.output)
    if not args.quiet:
        print(_impact_table(ds))
        print(_run_summary(ds, elapsed))
        if args.output is not None:
            print(f"wrote {args.output}")
    if ds.attrs["status"] != "ok":
        print(f"vibroimpact: run ended with status {ds.attrs['status']} at t = "
              f"{ds.attrs['t_reached']:.6g}: {ds.attrs['status_message']}", file=sys.stderr)
        return EXIT_RUN_FAILED
    return 0


def _run_summary(ds, elapsed) -> str:
    """Status, impacts and the energy budget of one run, in two lines."""
    a = ds.attrs
    what = "contacts" if a["law"] == "penalty" else "impacts"
    first = (f"status {a['status']}: {a['impacts_total']} {what} up to t = {a['t_reached']:.6g} "
             f"({a['law']}, {a['method']}, {int(sum(ds.mode_simulated.values))} of "
             f"{ds.sizes['mode']} modes simulated) in {elapsed:.3g} s")
    losses = [f"lost at {what} {a['energy_lost_impacts']:.6g}"]
    if a["beam_damping"] > 0:
        losses.append(f"to damping {a['energy_lost_damping']:.6g}")
    if a["forcing_amplitude"] != 0:
        losses.append(f"work of the force {a['work_force']:.6g}")
    return f"{first}\nenergy {a['energy_initial']:.12g} -> {a['energy_final']:.12g}; " + ", ".join(losses)


def _sweep(args):
    from .examples import resolve
    from .sweep import SWEEP_KINDS, checkpoint_dir_for, load_sweep, run_sweep
    from .sweep.zarr_store import is_zarr

    if args.jobs is not None and (args.scheduler is not None or args.dask_local is not None):
        raise ValueError("--jobs cannot be combined with --scheduler/--dask-local "
                         "(the cluster's workers do the work)")
    if args.scheduler is not None and args.dask_local is not None:
        raise ValueError("--scheduler and --dask-local cannot be combined")
    spec = load_sweep(resolve(args.sweep, "sweep"))
    _check_output_path(args.output, store=is_zarr(args.output))
    start = time.perf_counter()
    try:
        ds = run_sweep(spec, jobs=args.jobs or 1, output=args.output, resume=args.resume,
                       scheduler=args.scheduler, dask_local=args.dask_local,
                       progress=not args.quiet)
    except KeyboardInterrupt:
        kept = (f"the finished points are in {args.output}" if SWEEP_KINDS[spec.kind].streams
                else f"finished chunks are kept in {checkpoint_dir_for(args.output)}")
        print(f"vibroimpact: interrupted; {kept}: rerun with --resume to continue",
              file=sys.stderr)
        return 130
    elapsed = time.perf_counter() - start
    if not args.quiet:
        a = ds.attrs
        if a["kind"] == "timing":
            print(f"timing sweep: {ds.sizes['law']} laws x {ds.sizes['solver']} methods x "
                  f"{ds.sizes['modes']} mode counts x {a['repeats']} repeats in {elapsed:.3g} s"
                  + (f" (skipped: {a['skipped']})" if a["skipped"] else ""))
        else:
            print(f"bifurcation sweep: {a['points']} points of {a['parameter']}"
                  + (f" x {a['parameter2']}" if a["parameter2"] else "")
                  + f", continuation {a['continuation']}, in {elapsed:.3g} s; status: {a['statuses']}")
        print(f"wrote {args.output}")
    ds.close()
    return 0


def _plot(args):
    from .io import read_netcdf
    from .plot import caption_path, check_dpi, plot_dataset

    check_dpi(args.dpi)
    for path in [args.dataset] + (args.over or []):
        if not os.path.exists(path):
            raise ValueError(f"{path}: dataset file not found")
    _check_figure_path("-o", args.output)
    over = [read_netcdf(path) for path in args.over or []]
    plot_dataset(read_netcdf(args.dataset), args.output, dpi=args.dpi, over=over)
    if not args.quiet:
        print(f"wrote {args.output} and its caption {caption_path(args.output)}")
    return 0


def _add_continue_parser(sub):
    con = sub.add_parser("continue", help="follow a periodic orbit in one scene parameter "
                         "(pseudo-arclength continuation): multipliers, folds, period "
                         "doublings, Neimark-Sacker points, grazing",
                         description="Continue the periodic orbit of a continuation file "
                         "([continuation]: parameter, start, stop, period; optional state, step, "
                         "max_points) from start towards stop, around folds, and write the "
                         "branch with its multipliers and special points (fold, period_doubling, "
                         "neimark_sacker, grazing) to a netCDF dataset. The branch ends at a "
                         "grazing or on leaving [start, stop]. With switch = \"period_doubling\" "
                         "in [continuation], the doubled orbit is also followed from the first "
                         "located period doubling and written beside it, OUTPUT with _period2p "
                         "before its extension (e.g. branch.nc -> branch_period2.nc for p = 1). "
                         "Impulse and collocation laws, exact method.")
    con.add_argument("continuation", metavar="CONT", help="continuation file (TOML), or the "
                     "name of a shipped example (see 'vibroimpact examples')")
    con.add_argument("-o", "--output", required=True, help="netCDF file to write")
    con.add_argument("--quiet", action="store_true", help="print nothing unless it fails")


def _continue(args):
    from .continuation import load_continuation, run_continuation, write_branch
    from .examples import resolve

    spec = load_continuation(resolve(args.continuation, "continuation"))
    _check_output_path(args.output)
    start = time.perf_counter()
    ds = run_continuation(spec)
    elapsed = time.perf_counter() - start
    write_branch(ds, args.output)
    failed = ds.attrs["end_reason"].startswith(("step too small", "not located"))
    if not args.quiet:
        print(_branch_summary(ds, elapsed))
        print(f"wrote {args.output}")
    if failed:
        print(f"vibroimpact: the branch ended early: {ds.attrs['end_reason']}", file=sys.stderr)
    if spec.switch and not _continue_switched(spec, ds, args):
        return EXIT_RUN_FAILED
    return EXIT_RUN_FAILED if failed else 0


def switched_path(output: str, period: int) -> str:
    """Where ``continue`` writes the doubled branch: OUTPUT with _period{2p} before its
    extension."""
    stem, ext = os.path.splitext(output)
    return f"{stem}_period{2 * period}{ext}"


def _continue_switched(spec, ds, args) -> bool:
    """Follow and write the doubled branch from the first located period doubling; False
    (with the reason on stderr) when there is none or no doubled orbit is found."""
    from .continuation import switch_branch, write_branch

    out = switched_path(args.output, spec.period)
    start = time.perf_counter()
    try:
        doubled = switch_branch(ds, spec=spec)
    except ValueError as exc:
        print(f"vibroimpact: error: {exc}; {out} not written", file=sys.stderr)
        return False
    elapsed = time.perf_counter() - start
    write_branch(doubled, out)
    if not args.quiet:
        print(f"switched at {doubled.attrs['switched_from']}:")
        print(_branch_summary(doubled, elapsed))
        print(f"wrote {out}")
    return True


def _branch_summary(ds, elapsed) -> str:
    """The branch's size, its end and a line per special point."""
    a = ds.attrs
    name = a["parameter"].rsplit(".", 1)[-1]
    lines = [f"branch of period-{a['period']} orbits with {a['impacts_per_orbit']} impacts per "
             f"orbit: {ds.sizes['point']} points in {elapsed:.3g} s; ended: {a['end_reason']}"]
    ratio = f"special_{name}_ratio" in ds
    for i in range(ds.sizes["special"]):
        value = float(ds[f"special_{name}"].values[i])
        where = (f"{a['parameter']} = {value:.10g}"
                 + (f" ({float(ds[f'special_{name}_ratio'].values[i]):.6f} omega_1)" if ratio else ""))
        lines.append(f"  {ds.special_kind.values[i]:<16} at {where}: {ds.special_detail.values[i]}")
    return "\n".join(lines)


def _add_reproduce_parser(sub):
    rep = sub.add_parser("reproduce", help="regenerate Figs. 4-13 of Vyasarayani et al. (2010): "
                         "datasets and PNGs")
    rep.add_argument("figures", nargs="*", metavar="FIGURE",
                     help="fig4 ... fig13 (default: all)")
    rep.add_argument("-o", "--output", required=True, metavar="DIR",
                     help="output folder (created if missing)")
    rep.add_argument("--quick", action="store_true",
                     help="short horizons and a small timing sweep (a smoke test, not the paper)")
    rep.add_argument("--dpi", type=_positive_int, default=110, help="PNG resolution (default 110)")
    rep.add_argument("--sweeps", default=None, metavar="DIR",
                     help="folder with paper/*.toml and fig13_timing.toml (default: the shipped examples)")
    rep.add_argument("--quiet", action="store_true", help="print nothing on success")


def _cmd_reproduce(args):
    from .reproduce import check_names, reproduce

    names = check_names(args.figures)          # unknown names: one-line error before any work
    log = None if args.quiet else print
    start = time.perf_counter()
    written = reproduce(names, args.output, quick=args.quick, dpi=args.dpi,
                        sweeps_dir=args.sweeps, log=log)
    if not args.quiet:
        print(f"reproduced {', '.join(names)}: {len(written)} files in {args.output} "
              f"in {time.perf_counter() - start:.3g} s")
    return 0


def _add_convergence_parser(sub):
    con = sub.add_parser("convergence", help="how many modes a scene needs: run it for each N "
                         "(method exact) and compare each N with the next; a forced scene's "
                         "settled orbit also gets its period and Floquet multipliers per N")
    con.add_argument("scene", help="scene file (TOML) or a shipped example's name (vibroimpact examples)")
    con.add_argument("--modes", default="1..32",
                     help="numbers of modes: an inclusive range 1..32 (default) or a list 1,2,4,8")
    con.add_argument("-o", "--output", default=None, help="output netCDF file (optional)")
    con.add_argument("--tol", default="1e-3",
                     help="agreement tolerance of the changes (default 1e-3)")
    con.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes (default 1)")
    con.add_argument("--t-end", type=float, default=None, help="override solver.t_end")
    con.add_argument("--figure", default=None, metavar="FIG",
                     help="draw energy loss per impact, U and the changes against N (.png, .pdf, .svg)")
    con.add_argument("--quiet", action="store_true", help="print nothing on success")


def _cmd_convergence(args):
    from .convergence import (convergence_scenes, convergence_table, parse_modes,
                              run_convergence, validate_tol, write_convergence)
    from .examples import resolve
    from .plot import plot_convergence
    from .scene import load_scene

    modes = parse_modes(args.modes)
    tol = validate_tol(args.tol)
    scene = load_scene(resolve(args.scene))
    convergence_scenes(scene, modes, args.t_end)          # every N validated before any work
    if args.output is not None:
        _check_output_path(args.output)
    if args.figure is not None:
        _check_figure_path("--figure", args.figure)
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ValueError("--figure needs matplotlib: pip install 'vibroimpact[plot]'") from None
    start = time.perf_counter()
    try:
        ds = run_convergence(scene, modes, tol=tol, t_end=args.t_end, jobs=args.jobs)
    except KeyboardInterrupt:
        print("vibroimpact: interrupted; nothing written", file=sys.stderr)
        return 130
    elapsed = time.perf_counter() - start
    if args.figure is not None:
        plot_convergence(ds, args.figure)
    if args.output is not None:
        write_convergence(ds, args.output)
    if not args.quiet:
        print(convergence_table(ds))
        print(f"{ds.sizes['modes']} runs in {elapsed:.3g} s")
        for path in (args.figure, args.output):
            if path is not None:
                print(f"wrote {path}")
    return 0


def _add_examples_parser(sub):
    ex = sub.add_parser("examples", help="list, print or copy the shipped scene and sweep files")
    actions = ex.add_subparsers(dest="action", parser_class=_Parser)
    show = actions.add_parser("show", help="print one example file")
    show.add_argument("name", help="example name (as listed by 'vibroimpact examples')")
    copy = actions.add_parser("copy", help="copy examples into a folder to edit them")
    copy.add_argument("names", nargs="*", metavar="NAME", help="example names (default: all)")
    copy.add_argument("-o", "--output", required=True, metavar="DIR",
                      help="destination folder (created if missing; no file is overwritten)")
    copy.add_argument("--quiet", action="store_true", help="print nothing on success")


def _run_examples(args):
    from . import examples

    if args.action is None:
        shipped = examples.names()
        width = max(len(name) for name in shipped)
        for name in shipped:
            print(f"{name:<{width}}  {examples.describe(name)}")
    elif args.action == "show":
        print(examples.path(args.name).read_text(), end="")
    else:
        for path in examples.copy(args.names, args.output):
            if not args.quiet:
                print(f"wrote {path}")
    return 0


def main(argv=None):
    parser = _build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from ._version import __version__
        print(__version__)
        return 0
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    from .compiling import show_on_stderr

    show_on_stderr(not getattr(args, "quiet", False))
    try:
        return {"simulate": _simulate, "sweep": _sweep, "continue": _continue, "plot": _plot,
                "reproduce": _cmd_reproduce,
                "convergence": _cmd_convergence, "examples": _run_examples}[args.command](args)
    except BrokenPipeError:          # the reader went away (| head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (ValueError, OSError) as exc:
        from .io import one_line

        print(f"vibroimpact: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
