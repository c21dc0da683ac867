"""The configuration schema, stated once per key: a field of a config dataclass made with
:func:`key` says how its TOML value is read and checked, its default, and how it is written
back as plain data (``result.json``, checkpoints); :func:`load` and :func:`dump` walk the
fields, so the two directions cannot drift apart, and :func:`dump`'s output is what
:func:`load` reads again.

Every problem is one :class:`~optimizer.errors.ConfigError` naming the key's path
(``report.figures[0].file``) and what it allows. The readers below (:func:`table`,
:func:`number`, :func:`finite`, :func:`integer`, :func:`string`, :func:`variable`,
:func:`parameter`) are what a field's reader is built from, and what a study kind reads its
own table with.

A new key is one field; a new table is one dataclass of keys and a field that holds it. A
dataclass defined where no configuration is known (an objective's term, a scenario) gets its
keys from :func:`describe`, beside the configuration that reads it; a table's keys may
include a nested dataclass's (``inline``), and a key may be given under one of several names
that tell another field's value (``tags``: a constraint's ``max = L`` or ``min = L``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, dataclass
from typing import Any, Callable, Iterable, Mapping

from .errors import ConfigError

#: A field's reader: ``(value as TOML gives it, its path, context) -> value``. The context
#: maps the fields read before it (those its key ``needs``, and the enclosing tables') by
#: name, and :data:`TABLE` to the table being read.
Reader = Callable[[Any, str, Mapping[str, Any]], Any]
#: The context's entry for the raw table being read (a key spread over sibling tables).
TABLE = "<table>"
_META = "schema"
#: ``Key.absent`` when a missing key is not read (dataclasses' MISSING cannot be a default).
NOTHING = type("Nothing", (), {"__repr__": lambda self: "NOTHING"})()


@dataclass(frozen=True)
class Key:
    """How one field is read and written (see :func:`key`)."""
    read: Reader | None = None
    write: Callable[[Any], Any] | None = None
    keep: Callable[[Any], bool] | None = None
    absent: Any = NOTHING
    needs: tuple[str, ...] = ()
    name: str | None = None
    spread: bool = False
    inline: type | None = None
    tags: Mapping[str, Any] | None = None
    tag: str | None = None
    hint: str = ""
    title: bool = False


def key(default: Any = MISSING, *, factory: Any = MISSING, read: Reader | None = None,
        write: Callable[[Any], Any] | None = None, keep: Callable[[Any], bool] | None = None,
        absent: Any = NOTHING, needs: Iterable[str] = (), name: str | None = None,
        spread: bool = False, inline: type | None = None, tags: Mapping[str, Any] | None = None,
        tag: str | None = None, hint: str = "", title: bool = False) -> Any:
    """A dataclass field that is a TOML key.

    ``default`` / ``factory``: the value when the key is not given (none: the key is
    required, ``PATH is missing``); ``absent``: instead, a TOML value read as if given (the
    reader then says what is wrong with it). ``read``: check and convert the value (none: as
    TOML gives it). ``write``: the value as plain data (none: :func:`plain`); ``keep``:
    written only where it holds. ``needs``: sibling fields read first (in the context).
    ``name``: the TOML key, if not the field's name. ``spread``: ``write`` gives several keys
    of the enclosing table (a study kind's settings live in a table of their own).
    ``inline``: the field is a schema dataclass whose keys stand in this table itself (a
    term's ``output`` and ``reduction``, its measure's). ``tags``: the key is given under
    exactly one of these names, and the name sets field ``tag`` to ``tags[name]``; it is
    written under the first name of the tag's value; given under none or several:
    ``PATH gives no NAME: hint`` (``name``: what the key is); a required key's ``hint``
    says what it is where it is missing (``PATH is missing (hint)``). ``title``: the value names
    the table in the paths of the keys read after it (a list's entry: ``scenarios.C20.weight``
    rather than ``scenarios[0].weight``).
    """
    return dataclasses.field(default=default, default_factory=factory, metadata={
        _META: Key(read, write, keep, absent, tuple(needs), name, spread, inline,
                   None if tags is None else dict(tags), tag, hint, title)})


def _key(f: dataclasses.Field) -> Key:
    return f.metadata.get(_META) or Key()


#: The keys :func:`describe` gave dataclasses that carry none themselves.
_DESCRIBED: dict[type, dict[str, dataclasses.Field]] = {}


def describe(cls, **fields: Any) -> None:
    """Give dataclass ``cls``, defined where no configuration is known (an algorithm's
    record), its TOML keys: each keyword is a field of ``cls`` made with :func:`key`, in the
    order the keys are written; a field's default, if the key gives none, is the class's.
    A field not described is set by a tagged key or keeps its default."""
    own = {f.name: f for f in dataclasses.fields(cls) if f.init}
    tagged = {_key(f).tag for f in fields.values()}
    for attr, f in fields.items():
        if attr not in own:
            raise TypeError(f"{cls.__name__} has no field {attr!r}")
        f.name = attr
        if f.default is MISSING and f.default_factory is MISSING:
            f.default, f.default_factory = own[attr].default, own[attr].default_factory
    for attr, f in own.items():
        if (attr not in fields and attr not in tagged and f.default is MISSING
                and f.default_factory is MISSING):
            raise TypeError(f"{cls.__name__}.{attr} is neither a key nor set by one")
    _DESCRIBED[cls] = {_key(f).name or attr: f for attr, f in fields.items()}


def keys(cls) -> dict[str, dataclasses.Field]:
    """The TOML keys of schema dataclass ``cls`` and their fields, in order."""
    if cls in _DESCRIBED:
        return dict(_DESCRIBED[cls])
    return {_key(f).name or f.name: f for f in dataclasses.fields(cls) if f.init}


def _is_schema(cls) -> bool:
    return cls in _DESCRIBED or any(_META in f.metadata for f in dataclasses.fields(cls))


def _allowed(cls) -> set[str]:
    """The names a table of ``cls`` may hold (an inline dataclass's, each tag)."""
    out: set[str] = set()
    for name, f in keys(cls).items():
        k = _key(f)
        out |= _allowed(k.inline) if k.inline else set(k.tags) if k.tags else {name}
    return out


def load(cls, d: Any, where: str = "", context: Mapping[str, Any] | None = None, *,
         also: Iterable[str] = (), inline: bool = False, given_order: bool = False):
    """``cls`` from TOML table ``d`` at path ``where`` (``""``: the file itself): unknown keys
    refused (but ``also``, read by another key; none with ``inline``: the enclosing table's
    keys, checked there), each field read in order (after the fields it needs; with
    ``given_order``, the keys ``d`` gives first, in its order), then the instance's
    ``validate(where)``, if it has one (rules across keys). A ``ValueError`` of the class
    itself (``reduction = 'x' ... must be one of``) is said at ``where``, unless it names a
    key there already (an algorithm's settings: ``pso.w_min = 1.2 must be ...``)."""
    fields = keys(cls)
    if not inline:
        table(d, where or "config", _allowed(cls) | set(also))
    values: dict[str, Any] = {}
    given: dict[str, str] = {}  # a tagged key's name in ``d``: part of the table's shape
    for name, f in fields.items():
        k = _key(f)
        if k.tags:
            names = [t for t in k.tags if t in d]
            if len(names) != 1:
                gives = f"gives {' and '.join(names)}" if names else f"gives no {name}"
                raise ConfigError(f"{where} {gives}: {k.hint}")
            given[name] = names[0]
            values[k.tag] = k.tags[names[0]]
    todo = list(fields.items())
    if given_order:
        rank = {name: i for i, name in enumerate(d)}
        todo.sort(key=lambda item: rank.get(item[0], len(rank)))
    while todo:
        i = next(i for i, (_, f) in enumerate(todo) if all(n in values for n in _key(f).needs))
        name, f = todo.pop(i)
        k = _key(f)
        if k.inline:
            values[f.name] = load(k.inline, d, where, {**(context or {}), **values},
                                  inline=True)
            continue
        name = given.get(name, name)
        path = f"{where}.{name}" if where else name
        if name in d:
            raw = d[name]
        elif k.absent is not NOTHING:
            raw = k.absent
        elif f.default is not MISSING:
            values[f.name] = f.default
            continue
        elif f.default_factory is not MISSING:
            values[f.name] = f.default_factory()
            continue
        else:
            raise ConfigError(f"{path} is missing" + (f" ({k.hint})" if k.hint else ""))
        values[f.name] = (k.read(raw, path, {**(context or {}), **values, TABLE: d}) if k.read
                          else raw)
        if k.title:
            where = f"{where.rpartition('[')[0] or where}.{values[f.name]}"
    try:
        obj = cls(**values)
    except ValueError as e:
        said = str(e)
        raise ConfigError(said if said.startswith(f"{where}.") else f"{where}.{said}") from None
    if hasattr(obj, "validate"):
        obj.validate(where)
    return obj


def dump(obj) -> dict:
    """Schema dataclass ``obj`` as plain data, in field order, that :func:`load` reads back."""
    out: dict[str, Any] = {}
    for name, f in keys(type(obj)).items():
        k, value = _key(f), getattr(obj, f.name)
        if k.keep is not None and not k.keep(value):
            continue
        data = k.write(value) if k.write else plain(value)
        if k.tags:
            name = next(t for t, v in k.tags.items() if v == getattr(obj, k.tag))
        if k.spread or k.inline:
            out.update(data)
        else:
            out[name] = data
    return out


def plain(value: Any) -> Any:
    """A value as plain data: a dataclass as its fields (a schema one by :func:`dump`), a
    tuple as a list, a dict copied."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dump(value) if _is_schema(type(value)) \
            else {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    return value


def nested(cls) -> Reader:
    """The reader of a key that is a table of schema dataclass ``cls``."""
    return lambda value, where, context: load(cls, value, where, context)


def tables(cls, message: str = "must be a list of tables", empty: str | None = None
           ) -> Reader:
    """The reader of a key that is a list of tables of schema dataclass ``cls``
    (``[[scenarios]]``), as a tuple: ``PATH message`` if it is not, ``PATH empty`` if it
    is empty and ``empty`` is given."""
    def read(value, where, context):
        if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
            raise ConfigError(f"{where} {message}")
        if not value and empty:
            raise ConfigError(f"{where} {empty}")
        return tuple(load(cls, x, f"{where}[{i}]", context) for i, x in enumerate(value))
    return read


# -- readers ---------------------------------------------------------------------------------

def table(d: Any, where: str, allowed: Iterable[str] | None = None) -> dict:
    """``d``, if it is a table whose keys are all ``allowed`` (None: any)."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where} must be a table")
    if allowed is not None:
        allowed = set(allowed)
        unknown = sorted(set(d) - allowed)
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]} is not a known key; allowed: "
                              f"{', '.join(sorted(allowed))}")
    return d


def number(value: Any, where: str, *, lo: float = -math.inf, hi: float = math.inf,
           open_lo: bool = False) -> float:
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``), as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r} must be a finite number")
    if value < lo or (open_lo and value <= lo) or value > hi:
        left = "(" if open_lo else "["
        raise ConfigError(f"{where} = {value!r} must be in {left}{lo:g}, {hi:g}]")
    return float(value)


def finite(value: Any, where: str, context: Mapping | None = None) -> float:
    """A finite number (a reader)."""
    return number(value, where)


def positive(value: Any, where: str, context: Mapping | None = None) -> float:
    """A finite number > 0 (a reader)."""
    return number(value, where, lo=0.0, open_lo=True)


def integer(value: Any, where: str, context: Mapping | None = None) -> int:
    """An integer (not a Boolean; a reader)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where} = {value!r} must be an integer")
    return value


def string(value: Any, where: str, context: Mapping | None = None) -> str:
    """A string (a reader)."""
    if not isinstance(value, str):
        raise ConfigError(f"{where} = {value!r} must be a string")
    return value


def variable(value: Any, where: str, context: Mapping | None = None) -> str:
    """A variable's name: a non-empty string (a reader)."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where} = {value!r} must be a variable name")
    return value


def parameter(value: Any, where: str) -> float | int | bool | str:
    """A fixed parameter's value as TOML gives it: a number (an integer stays one, for an
    FMU's integer and Enumeration parameters), a Boolean or a string (String, or Binary in
    hexadecimal digits); the FMU's type is checked later."""
    if isinstance(value, (str, bool, int)):
        return value
    return number(value, where)
