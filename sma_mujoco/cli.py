"""``sma-finger``: command-line entry points (thin: parse, call the library, print)."""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
import warnings
from pathlib import Path

from sma_mujoco import interrupts, progress
from sma_mujoco.constants import DEFAULT_MATERIAL_NAME
from sma_mujoco.io import check_output_dir, check_output_file, write_json_atomic


def _progress(msg: str) -> None:
    progress.write(f"[{time.strftime('%H:%M:%S')}] {msg}")


def cmd_characterize(args: argparse.Namespace) -> int:
    from sma_mujoco.testbed import characterize as ch

    check_output_file(args.json, "--json")
    check_output_dir(args.plots, "--plots")
    t0 = time.perf_counter()
    with progress.Progress(len(ch.STAGES), "characterize", "protocols") as bar:
        stages = progress.Stages(bar)
        result = ch.run_all(progress=stages)
        stages.finish()
    print(ch.format_table(result))
    _warn_overheating(result.get("wire_temperature", {}))
    if args.json:
        write_json_atomic(args.json, result)
        print(f"\nwrote {args.json}")
    if args.plots:
        from sma_mujoco.viz import plots

        out = Path(args.plots)
        _progress("plots: TC1/TC2 transients, hysteresis loops, h vs dT")
        paths = [plots.transients(ch.heating_transients(), out),
                 plots.hysteresis(result["hysteresis"], ch.minor_loops(), out),
                 plots.h_curve(result["h_vs_dt"], out)]
        for p in paths:
            print(f"wrote {p}")
    _progress(f"characterisation done in {time.perf_counter() - t0:.1f} s")
    return 0


def _warn_overheating(report: dict) -> None:
    """One warning line per material whose wires went above their safe temperature."""
    for name, r in report.items():
        if r.get("over_safe"):
            progress.write(f"warning: {name} wires reached {r['max_c']:.0f} °C, above their safe "
                           f"{r['safe_c']:.0f} °C (materials.WireMaterial.safe_temp_c)")


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on built-in defaults; writes everything under OUT/<timestamp>/."""
    from sma_mujoco.finger import FingerParams, trajectories
    from sma_mujoco.studies import rollout, tipforce

    check_output_dir(args.out, "--out")
    params = FingerParams(material=args.material)
    t0 = time.perf_counter()
    out = Path(args.out) / time.strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    interrupts.set_hint(f"what finished is in {out}")
    _progress(f"grip cycles: all postures x paces under a-PID -> {out}")
    rrd = out / "grip_cylindrical_medium.rrd"
    identifications = bundle_identifications(params)
    result = rollout.run_many(trajectories.posture_names(), trajectories.pace_names(), "apid", params=params,
                              identifications=identifications, plots_dir=out / "plots", progress=_progress,
                              threads=args.threads)
    if result.get("interrupted"):
        signum = result.pop("signal", signal.SIGINT)
        write_json_atomic(out / "rollouts.json", result)
        interrupts.set_hint(f"the {len(result['rollouts'])} finished grip cycle(s) are in {out / 'rollouts.json'}")
        raise interrupts.Interrupted(signum)
    write_json_atomic(out / "rollouts.json", result)
    rollout.run_episode("cylindrical", "medium", "apid", params=params, identifications=identifications,
                        rrd_path=rrd)
    _progress("tip-force benchmark")
    tips = tipforce.run_benchmark(progress=_progress, base=params)
    write_json_atomic(out / "tipforce.json", tips)
    if args.characterize:
        ns = argparse.Namespace(json=str(out / "characterization.json"), plots=str(out / "plots"))
        cmd_characterize(ns)
    print("\nGrip cycles (a-PID; formation = every joint within 2 deg of the posture for good)")
    print(rollout.format_table(result))
    print("\nPhalangeal tip force (rigid load cell at the phalanx tip, bundles at max safe current)")
    print(tipforce.format_table(tips))
    print(f"\nresults in {out}/: rollouts.json, tipforce.json, plots/*.png")
    print(f"rerun recording of one grip cycle: {rrd}\n  open it with: sma-finger replay {rrd}")
    _progress(f"demo done in {time.perf_counter() - t0:.0f} s")
    return 0


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``PROG: error: WHAT (see PROG --help)``."""

    def error(self, message: str):  # noqa: D401  (argparse's hook)
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1)


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_at_least(text, 0)


def _int_at_least(text: str, lo: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < lo:
        raise argparse.ArgumentTypeError(f"must be {'positive' if lo == 1 else f'>= {lo}'}, got {value}")
    return value


def thread_count(text: str) -> int:
    """argparse type: threads of a batch, 1 … 4 × the CPUs (``sma_mujoco.sim.batch.check_threads``)."""
    import os

    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    value = _int_at_least(text, 1)
    if value > 4 * cpus:
        raise argparse.ArgumentTypeError(f"must be in 1..{4 * cpus} (at most 4 x the {cpus} CPUs here), got {value}")
    return value


def add_threads_arg(p) -> None:
    """``--threads N``: the batch engine's threads (default: every CPU)."""
    p.add_argument("--threads", type=thread_count, default=None, metavar="N",
                   help="threads stepping the grip cycles at once (mujoco.batch; default: every CPU here)")


def int_range(lo: int, hi: int):
    """argparse type: an integer in [lo, hi]."""
    def parse(text: str) -> int:
        value = _int_at_least(text, lo)
        if value > hi:
            raise argparse.ArgumentTypeError(f"must be in {lo}..{hi}, got {value}")
        return value
    parse.__name__ = f"integer in {lo}..{hi}"
    return parse


def material_arg(text: str):
    """argparse type of ``--material``: a preset name or a TOML file of overrides, parsed here
    into a :class:`~sma_mujoco.wire.materials.WireMaterial` (errors name the file and the key)."""
    from sma_mujoco.wire.materials import parse_material

    try:
        return parse_material(text, where="")  # argparse names the flag
    except (ValueError, OSError) as exc:
        raise argparse.ArgumentTypeError(" ".join(str(exc).split())) from None


def add_material_argument(parser: argparse.ArgumentParser, what: str = "every bundle's wire",
                          default: str | None = DEFAULT_MATERIAL_NAME) -> None:
    """``--material NAME|FILE.toml`` (default: the 150 µm preset)."""
    parser.add_argument("--material", type=material_arg, default=default, metavar="NAME|FILE.toml",
                        help=f"{what}: a preset (150um, 300um) or a TOML file of overrides (pydoc "
                             f"sma_mujoco.wire.materials)" + (f"; default {default}" if default else ""))


def bundle_identifications(params) -> list:
    """The controller models of a finger's bundles for a command: shipped, or cached under
    ``runs/controllers/``, or identified there now (with a progress bar; a few minutes each, once)."""
    from sma_mujoco.control import identify as idf
    from sma_mujoco.studies import artifacts

    missing = artifacts.missing_identifications(params, artifacts.CACHE_DIR)
    if not missing:
        return artifacts.load_bundle_identifications(params, artifacts.CACHE_DIR)
    per_bundle = idf.DEFAULT_LEVELS + len(idf.LOCAL_HEATING_MA) + len(idf.LOCAL_COOLING_MA) + \
        len(idf.DEFAULT_STEP_CURRENTS_MA)
    with progress.Progress(len(missing) * per_bundle, "identify", "steps") as bar:
        def say(msg: str) -> None:
            if msg.startswith("identifying the "):
                bar.say(msg)
                bar.working_on(msg.split(" on the test bed")[0].removeprefix("identifying the "))
            else:
                bar.advance(1, msg)
        return artifacts.load_bundle_identifications(params, artifacts.CACHE_DIR, make_missing=True, progress=say)


def seed_arg(text: str) -> int:
    """argparse type: a seed, an integer in 0 … ``control.kinds.MAX_SEED`` (numpy's range)."""
    from sma_mujoco.control.kinds import MAX_SEED

    return int_range(0, MAX_SEED)(text)


def name_list(text: str, valid, what: str, option: str) -> list[str]:
    """A comma-separated list of names from ``valid``, or ``all`` (every one, in ``valid``'s order);
    an empty list, an unknown name or a name given twice (it would run twice) is a
    ``ValueError`` that names ``option``."""
    valid = list(valid)
    if text == "all":
        return valid
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise ValueError(f"{option} {text!r} names no {what}; valid: {valid} or 'all'")
    bad = [v for v in names if v not in valid]
    if bad:
        raise ValueError(f"{option}: unknown {what} {bad}; valid: {valid} or 'all'")
    twice = sorted({v for v in names if names.count(v) > 1})
    if twice:
        raise ValueError(f"{option} {text!r}: {what} {', '.join(map(repr, twice))} given twice; name each once")
    return names


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="sma-finger",
        description="Simulate SMA-bundle actuators and a prosthetic index finger in MuJoCo. Every figure "
                    "printed comes from running the model; `pydoc sma_mujoco` describes the model, one "
                    "module per stage.",
        epilog="Ctrl-C (or SIGTERM) stops a command cleanly and keeps what finished; a second one stops "
               "it at once.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("characterize", help="run the test-bed protocols MC1-MC7, TC1-TC2, C1",
                       description="Run the study's characterisation protocols on the simulated test bed "
                                   "(8 x 150 um, 66 mm, 21 C still air unless stated) and print the results "
                                   "beside the published targets.")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON (atomically)")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures (transients, hysteresis, h vs dT)")
    p.set_defaults(func=cmd_characterize)

    p = sub.add_parser("demo", help="the main job on built-in defaults (what `make demo` runs)",
                       description="Run the main job on defaults: every grip posture x pace under the a-PID "
                                   "controller, the phalangeal tip-force benchmark and a rerun recording of one "
                                   "grip cycle; print both summary tables; write JSON, PNG and .rrd files under "
                                   "OUT/<timestamp>/.")
    p.add_argument("--out", default="runs", metavar="DIR", help="output root (default: runs)")
    p.add_argument("--characterize", action="store_true",
                   help="also run the test-bed characterisation (adds about a minute; the study's presets)")
    add_material_argument(p)
    add_threads_arg(p)
    p.set_defaults(func=cmd_demo)

    for register in _extensions():
        register(sub)
    return parser


#: The modules that contribute sub-commands, each with ``add_cli(subparsers)``, in --help order.
COMMAND_MODULES = ("sma_mujoco.finger.sizing", "sma_mujoco.control.cli", "sma_mujoco.studies.rollout",
                   "sma_mujoco.studies.limits", "sma_mujoco.studies.tipforce", "sma_mujoco.viz.replay",
                   "sma_mujoco.viz.view",
                   "sma_mujoco.studies.bench", "sma_mujoco.studies.sweep.cli", "sma_mujoco.studies.explore.cli",
                   "sma_mujoco.calibrate.cli")


def _extensions():
    """The sub-commands of :data:`COMMAND_MODULES`.  A module that fails to import, or has no
    ``add_cli``, is an error here: a broken module must not silently lose its command."""
    import importlib

    for name in COMMAND_MODULES:
        mod = importlib.import_module(name)
        if not callable(getattr(mod, "add_cli", None)):
            raise RuntimeError(f"{name} registers no command (it has no add_cli(subparsers))")
        yield mod.add_cli


#: Exceptions that are the user's to fix (a bad value, a missing or unwritable file, a
#: refused state): one line on stderr.  Anything else is a bug and keeps its traceback.
USER_ERRORS = (ValueError, OSError, RuntimeError, ImportError, MemoryError)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, MemoryError):
        text = f"not enough memory ({text})"
    return text


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return f"warning: {category.__name__}: {' '.join(str(message).split())}\n"


_stopped = False  # the last main() ended on a stop (Ctrl-C / SIGTERM)


def _stop_line(prog: str, signum: int) -> int:
    """The one line a stop ends with (what was kept, how to resume); the exit code 128 + signal."""
    from sma_mujoco.io import remove_open_temporaries

    interrupts.acknowledge()
    remove_open_temporaries()
    name = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
    hint = interrupts.hint() or "nothing was written"
    progress.write(f"{prog}: interrupted ({name}); {hint}")
    return 128 + int(signum)


def _renders(argv: list[str]) -> bool:
    """Whether the command line asks for headless rendering (``rollout --video``, or an
    abbreviation argparse accepts), read before any module that imports MuJoCo is loaded:
    the GL backend is fixed at that import (:mod:`sma_mujoco.viz.gl`)."""
    if not argv or argv[0] != "rollout":
        return False
    for arg in argv[1:]:
        if arg == "--":
            break
        option = arg.split("=", 1)[0]
        if len(option) >= 3 and "--video".startswith(option):
            return True
    return False


def main(argv: list[str] | None = None) -> int:
    global _stopped
    _stopped = False
    interrupts.install("sma-finger")  # from the start: the imports of build_parser take a while
    prog = "sma-finger"
    old_format = warnings.formatwarning
    warnings.formatwarning = _warning_line  # one line per warning, no source line
    try:
        if _renders(sys.argv[1:] if argv is None else argv):
            from sma_mujoco.viz import gl  # (imports no MuJoCo)

            gl.select()  # before build_parser imports MuJoCo: it reads MUJOCO_GL once
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        prog = f"sma-finger {args.command}"
        interrupts.install(prog)
        rc = int(args.func(args) or 0)
        interrupts.checkpoint()
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
        return rc
    except KeyboardInterrupt as exc:
        _stopped = True
        return _stop_line(prog, getattr(exc, "signum", signal.SIGINT))
    except BrokenPipeError:
        # the reader went away (`sma-finger replay --info | head`): stop quietly
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except Exception as exc:
        if interrupts.requested():
            # the stop reached the command inside a library call that turned it into an error of
            # its own (a numba compilation, a binding's overload resolution): it is the stop
            _stopped = True
            return _stop_line(prog, interrupts.signal_number() or signal.SIGINT)
        if not isinstance(exc, USER_ERRORS) or os.environ.get("SMA_FINGER_TRACEBACK"):
            raise
        progress.write(f"{prog}: error: {_one_line(exc)}")
        return 2 if isinstance(exc, (ValueError, FileNotFoundError)) else 1
    finally:
        warnings.formatwarning = old_format
        interrupts.uninstall()


def entry() -> None:
    """The console script: :func:`main`, then exit.  After a stop the process leaves without
    the interpreter's finalization (the exit handlers run first): finalization puts the
    default signal handlers back, and a second Ctrl-C arriving then would kill the process
    by the signal instead of ending it with its exit code and line."""
    code = main()
    if _stopped:
        import atexit

        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        atexit._run_exitfuncs()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
