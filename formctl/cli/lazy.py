"""The typer group that imports a command's module only when that command runs.

`formctl.cli.COMMANDS` lists every command as (name, module, one-line help). `LazyGroup` lists
them all (``formctl --help``, shell completion of command names) from that table alone, and
imports a command's module the first time click asks for the command itself: the module's
``@app.command()`` registers it on `app` (defined here, the one instance of the group; command
modules import it through `formctl.cli.common`), and the group converts that one registration
into a click command. A command whose module was imported already (a test that
imported it) is simply there.

So ``formctl --help``, ``formctl validate`` and ``formctl schema`` run with typer, rich, pydantic
and yaml loaded, and ``formctl run`` loads numpy and numba but not the report or the serial stack.
"""

from __future__ import annotations

import difflib
import importlib
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup
from typer.main import get_command_from_info, get_group_from_info

try:  # typer ≥ 0.2x carries its own copy of click
    from typer._click.exceptions import UsageError
    from typer._click.shell_completion import CompletionItem
except ImportError:  # pragma: no cover  (older typer on click)
    from click.exceptions import UsageError  # type: ignore[assignment]
    from click.shell_completion import CompletionItem  # type: ignore[assignment]


def _table() -> tuple[tuple[str, str, str], ...]:
    from formctl.cli.commands import COMMANDS

    return COMMANDS


class LazyGroup(TyperGroup):
    """A `TyperGroup` whose commands come from `formctl.cli.COMMANDS`, imported on demand."""

    def list_commands(self, ctx: Any) -> list[str]:
        names = [name for name, _, _ in _table()]
        return names + [n for n in super().list_commands(ctx) if n not in names]

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        from formctl.cli.commands import resume_collector

        try:
            return self._command(ctx, cmd_name)
        finally:
            resume_collector()  # the command's module is loaded (or there is no such command)

    def _command(self, ctx: Any, cmd_name: str) -> Any:
        found = super().get_command(ctx, cmd_name)
        if found is not None:
            return _dressed(found, cmd_name)
        module = next((m for name, m, _ in _table() if name == cmd_name), None)
        if module is None:
            return None
        importlib.import_module(module)  # registers the command on `app`
        for info in app.registered_commands:
            name = info.name or (info.callback.__name__ if info.callback else "")
            if name.replace("_", "-") == cmd_name:
                command = get_command_from_info(
                    info,
                    pretty_exceptions_short=app.pretty_exceptions_short,
                    rich_markup_mode=app.rich_markup_mode,
                )
                self.add_command(_dressed(command, cmd_name), cmd_name)
                return command
        for group in app.registered_groups:  # a command with subcommands (`formctl track …`)
            if group.name == cmd_name:
                command = get_group_from_info(
                    group,
                    pretty_exceptions_short=app.pretty_exceptions_short,
                    suggest_commands=True,
                    rich_markup_mode=app.rich_markup_mode,
                )
                self.add_command(_dressed(command, cmd_name), cmd_name)
                return command
        raise RuntimeError(f"{module} did not register the command {cmd_name!r}")

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        """The command list of ``--help``, from the table (no command module imported)."""
        rows = []
        for name, _, help_ in _table():
            cmd = self.commands.get(name)
            rows.append((name, cmd.get_short_help_str(80) if cmd and cmd.short_help else help_))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def shell_complete(self, ctx: Any, incomplete: str) -> list[Any]:
        """Command names from the table, then the group's own options (``--version``…)."""
        items = [CompletionItem(n, help=h) for n, _, h in _table() if n.startswith(incomplete)]
        return items + super(TyperGroup, self).shell_complete(ctx, incomplete)

    def resolve_command(self, ctx: Any, args: list[str]) -> Any:
        """As typer's, with "did you mean" drawn from every command in the table (click's own
        suggestion draws from the commands loaded so far in this process: in a process that
        ran some commands before, it names one of those)."""
        try:
            return super().resolve_command(ctx, args)
        except UsageError as exc:
            if args and exc.message.startswith("No such command"):
                close = difflib.get_close_matches(args[0], self.list_commands(ctx))
                hint = f" Did you mean {', '.join(repr(m) for m in close)}?" if close else ""
                exc.message = f"No such command {args[0]!r}.{hint}"
            raise


def _dressed(command: Any, name: str) -> Any:
    """``command`` with placeholders in words, its examples (`formctl.cli.examples`) and
    ``-q/--quiet``, ``-v/--verbose`` (`formctl.cli.verbosity`)."""
    from formctl.cli.examples import epilog

    if not getattr(command, "epilog", None):
        command.epilog = epilog(name)
    with_verbosity(command)
    return in_words(command)


def with_verbosity(command: Any) -> None:
    """``-q`` and ``-v`` on ``command`` and on each of its sub-commands, once."""
    from formctl.cli.verbosity import options

    for sub in dict(getattr(command, "commands", None) or {}).values():
        with_verbosity(sub)
    if not any(p.name == "quiet" for p in command.params):
        command.params.extend(options())


#: The placeholder of a value by its Python type, where a parameter names none itself.
_WORDS = {int: "N", float: "NUMBER", str: "TEXT", Path: "PATH", bool: "BOOL"}


def in_words(command: Any) -> Any:
    """Placeholders in words in ``command``'s help: a parameter's own ``metavar`` alone
    (``SCENARIO``, ``FIELD=VALUE``), else a word for its type (``N``, ``PATH``), never typer's
    ``<list[Path]>``; a group's sub-commands (``track markers``) alike."""
    for sub in dict(getattr(command, "commands", None) or {}).values():
        in_words(sub)
    for param in getattr(command, "params", []):
        if getattr(param, "_in_words", False) or getattr(param, "is_flag", False):
            continue
        param._in_words = True
        if getattr(param, "param_type_name", "") == "argument":
            if param.metavar is None:
                many = param.nargs != 1
                param.metavar = param.name.upper() + ("..." if many else "")
            param.display_type_rich = param.display_type = lambda ctx: None
            continue
        word = param.metavar
        choices = getattr(getattr(param, "type_descriptor", None), "choices", None)
        if word is None and choices:
            word = "[" + "|".join(str(getattr(c, "value", c)) for c in choices) + "]"
        if word is None:
            annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
            inner = getattr(annotation, "__args__", None) or (annotation,)
            word = next((_WORDS[a] for a in inner if a in _WORDS), None)
        if word is not None:
            param.display_type_rich = param.display_type = lambda ctx, w=word: w
    return command


def _version(value: bool | str) -> None:
    if value is True or str(value).lower() == "true":  # typer 0.12 passes the text "False"
        import formctl

        typer.echo(f"formctl {formctl.__version__}")
        raise typer.Exit(0)


def root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="print the version and exit"
        ),
    ] = False,
) -> None:
    """The options before the command (``formctl --version``)."""


app = typer.Typer(
    name="formctl",
    help="Adaptive formation control experiments: simulate, sweep, report, drive e-pucks.",
    epilog="Start with: formctl run column3   (built-in scenarios: formctl init DIR copies them)",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    cls=LazyGroup,
)
"""The formctl app: `LazyGroup` with `root`'s options; every command module registers its
command on it (``from formctl.cli.common import app``)."""
app.callback()(root)
