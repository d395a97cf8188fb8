"""Dataclass -> argparse (CleanRL style): one ``--flag`` per field, help = the field docstring."""
from __future__ import annotations

import argparse
import ast
import contextlib
import inspect
import sys
import textwrap
import typing
from dataclasses import MISSING, fields
from typing import Dict, Iterator, Optional


def field_docs(cls) -> Dict[str, str]:
    """Docstrings written under each field (string statements after an annotated assignment),
    inherited fields' from the base class that declares them (TrainConfig's world fields are
    owc_common.world.World's).
    """
    out: Dict[str, str] = {}
    for klass in reversed(cls.__mro__[:-1]):  # bases first, object left out
        out.update(_own_field_docs(klass))
    return out


def _own_field_docs(cls) -> Dict[str, str]:
    try:
        src = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):  # pragma: no cover
        return {}
    body = ast.parse(src).body[0].body
    out: Dict[str, str] = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and \
                isinstance(b, ast.Expr) and isinstance(getattr(b, "value", None), ast.Constant) \
                and isinstance(b.value.value, str):
            out[a.target.id] = " ".join(b.value.value.split())
    return out


def _bool(v: str) -> bool:
    if v.lower() in ("1", "true", "yes", "on"):
        return True
    if v.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected a boolean, got {v!r}")


def _or_none(kind):
    """An Optional field's parser: ``none`` gives None (the only way to unset a field whose
    default is a value, e.g. ``--g-cone-deg none``), anything else ``kind``'s value.
    """
    def parse_value(v: str):
        return None if v.lower() == "none" else kind(v)
    parse_value.__name__ = getattr(kind, "__name__", "value")  # argparse names it in errors
    return parse_value


def parse(cls, argv=None, description: Optional[str] = None, extra=None):
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    p = argparse.ArgumentParser(description=description or cls.__doc__,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    for f in fields(cls):
        t = hints[f.name]
        optional = typing.get_origin(t) is typing.Union
        base = typing.get_args(t)[0] if optional else t
        kind = _bool if base is bool else (_or_none(base) if optional else base)
        default = f.default if f.default is not MISSING else None
        flag = "--" + f.name.replace("_", "-")
        if base is bool:
            p.add_argument(flag, type=_bool, nargs="?", const=True, default=default,
                           help=docs.get(f.name, "").replace("%", "%%"))
        else:
            p.add_argument(flag, type=kind, default=default,
                           help=docs.get(f.name, "").replace("%", "%%"))
    if extra:
        extra(p)
    ns = p.parse_args(argv)
    kw = {f.name: getattr(ns, f.name) for f in fields(cls)}
    try:
        obj = cls(**kw)
    except ValueError as e:  # a bad value: one line naming the flag, exit 2 (argparse)
        p.error(str(e))
    if extra:
        return obj, ns
    return obj


@contextlib.contextmanager
def user_errors(prog: str, *kinds: type) -> Iterator[None]:
    """Errors the user can fix become one line ``prog: error: ...`` and exit 2, as argparse
    does for a bad flag: the exception types in ``kinds`` (a bad checkpoint: CheckpointError)
    and OSError (a path that cannot be read or written). Bugs keep their traceback.
    """
    try:
        yield
    except OSError as e:  # an unwritable --out, a missing input file
        fail(prog, f"{e.filename}: {e.strerror}" if e.filename else str(e))
    except Exception as e:  # noqa: BLE001 - re-raised below unless it is one of ``kinds``
        if kinds and isinstance(e, kinds):
            fail(prog, str(e))
        raise


def fail(prog: str, msg: str) -> None:
    print(f"{prog}: error: {msg}", file=sys.stderr)
    raise SystemExit(2)
