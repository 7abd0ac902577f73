"""Config dataclasses as command lines: each field's docstring is its ``--help``.

Every algorithm has one ``@dataclass`` config whose fields carry a docstring right below them::

    @dataclass
    class Config:
        seed: int = 0
        \"\"\"random seed for python, numpy, torch and the environment\"\"\"
        lr: float = 3e-4
        \"\"\"Adam learning rate\"\"\"

``parse_config(Config, argv)`` builds ``--seed``, ``--lr`` (``--no-flag`` for booleans that
default to true), with types taken from the annotations. A ``tuple[int, ...]`` field takes several
values (``--hidden 64 64``), and an optional one (``tuple[float, float] | None``) also ``none``
(``--target-bounds none``); a ``dict[str, ...]`` field takes ``key=value`` pairs whose values are
Python literals (``--env-kwargs size=10 start_noise=0.5``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string literal right after each field)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for stmt, nxt in zip(body, body[1:]):
            if (
                isinstance(stmt, ast.AnnAssign)
                and isinstance(stmt.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs


def _base_type(annotation: Any) -> tuple[Any, bool]:
    """(type, optional) for ``int``, ``float | None``, ``tuple[int, ...]`` and the like."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return _base_type(args[0])[0], True
    return annotation, False


def add_config_arguments(parser: argparse.ArgumentParser, cls: type, skip: tuple[str, ...] = ()) -> None:
    """Add one ``--flag`` per field of the dataclass ``cls`` to ``parser``."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        typ, optional = _base_type(hints[f.name])
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        help_ = docs.get(f.name, "")
        if typ is bool:
            parser.add_argument(
                flag, default=default, action=argparse.BooleanOptionalAction, help=help_, dest=f.name
            )
            continue
        origin = typing.get_origin(typ)
        if origin is dict:
            parser.add_argument(
                flag, type=_key_value, nargs="*", default=default, dest=f.name,
                help=f"{help_} (key=value pairs; default: {default})",
            )
            continue
        if origin in (tuple, list):
            inner = typing.get_args(typ)[0]

            def convert_item(s: str, inner=inner, optional=optional):
                return None if optional and s.lower() == "none" else inner(s)

            none = "; 'none' for None" if optional else ""
            parser.add_argument(
                flag, type=convert_item, nargs="+", default=default, dest=f.name,
                help=f"{help_} (default: {default}{none})",
            )  # fmt: skip
            continue
        conv = typ if typ in (int, float, str) else str

        def convert(s: str, conv=conv, optional=optional):
            return None if optional and s.lower() == "none" else conv(s)

        parser.add_argument(flag, type=convert, default=default, dest=f.name, help=f"{help_} (default: {default})")


def _key_value(text: str) -> tuple[str, Any]:
    """``key=value`` with a Python-literal value (a plain string if it is not one)."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def config_from_namespace(cls: type[T], ns: argparse.Namespace, **overrides: Any) -> T:
    """Build ``cls`` from parsed arguments (fields absent from ``ns`` keep their defaults)."""
    values = {f.name: getattr(ns, f.name) for f in dataclasses.fields(cls) if f.init and hasattr(ns, f.name)}
    values.update(overrides)
    hints = typing.get_type_hints(cls)
    for k, v in values.items():
        if isinstance(v, list):
            kind = typing.get_origin(_base_type(hints[k])[0])
            if v == [None]:  # an optional tuple given as 'none'
                values[k] = None
            elif None in v:
                raise ValueError(f"--{k.replace('_', '-')}: 'none' must stand alone, got {v}")
            else:
                values[k] = dict(v) if kind is dict else tuple(v)
    return cls(**values)


def parse_config(cls: type[T], argv: list[str] | None = None, description: str | None = None) -> T:
    """Parse a command line into the dataclass ``cls``."""
    parser = argparse.ArgumentParser(description=description or (cls.__doc__ or "").strip().splitlines()[0])
    add_config_arguments(parser, cls)
    return config_from_namespace(cls, parser.parse_args(argv))
