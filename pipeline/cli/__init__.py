"""The ``spinsail`` command: a click group with one subcommand per stage.

Each stage's commands live in their own module in this package and are
registered below. The group is the one error boundary of the CLI: every
failure leaves through :class:`_Group.invoke` as one line on stderr and one of
the exit codes in :data:`EXIT_CODES` (docs/errors.md says more).

The group imports a command's module only when that command runs (or its own help or
completion is asked for): the modules import numpy, pandas, numba and matplotlib, which
would make ``spinsail --help`` and every TAB completion take seconds. The group's help
and the completion of command names come from :data:`_STAGES` alone.
"""

from __future__ import annotations

import atexit
import datetime
import errno
import importlib
import logging
import os
import sys
import tempfile
import traceback
from collections.abc import Iterator, MutableMapping
from pathlib import Path

import click

from spinsail import __version__
from spinsail.core.arguments import BadValue
from spinsail.core.errors import InputError

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a Ctrl-C
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_CHECK_FAILED: "a check ran and failed (spinsail check, fmm table2, mpm check, a sweep with failed runs)",
    EXIT_BAD_INPUT: "bad input or usage: a file, row, key or option, named on stderr",
    EXIT_INTERNAL: "internal error (a bug): the traceback is in the log file named on stderr",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); no output was written under its final name",
}
# Where the traceback of an internal error goes: this folder, else the system's temporary folder.
LOG_DIR_ENV = "SPINSAIL_LOG_DIR"


class _OneLineError(click.ClickException):
    """An error shown as one line on stderr, ``spinsail: PREFIX message``, with its own exit code."""

    prefix = ""

    def show(self, file=None) -> None:
        click.echo(f"spinsail: {self.prefix}{_one_line(self.format_message())}", err=True)


class BadInput(_OneLineError):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = EXIT_BAD_INPUT
    prefix = "error: "


class CheckFailed(_OneLineError):
    """A check that ran and failed: exit code 1."""

    exit_code = EXIT_CHECK_FAILED
    prefix = "check failed: "


class Interrupted(_OneLineError):
    """Ctrl-C: exit code 130."""

    exit_code = EXIT_INTERRUPTED


class InternalError(_OneLineError):
    """An error the code did not expect (a bug): exit code 3, the traceback in a log file."""

    exit_code = EXIT_INTERNAL
    prefix = "internal error: "


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _os_error_message(exc: OSError) -> str:
    """One line for an OSError: the path, what went wrong, what to do."""
    # Writes name their destination (spinsail.core.atomic); an error that names no file says so.
    path = exc.filename if exc.filename is not None else "(no file named)"
    if exc.filename2 is not None:
        path = f"{path} -> {exc.filename2}"
    what = exc.strerror or str(exc)
    hints = {
        errno.EACCES: "check the permissions of the file and its folder, or choose another path",
        errno.EPERM: "check the permissions of the file and its folder, or choose another path",
        errno.EROFS: "the file system is read-only; choose a path on a writable one",
        errno.EISDIR: "that is a folder; give a file name",
        errno.ENOTDIR: "a part of the path is a file, not a folder; fix the path",
        errno.ENOENT: "check the path",
        errno.ENOSPC: "the disk is full; free space or choose another place",
        errno.ELOOP: "the path is a symbolic-link loop; fix the link",
    }
    return f"{path}: {what}; {hints.get(exc.errno, 'check the path and try again')}"


def _unicode_message(exc: UnicodeDecodeError) -> str:
    return (f"input is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
            "save the file as UTF-8")


def write_crash_log(exc: BaseException, argv: list[str]) -> Path | None:
    """Write the traceback of ``exc`` to a new log file; its path, or None if none could be written."""
    folder = Path(os.environ.get(LOG_DIR_ENV) or tempfile.gettempdir())
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    text = (f"spinsail {__version__} internal error\ncommand: spinsail {' '.join(argv)}\n\n"
            + "".join(traceback.format_exception(exc)))
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f"spinsail-crash-{stamp}-", suffix=".log", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError:
        return None
    return Path(name)


def _is_ctrl_c(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C: a KeyboardInterrupt, or the SystemError that compiled (numba) code
    raises for one that arrived while it ran ("returned a result with an exception set")."""
    if isinstance(exc, KeyboardInterrupt):
        return True
    return isinstance(exc, SystemError) and any(isinstance(e, KeyboardInterrupt)
                                                for e in (exc.__cause__, exc.__context__))


def _close_progress_bars() -> None:
    """Close the progress bars still open, so that the error line starts a line of its own.

    A bar (``mpm run``, ``validate``, ``sweep``) leaves the cursor after itself; an error
    raised during it would otherwise be printed on the bar's line.
    """
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", None) or ()):
        bar.close()


def _cli_error(exc: BaseException, debug: bool) -> click.ClickException:
    """The one-line CLI error (with its exit code) that stands for ``exc``; with ``debug`` the
    traceback is printed first. An unexpected exception also leaves a crash log."""
    _close_progress_bars()
    if debug:
        traceback.print_exc()
    if _is_ctrl_c(exc):
        return Interrupted("interrupted (Ctrl-C); nothing was written under a final name")
    if isinstance(exc, (InputError, BadValue)):
        return BadInput(str(exc))
    if isinstance(exc, UnicodeDecodeError):
        return BadInput(_unicode_message(exc))
    if isinstance(exc, OSError):
        return BadInput(_os_error_message(exc))
    if isinstance(exc, MemoryError):
        return BadInput("out of memory; use a smaller input, span or mesh (see docs/errors.md, limits)")
    log = write_crash_log(exc, sys.argv[1:])
    where = f"traceback in {log}" if log else "no log could be written; rerun with --debug"
    return InternalError(f"{type(exc).__name__}: {exc} ({where}; rerun with --debug to print it; please report it)")


class _Group(click.Group):
    """The top-level group: turns every exception into its exit code and one stderr line."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """click's main, but a usage error is one line (not usage + hint + error) and Ctrl-C exits 130."""
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as exc:
            if not standalone_mode:
                raise
            where = exc.ctx.command_path if exc.ctx is not None else "spinsail"
            click.echo(f"spinsail: error: {where}: {_one_line(exc.format_message())} "
                       f"(see {where} --help)", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except click.ClickException as exc:
            if not standalone_mode:
                raise
            exc.show()
            sys.exit(exc.exit_code)
        except (click.exceptions.Abort, KeyboardInterrupt, EOFError):
            if not standalone_mode:
                raise
            click.echo("spinsail: interrupted (Ctrl-C); nothing was written under a final name", err=True)
            sys.exit(EXIT_INTERRUPTED)
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else EXIT_OK)

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        """As click's, with the group's flags accepted after the command too (:func:`_hoist_group_flags`)."""
        return super().parse_args(ctx, _hoist_group_flags(args))

    def list_commands(self, ctx: click.Context) -> list[str]:
        """The commands in the order of :data:`_STAGES` (stage order), not alphabetically."""
        return list(self.commands)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list of ``--help``, from the registry: no command module is imported."""
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(name) for name in names)
        with formatter.section("Commands"):
            formatter.write_dl([(name, _short_help(self, name, limit)) for name in names])

    def shell_complete(self, ctx: click.Context, incomplete: str):
        """TAB completion of command names from the registry, then click's own (the options)."""
        from click.shell_completion import CompletionItem

        items = [CompletionItem(name, help=_short_help(self, name, 45))
                 for name in self.list_commands(ctx) if name.startswith(incomplete)]
        return items + click.Command.shell_complete(self, ctx, incomplete)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except OSError as exc:
            if exc.errno == errno.EPIPE:  # the reader of stdout went away (| head): not an error
                raise
            raise _cli_error(exc, bool(ctx.params.get("debug"))) from None
        except (KeyboardInterrupt, Exception) as exc:
            raise _cli_error(exc, bool(ctx.params.get("debug"))) from None


# The group's flags that may also follow the command (`spinsail validate CAMPAIGN -q`): no command
# has an option of these names (tests/test_cli_conventions.py checks it).
GROUP_FLAGS_ANYWHERE = ("-q", "--quiet", "-v", "--verbose", "--debug")


def _hoist_group_flags(args: list[str]) -> list[str]:
    """``args`` with each of GROUP_FLAGS_ANYWHERE found after the command moved before it; a
    token after ``--`` stays where it is (an argument, not a flag)."""
    args = list(args)
    # The group's own options are flags, so the command is its first token that is not an option.
    command = next((i for i, a in enumerate(args) if not a.startswith("-")), None)
    if command is None:
        return args
    tail = args[command + 1:]
    end = tail.index("--") if "--" in tail else len(tail)
    moved = [a for a in tail[:end] if a in GROUP_FLAGS_ANYWHERE]
    if not moved:
        return args
    kept = [a for a in tail[:end] if a not in GROUP_FLAGS_ANYWHERE] + tail[end:]
    return moved + args[:command + 1] + kept


def _exit_codes_help() -> str:
    return ("\b\nExit codes:\n" + "\n".join(f"  {code:>3}  {what}" for code, what in EXIT_CODES.items())
            + "\n\nThe documentation pages that --help texts and messages cite (under docs/) are installed with "
              "spinsail: `spinsail docs` lists them, `spinsail docs NAME` prints one.")


@click.group(name="spinsail", cls=_Group, context_settings={"help_option_names": ["-h", "--help"]}, epilog=_exit_codes_help())
@click.version_option(__version__, prog_name="spinsail")
@click.option("--debug", is_flag=True, help="On an error, print the Python traceback as well.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars nor informational messages; errors still print.")
@click.option("-v", "--verbose", is_flag=True, help="Debugging messages as well.")
def main(debug: bool, quiet: bool, verbose: bool) -> None:
    """spinsail: flight-data analysis and validation for spinning solar sails.

    Stages meet only through files: ingest raw telemetry to canonical Parquet,
    cut event windows, take spectra, pick peaks, match them to the First Mode
    Model (FMM) modes B0, B1, B2 and to Multi Particle Model (MPM) runs.
    """
    if quiet and verbose:
        raise click.UsageError("--quiet and --verbose: give one of them")
    configure_logging(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)


class _EchoHandler(logging.Handler):
    """Log records as click prints: informational ones on stdout, warnings and worse on stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            click.echo(self.format(record), err=record.levelno >= logging.WARNING)
        except Exception:  # noqa: BLE001 - logging's rule: a failing handler reports, never raises
            self.handleError(record)


_HANDLER = _EchoHandler()


def configure_logging(level: int) -> None:
    """Send the ``spinsail`` logger's messages of ``level`` and above through click (one handler, however often)."""
    log = logging.getLogger("spinsail")
    if _HANDLER not in log.handlers:
        log.addHandler(_HANDLER)
    log.propagate = False
    log.setLevel(level)


def entry() -> None:
    """The console script: run :data:`main`, then leave without tearing down native thread pools.

    pyarrow's CPU pool (and numba's and dask's threads) can still be winding down when a
    command fails early; the C++ runtime's static destructors would then destroy a live
    ``std::thread`` and abort the process ("terminate called without an active exception",
    exit 134). So after the command, the Python exit handlers run and stdout/stderr are
    flushed, and the process ends with ``os._exit``, which skips those destructors.
    """
    try:
        main.main(prog_name="spinsail")
    except SystemExit as exc:
        code = exc.code
    else:  # pragma: no cover - click's standalone mode always exits
        code = EXIT_OK
    if code is None:
        code = EXIT_OK
    elif not isinstance(code, int):
        click.echo(str(code), err=True)
        code = EXIT_CHECK_FAILED
    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


# (command name, module that defines it, short help) for each stage, in the order of
# `spinsail --help`. The module defines a click command or group under that name (dashes as
# underscores). The short help is here so that `spinsail --help` and the completion of command
# names import no command module; tests/test_cli_lazy.py checks it against the command's own.
_STAGES = [
    ("ingest", "spinsail.pipeline.cli.ingest_cmd",
     "Ingest RAW telemetry into the canonical Parquet (t [s], wx, wy, wz [rad/s])."),
    ("events", "spinsail.pipeline.cli.events_cmd",
     "Event catalogue (name, kind, time, window) and detection from telemetry alone."),
    ("window", "spinsail.pipeline.cli.window_cmd",
     "Cut a window [t, t + duration) from canonical TELEMETRY (rates in rad/s), on a uniform grid."),
    ("spectrum", "spinsail.pipeline.cli.spectrum_cmd",
     "Spectrum of wx and wy in WINDOW (a file from spinsail window): frequency in Hz and in units of the spin rate."),
    ("peaks", "spinsail.pipeline.cli.peaks_cmd",
     "Peaks of SPECTRUM (a file from spinsail spectrum), ranked by height, with sub-bin frequencies."),
    ("track", "spinsail.pipeline.cli.track_cmd",
     "Follow the modes of canonical TELEMETRY through the whole record, window by window, and find where they change."),
    ("fmm", "spinsail.pipeline.cli.fmm_cmd",
     "First Mode Model: out-of-plane modes B0, B1, B2 [f / f_spin] of a spinning sail."),
    ("mpm", "spinsail.pipeline.cli.mpm_cmd",
     "Multi Particle Model: mass-spring sail, rigid main body; velocity Verlet or the paper's Runge-Kutta-Gill."),
    ("match", "spinsail.pipeline.cli.match_cmd",
     "Match peaks to the FMM modes B0, B1, B2 and write EVENT's comparison table (CSV and Markdown)."),
    ("figures", "spinsail.pipeline.cli.report_cmd",
     "Figures: body rates and wx spectra of an event (like the paper's Figs."),
    ("report", "spinsail.pipeline.cli.report_cmd",
     "One self-contained HTML report of a campaign's products: tables, figures, configuration, provenance."),
    ("check", "spinsail.pipeline.cli.check_cmd",
     "Compare the tables in TABLES with the golden ones, row by (event, source, mode), within tolerances."),
    ("sweep", "spinsail.pipeline.cli.sweep_cmd",
     "Parameter sweeps of MPM runs: `spinsail sweep SWEEP.toml`, `sweep status`, `sweep plot`."),
    ("validate", "spinsail.pipeline.cli.validate_cmd",
     "Run CAMPAIGN (a campaign TOML, see docs/campaigns.md): ingest -> events -> window -> spectrum -> peaks "
     "-> MPM runs -> match -> tables -> verdicts -> figures -> report."),
    ("example", "spinsail.pipeline.cli.example_cmd",
     "Write a bundled example campaign (its telemetry, configs and campaign file) into a folder."),
    ("plot", "spinsail.pipeline.cli.plot_cmd",
     "Draw FILE, any product spinsail writes (telemetry, window, spectrum, peaks, MPM run or diagnostics), as a PNG."),
    ("docs", "spinsail.pipeline.cli.docs_cmd",
     "Print documentation page TOPIC (campaigns, errors, ingest-mapping, ...): the pages --help cites."),
]


class _LazyCommands(MutableMapping):
    """Command name -> click command, the command's module imported on first access.

    click's :class:`~click.Group` keeps its commands in ``self.commands`` and reads them only by
    name, so a mapping that imports on lookup makes the whole group lazy; ``name in commands``
    and iteration need no import.
    """

    def __init__(self, stages: list[tuple[str, str, str]]) -> None:
        self._modules = {name: module for name, module, _ in stages}
        self._loaded: dict[str, click.Command] = {}

    def __getitem__(self, name: str) -> click.Command:
        if name not in self._loaded:
            module = importlib.import_module(self._modules[name])  # KeyError: not a command
            self._loaded[name] = getattr(module, name.replace("-", "_"))
        return self._loaded[name]

    def __setitem__(self, name: str, command: click.Command) -> None:
        self._loaded[name] = command
        self._modules.setdefault(name, "")  # added at run time (add_command): already loaded

    def __delitem__(self, name: str) -> None:
        self._modules.pop(name)
        self._loaded.pop(name, None)

    def __iter__(self) -> Iterator[str]:
        return iter(self._modules)

    def __len__(self) -> int:
        return len(self._modules)

    def is_loaded(self, name: str) -> bool:
        return name in self._loaded


_SHORT_HELP = {name: text for name, _, text in _STAGES}


def _short_help(group: click.Group, name: str, limit: int) -> str:
    """A command's short help for the group's listing: the registered text, unless the
    command is loaded anyway (or not registered), then its own."""
    commands = group.commands
    if name in _SHORT_HELP and not (isinstance(commands, _LazyCommands) and commands.is_loaded(name)):
        # a bare command of that help: click's own rule for cutting it to the limit
        return click.Command(name, help=_SHORT_HELP[name]).get_short_help_str(limit)
    return commands[name].get_short_help_str(limit)


main.commands = _LazyCommands(_STAGES)
