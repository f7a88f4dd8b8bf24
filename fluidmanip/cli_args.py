"""Command-line arguments generated from option dataclasses, with ``--config FILE.yaml`` for every command.

A command's options are one dataclass (:mod:`fluidmanip.command_options`): each field is an :func:`option`
carrying its default, its help text and, where a plain type is not enough, the parser of its text
(``parse``), its ``choices``, ``nargs`` or whether it is a ``positional``. :func:`add_arguments` turns the fields
into argparse arguments whose defaults are left out of the parse (``argparse.SUPPRESS``), so :func:`resolve`
knows which values were typed and builds the options in this order: field defaults, then the YAML file of
``--config`` (its keys are the field names; an unknown key is an error), then the flags given. Values from
the file go through the same parsers and choices as typed ones. :func:`write_resolved` saves the result
beside a command's outputs, so a run can be repeated with ``--config`` on that file.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import types
import typing
from pathlib import Path
from typing import Any, Callable

import yaml

from fluidmanip.errors import ConfigError
from fluidmanip.files import write_text

_MISSING = dataclasses.MISSING


def option(default: Any = _MISSING, *, help: str = "", parse: Callable[[str], Any] | None = None,
           choices: list | None = None, nargs: str | None = None, positional: bool = False,
           negatable: bool = False, metavar: str | None = None, text: Callable[[Any], Any] | None = None) -> Any:
    """A dataclass field that is also a command-line argument.

    ``default`` left out makes the argument required (on the line or in ``--config``); a list default is copied
    per instance. ``parse`` turns one text (a word of the line, or a YAML scalar as text) into the value and
    raises ``argparse.ArgumentTypeError`` with the reason when it cannot; ``negatable`` booleans get a
    ``--no-NAME`` twin (their default ``None`` meaning "not said"); other booleans are switches. ``text`` gives
    the value back as ``parse`` reads it, for the saved config (default: the value itself).
    """
    meta = {"help": help, "parse": parse, "choices": choices, "nargs": nargs, "positional": positional,
            "negatable": negatable, "metavar": metavar, "text": text}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _flag(f: dataclasses.Field) -> str:
    return f.name if f.metadata["positional"] else "--" + f.name.replace("_", "-")


def _is_bool(tp) -> bool:
    return tp is bool or (typing.get_origin(tp) in (typing.Union, types.UnionType)
                          and set(typing.get_args(tp)) == {bool, type(None)})


def _scalar_type(tp):
    """The element type of ``tp`` with ``None`` and ``list[...]`` taken off."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        tp = args[0] if len(args) == 1 else str
    return typing.get_args(tp)[0] if typing.get_origin(tp) is list else tp


def _default(f: dataclasses.Field) -> Any:
    if f.default is not _MISSING:
        return f.default
    if f.default_factory is not _MISSING:
        return f.default_factory()
    return _MISSING


def add_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """Add ``--config`` and one argument per field of the dataclass ``cls`` to ``parser``."""
    hints = typing.get_type_hints(cls)
    parser.add_argument("--config", type=Path, default=None, metavar="FILE.yaml", dest="config_file",
                        help="YAML of these options (keys: the option names with underscores); flags given override it")
    for f in dataclasses.fields(cls):
        md, tp = f.metadata, hints[f.name]
        default = _default(f)
        unshown = default is _MISSING or default is None or default is False or default == ""
        shown = "" if unshown or md["negatable"] or "default" in md["help"] else \
            f" (default: {_text((md['text'] or (lambda v: v))(default))})"
        kw: dict[str, Any] = {"default": argparse.SUPPRESS, "help": (md["help"] + shown).replace("%", "%%") or None}
        if md["metavar"]:
            kw["metavar"] = md["metavar"]
        if _is_bool(tp):
            kw["action"] = argparse.BooleanOptionalAction if md["negatable"] else "store_true"
        else:
            kw["type"] = md["parse"] or _scalar_type(tp)
            if md["choices"]:
                kw["choices"] = md["choices"]
            if md["nargs"]:
                kw["nargs"] = md["nargs"]
        if md["positional"]:
            # Optional on the line: the value may come from --config; resolve() reports it when it is in neither.
            # argparse would check a SUPPRESS default against the choices and the type, so the default is
            # None (or []) here, and resolve() checks the choices.
            kw["nargs"] = {"+": "*", None: "?"}.get(md["nargs"], md["nargs"])
            kw["default"] = None
            kw.pop("choices", None)
            parser.add_argument(f.name, **kw)
        else:
            parser.add_argument(_flag(f), dest=f.name, **kw)


def _text(value) -> str:
    if isinstance(value, (list, tuple)):
        return " ".join(map(str, value))
    return str(value)


def _from_yaml(f: dataclasses.Field, tp, value, where: str):
    """The value of field ``f`` for the YAML ``value``: parsed and checked as the same text on the line would be."""
    md = f.metadata
    if value is None:
        if _default(f) is None:
            return None
        raise ConfigError(f"{where}: give a value (null is not one)")
    if _is_bool(tp):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    many = md["nargs"] is not None or typing.get_origin(tp) is list
    items = value if many and isinstance(value, list) else None
    if many and items is None:
        raise ConfigError(f"{where}: expected a list, got {value!r}")
    parse = md["parse"] or _scalar_type(tp)
    out = []
    for item in items if many else [value]:
        if isinstance(item, (dict, list)) or (isinstance(item, bool) and parse is not str):
            raise ConfigError(f"{where}: expected a single value, got {item!r}")
        try:
            parsed = parse(str(item))
        except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if md["choices"] and parsed not in md["choices"]:
            raise ConfigError(f"{where}: {item!r} is not one of {', '.join(map(str, md['choices']))}")
        out.append(parsed)
    return out if many else out[0]


def load_options_file(cls: type, path: Path) -> dict:
    """The values the YAML mapping at ``path`` gives the fields of ``cls``; unknown keys raise ConfigError."""
    if not Path(path).is_file():
        raise ConfigError(f"--config {path}: no such file")
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"--config {path}: not valid YAML ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"--config {path}: expected a mapping of option names to values")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(str(k) for k in data if k not in fields)
    if unknown:
        raise ConfigError(f"--config {path}: unknown key(s) {', '.join(unknown)}; valid keys: {', '.join(fields) or 'none'}")
    hints = typing.get_type_hints(cls)
    return {k: _from_yaml(fields[k], hints[k], v, f"--config {path}: {k}") for k, v in data.items()}


def resolve(parser: argparse.ArgumentParser, cls: type, args: argparse.Namespace):
    """The options of ``cls`` from its defaults, ``--config`` and the flags in ``args`` (in rising precedence).

    Also sets every field on ``args``. A required option given nowhere ends the command through
    ``parser.error`` with argparse's own message.
    """
    values = {f.name: _default(f) for f in dataclasses.fields(cls)}
    path = getattr(args, "config_file", None)
    if path is not None:
        values.update(load_options_file(cls, path))
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}
    # An optional positional not typed comes back as argparse's empty value: the file's (or default) value stands.
    given = {k: v for k, v in given.items() if not (_positional(cls, k) and v in (None, []))}
    for f in dataclasses.fields(cls):
        choices = f.metadata["choices"]
        if f.metadata["positional"] and choices and f.name in given and given[f.name] not in choices:
            parser.error(f"argument {f.name}: invalid choice: {given[f.name]!r} "
                         f"(choose from {', '.join(map(repr, choices))})")
    values.update(given)
    missing = [_flag(f) for f in dataclasses.fields(cls) if values[f.name] is _MISSING or
               (f.metadata["positional"] and f.metadata["nargs"] == "+" and not values[f.name])]
    if missing:
        parser.error(f"the following arguments are required: {', '.join(missing)}")
    options = cls(**values)
    for k, v in values.items():
        setattr(args, k, v)
    return options


def _positional(cls: type, name: str) -> bool:
    return any(f.name == name and f.metadata["positional"] for f in dataclasses.fields(cls))


def plain(options) -> dict:
    """The options as a YAML-ready mapping (paths as text, tuples as lists)."""
    def conv(v):
        if isinstance(v, os.PathLike):
            return os.fspath(v)
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v
    return {f.name: conv((f.metadata["text"] or (lambda v: v))(getattr(options, f.name)))
            for f in dataclasses.fields(options)}


def config_path(out: str | os.PathLike, command: str, folder: bool) -> Path:
    """Where ``command`` saves its resolved options: ``OUT/<command>-config.yaml`` for a folder of outputs,
    ``OUT.<command>-config.yaml`` beside a single output file."""
    out = Path(out)
    return out / f"{command}-config.yaml" if folder else out.with_name(f"{out.name}.{command}-config.yaml")


def write_resolved(options, out: str | os.PathLike, command: str, folder: bool) -> Path:
    """Save ``options`` (atomically) where :func:`config_path` says; ``--config`` on that file repeats the run."""
    return write_text(config_path(out, command, folder), yaml.safe_dump(plain(options), sort_keys=False))
