"""The ``twomass`` command: one module per command (``add`` its parser, ``run`` its body),
the option groups they share in :mod:`twomass.cli.options`.

Exit codes (a contract other tools and the tests rely on): 0 a result, 1 no
design exists (the reason on stderr, or in the JSON), 2 bad input (one line on
stderr naming the problem).
"""

from __future__ import annotations

import sys

#: A Ctrl-C that came while the command was still loading (before main can answer it).
_EARLY_INTERRUPT = []


def _hold_early_interrupt(signum, frame) -> None:
    _EARLY_INTERRUPT.append(signum)


# The command's own process (the console script, or python -m twomass.cli): from here until main
# takes over, a Ctrl-C is held and answered by main as an interruption, not a traceback from the
# middle of an import. First thing, with the C module alone (``signal`` itself takes milliseconds
# to import); a library importing twomass.cli keeps its own handler.
if sys.argv and sys.argv[0].replace("\\", "/").rsplit("/", 1)[-1] in ("twomass", "-m"):
    import _signal

    try:
        _signal.signal(_signal.SIGINT, _hold_early_interrupt)
    except ValueError:  # not the main thread
        pass

import argparse  # noqa: E402
import signal  # noqa: E402

#: A Ctrl-C that came while the command ran, whether or not its KeyboardInterrupt reached main.
_INTERRUPTED = []


def _interrupt(signum, frame) -> None:
    """Ctrl-C while the command runs: a KeyboardInterrupt, remembered (one raised inside a callback,
    as during an import's clean-up, is swallowed by Python; main still ends as interrupted)."""
    _INTERRUPTED.append(signum)
    raise KeyboardInterrupt


def _unraisable(hook):
    """``sys.unraisablehook`` that keeps a KeyboardInterrupt raised in a callback quiet (main answers
    it in one line) and passes anything else to ``hook``."""

    def quiet(unraisable) -> None:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            hook(unraisable)

    return quiet


from twomass.cli import (  # noqa: E402
    analyze,
    compare,
    design,
    feedback,
    identify,
    loop,
    monte_carlo,
    report,
    rig_run,
    rig_sim,
    simulate,
    sweep,
)
from twomass.cli.options import EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_OK, BadInput, Parser  # noqa: E402

__all__ = ["main", "build_parser"]

#: (command, rig sub-command) -> the module that runs it
_COMMANDS = {
    ("design", None): design,
    ("compare", None): compare,
    ("feedback", None): feedback,
    ("simulate", None): simulate,
    ("analyze", None): analyze,
    ("identify", None): identify,
    ("rig-sim", None): rig_sim,
    ("sweep", None): sweep,
    ("monte-carlo", None): monte_carlo,
    ("loop", None): loop,
    ("report", None): report,
    ("rig", "run"): rig_run,
}


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="twomass", description="Rest-to-rest input design for a two-mass oscillator with friction"
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=Parser)

    for command in (design, compare, feedback, simulate, analyze, identify, rig_sim, sweep, monte_carlo, rig_run,
                    loop, report):
        command.add(sub)  # in this order in --help
    return parser


def main(argv=None) -> int:
    if signal.getsignal(signal.SIGINT) is _hold_early_interrupt:  # main answers Ctrl-C from here on
        signal.signal(signal.SIGINT, _interrupt)
        sys.unraisablehook = _unraisable(sys.unraisablehook)
    if _EARLY_INTERRUPT:
        print("twomass: interrupted (before the command started; nothing was done)", file=sys.stderr)
        return EXIT_INFEASIBLE
    try:
        parser = build_parser()  # inside: a Ctrl-C while the parser is built is an interruption too
        from twomass.core.threads import limit_process

        limit_process()  # one BLAS thread per process (TWOMASS_BLAS_THREADS to change), before numpy loads
        args = parser.parse_args(argv)
        if args.version:
            from twomass import __version__

            print(__version__)
            return EXIT_OK
        command = _COMMANDS.get((args.command, getattr(args, "rig_command", None)))
        if command is None:
            parser.print_help()
            return EXIT_BAD_INPUT
        code = command.run(args)
        sys.stdout.flush()  # inside the try: a reader that went away is met here, not at exit
        if _INTERRUPTED:  # a Ctrl-C Python swallowed in a callback: the result may be cut short
            print("twomass: interrupted (the output above may be incomplete)", file=sys.stderr)
            return EXIT_INFEASIBLE
        return code
    except BrokenPipeError:
        # the reader of stdout went away (| head): end quietly, no traceback and no error line;
        # the rest of the output goes nowhere, and exit 1 says the output was cut short
        _stdout_to_devnull()
        return EXIT_INFEASIBLE
    # BadInput, a file that cannot be read or written, and ValueError (RunSetError and the like):
    # refused before any work, nothing written; one line, exit 2
    except (BadInput, OSError, ValueError) as exc:
        print(f"twomass: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        # a second Ctrl-C held back during a safe stop lands once it is done: the stop has
        # already happened and been reported, so end as an abort, not with a traceback
        print("twomass: interrupted", file=sys.stderr)
        return EXIT_INFEASIBLE
    except Exception:
        if _INTERRUPTED:  # a Ctrl-C inside an import that the module turned into its own error
            print("twomass: interrupted", file=sys.stderr)
            return EXIT_INFEASIBLE
        raise
    finally:
        _quiet_exit_after_hardware(argv)


def _stdout_to_devnull() -> None:
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no file descriptor (a captured stdout)
        pass


def _quiet_exit_after_hardware(argv) -> None:
    """After a command that drove the motor, ignore Ctrl-C while the process exits.

    The stop is done and reported by then; a late second Ctrl-C must not turn the
    exit into a traceback or a kill by signal. (Only for the rig commands, which run
    as their own process: the ``twomass`` command.)
    """
    import signal
    import threading

    words = sys.argv[1:] if argv is None else list(argv)
    if threading.current_thread() is threading.main_thread() and words[:1] in (["rig"], ["identify"]):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
