"""Command line: a thin layer over :mod:`sphale.api`.

::

    sphale run CASE [--out DIR] [--set KEY=VALUE ...] [--quiet] [--threads N] [--yes]
    sphale resume DIR [--set KEY=VALUE ...] [--quiet] [--threads N]
    sphale cases
    sphale show CASE [--set KEY=VALUE ...]
    sphale plot DIR
    sphale bench [--quick] [--json FILE]

Exit codes: 0 success, 1 nothing to do (plot: no figure could be drawn) or an error of the code's
(a traceback; under mpiexec the rank named), 2 a bad case file, override or missing file, a run that
cannot fit in memory or (in a batch job, without --yes) would take more than a day, 3 blow-up (last
good checkpoint kept), 130/143 interrupted by SIGINT/SIGTERM (checkpoint written).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_NOTHING = 1
EXIT_CONFIG = 2
EXIT_BLOWUP = 3
EXIT_ERROR = 1  # a distributed run's rank failed on an error of the code's (its traceback printed)

#: seconds a distributed run's rank > 0 leaves rank 0 to say why the run stops and stop every rank
ABORT_WAIT = 10.0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sphale",
        description="SPH-ALE solver for free-surface flows.",
        epilog="CASE is a built-in case name (see 'sphale cases') or the path of a TOML case "
               "file. KEY is a dotted key such as time.t_end, discretisation.dx, jet.speed; "
               "'sphale show CASE' lists them all.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def overrides(q):
        q.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="extend", nargs="+",
                       default=[], help="override a case key, e.g. --set time.t_end=0.1 "
                       "jet.speed=20 (VALUE is a TOML value; 'none' unsets)")

    def running(q):
        q.add_argument("--quiet", action="store_true", help="no progress bar or messages")
        q.add_argument("--threads", type=int, metavar="N", help="Numba threads (default: all)")

    q = sub.add_parser("run", help="run a case", description="Run a case to time.t_end. Before "
                       "anything is allocated the run's size and cost are estimated (particles, memory, steps, "
                       "wall time): a run that cannot fit in memory is refused, one that would take more than a "
                       "day asks for --yes (in a batch job: refused without it).")
    q.add_argument("case", metavar="CASE")
    q.add_argument("--out", metavar="DIR", help="output folder (default runs/<case name>)")
    q.add_argument("--yes", action="store_true", help="start a run estimated to take more than a day without "
                   "asking (as time.accept_long_runs = true)")
    overrides(q)
    running(q)

    q = sub.add_parser("resume", help="continue a run from its last checkpoint",
                       description="Continue the run in DIR from checkpoint.h5 to time.t_end. "
                       "--set may change keys of [time], [output], [scheme], [dual_time].")
    q.add_argument("dir", metavar="DIR")
    overrides(q)
    running(q)

    sub.add_parser("cases", help="list the built-in cases", description="List the cases.")

    q = sub.add_parser("show", help="print the fully resolved configuration of a case",
                       description="Print every key of the resolved configuration with its "
                       "value, unit, meaning and origin. The output is a valid case file.")
    q.add_argument("case", metavar="CASE")
    overrides(q)

    q = sub.add_parser("plot", help="redraw the figures of a run",
                       description="Redraw the run's figures: its case module's plot(), if any, and "
                       "history.png, probes.png, gauges.png, forces.png from the run's CSV files.")
    q.add_argument("dir", metavar="DIR")

    q = sub.add_parser("bench", help="run the benchmark suite",
                       description="Time residual evaluations and RK3 steps (taylor-green 2D/3D, 1 and 2 "
                       "threads) and the jet-plate time to solution; see benchmarks/README.md.")
    from .bench import add_arguments

    add_arguments(q)
    return p


# ---------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------
def _cmd_run(args, solver_cls) -> int:
    from . import api

    cfg = api.load_case(args.case, args.overrides)
    _check_cost(cfg, args)
    out = Path(args.out) if args.out else Path("runs") / cfg.case.name
    api.run(cfg, out_dir=out, quiet=args.quiet, threads=args.threads, solver_cls=solver_cls)
    return EXIT_OK


def _check_cost(cfg, args) -> None:
    """The size and cost estimate before anything is allocated (sphale.estimate): a run that cannot
    fit in memory refused; one that would take more than a day asked about in a terminal (stdin a
    tty, one process), refused in a batch job, unless --yes or time.accept_long_runs."""
    from .config.schema import ConfigError
    from .estimate import LONG_RUN_S, check, wall_text
    from .parallel import comm as mpi

    ranks = mpi._WORLD.size if mpi._WORLD is not None else 1
    est = check(cfg, ranks=ranks, threads=args.threads)
    if not est.long() or args.yes or cfg.time.accept_long_runs:
        return
    what = (f"this run would take {wall_text(est.wall_s)} on this machine (more than {LONG_RUN_S / 3600:.0f} h): "
            f"{est.line()}")
    fix = ("a larger discretisation.dx or a shorter time.t_end makes it shorter; --yes (or time.accept_long_runs = "
           "true) starts it as it is")
    batch = ranks > 1 or not (sys.stdin is not None and sys.stdin.isatty())
    if batch:
        raise ConfigError(f"not started: {what}; a batch job (stdin is not a terminal) does not ask: {fix}",
                          "time.accept_long_runs")
    print(f"{what}\n{fix}", file=sys.stderr)
    try:
        answer = input("start it? [y/N] ")
    except EOFError:
        answer = ""
    if answer.strip().lower() not in ("y", "yes"):
        raise ConfigError("not started (answered no): " + fix, "time.accept_long_runs")


def _cmd_resume(args, solver_cls) -> int:
    from . import api

    api.resume(args.dir, args.overrides, quiet=args.quiet, threads=args.threads,
               solver_cls=solver_cls)
    return EXIT_OK


def _cmd_cases(args, solver_cls) -> int:
    from .cases import case_names, describe

    names = case_names()
    if not names:
        print("no cases available")
        return EXIT_OK
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {describe(name)}")
    return EXIT_OK


def _cmd_show(args, solver_cls) -> int:
    from .cases.loading import load
    from .config.load import describe_config
    from .estimate import describe_estimate

    loaded = load(args.case, args.overrides)
    sys.stdout.write(describe_config(loaded) + describe_estimate(loaded.config))
    return EXIT_OK


def _cmd_plot(args, solver_cls) -> int:
    from .cases import get_case_module
    from .cases.loading import config_from_toml
    from .config.schema import ConfigError

    out = Path(args.dir)
    path = out / "config.toml"
    if not path.is_file():
        raise ConfigError(f"not a run folder: {out} (no config.toml)")
    cfg = config_from_toml(path.read_text())
    module = get_case_module(cfg.case.template)
    fn = getattr(module, "plot", None)
    os.environ.setdefault("MPLBACKEND", "Agg")
    from .plots import plot_run

    drawn = []
    notes = []
    if fn is not None:
        try:
            fn(out)
            drawn.append(f"the case's figures ({cfg.case.template}.plot)")
        except (OSError, ValueError, KeyError, IndexError) as e:  # an interrupted run lacks its files
            notes.append(f"the case's plot() drew nothing: {type(e).__name__}: {e}")
    written, missing = plot_run(out, expect_probes=bool(cfg.probes), expect_gauges=bool(cfg.gauges))
    drawn += [p.name for p in written]
    for line in notes + missing:
        print(f"note: {line}", file=sys.stderr)
    if not drawn:
        print(f"nothing to plot in {out} (open {out / 'snapshots.pvd'} in ParaView)", file=sys.stderr)
        return EXIT_NOTHING
    print(f"figures in {out}: {', '.join(drawn)}", file=sys.stderr)
    return EXIT_OK


def _cmd_bench(args, solver_cls) -> int:
    from .bench import main as bench_main

    return bench_main(args)


_COMMANDS = {"run": _cmd_run, "resume": _cmd_resume, "cases": _cmd_cases, "show": _cmd_show,
             "plot": _cmd_plot, "bench": _cmd_bench}


def _error(text: str) -> None:
    lines = str(text).splitlines() or [""]
    print("error: " + lines[0], file=sys.stderr)
    for line in lines[1:]:
        print(("       " + line) if not line.startswith("  ") else line, file=sys.stderr)


def main(argv: list[str] | None = None, *, solver_cls=None) -> int:
    """Entry point of the ``sphale`` console script; returns the exit code.

    ``solver_cls`` replaces ``sphale.solver.Solver`` (tests use a fake one).
    """
    args = _parser().parse_args(argv)
    code = _main(args, solver_cls)
    from .parallel import comm as mpi

    if code and mpi._WORLD is not None and mpi._WORLD.size > 1:
        # a distributed run: a rank that stops must stop all (the others may wait for it in a
        # collective call). A refusal, blow-up or interrupt is the same on every rank, said (and its
        # summary.json, blowup.vtu written) by rank 0, whose Abort then stops the others: they wait
        # for it (an Abort of theirs cut rank 0's message short, measured), at most ABORT_WAIT seconds
        sys.stderr.flush()
        if mpi._WORLD.rank > 0 and code != EXIT_ERROR:
            import time

            time.sleep(ABORT_WAIT)
        mpi._WORLD.c.Abort(code)
    return code


def _main(args, solver_cls) -> int:
    from .config.schema import ConfigError
    from .parallel import comm as mpi
    from .simulation import BlowUp, Interrupted

    def quiet_rank():  # rank 0 speaks (the communicator exists once a run has started; the launcher's rank before)
        return (mpi._WORLD.rank if mpi._WORLD is not None else mpi.launched_rank()) > 0

    try:
        return _COMMANDS[args.command](args, solver_cls)
    except ConfigError as e:
        if not quiet_rank():
            _error(e)
        return EXIT_CONFIG
    except BlowUp as e:
        if not quiet_rank():
            _error(e)
        return EXIT_BLOWUP
    except Interrupted as e:
        if not quiet_rank():  # (every rank stops at the same step: rank 0 says it)
            print(str(e), file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("interrupted: stopped without writing a checkpoint for the current step "
              "(the last periodic checkpoint, if any, is intact)", file=sys.stderr)
        return 130
    except BrokenPipeError:
        try:
            sys.stdout.close()
        except Exception:
            pass
        return EXIT_OK
    except Exception as e:
        if mpi._WORLD is None:
            raise
        import traceback  # a distributed run: say which rank failed and why, then stop every rank (above)

        from .parallel import watchdog

        notes = [n for n in getattr(e, "__notes__", ()) if n.startswith(("the last checkpoint", "no checkpoint"))]
        resume = f"; {notes[-1]}" if notes else ""
        rank = mpi._WORLD.rank
        if watchdog.is_mpi_error(e):  # most often a peer gone: name it (the watchdog then stays silent)
            lost = watchdog.lost_peers()
            watchdog.over()
            if lost:
                _error(f"{watchdog.lost_text(lost)}: rank {rank} lost it in an MPI call ({e})\n"
                       f"stopping every rank{resume}")
                return EXIT_ERROR
            _error(f"rank {rank} stopped: MPI error: {e}\nstopping every rank{resume}")
        else:
            _error(f"rank {rank} stopped: {type(e).__name__}: {e}\nstopping every rank{resume}")
        print(f"rank {rank}: " + traceback.format_exc(), file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
