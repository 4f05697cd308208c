"""Typed parameter records: what a component hands to the compiled code.

A component (a frozen dataclass) becomes a :class:`typing.NamedTuple` whose
fields are the dataclass's own fields, by name, so the compiled code reads
``p.eps_s`` where the TOML says ``trigger.eps_s``. The layout is derived from
the dataclass, never written a second time:

* ``float``, ``int`` and ``bool`` fields are copied;
* a ``str`` field is a choice; it is encoded as the index of its value in the
  component's ``CHOICES[field]`` tuple (the same tuple its validation uses),
  so the compiled code compares it with a named constant such as
  ``COMPARE_APPLIED = COMPARES.index("applied")``;
* a tuple of numbers becomes a float64 array; a tuple of records (or of
  components) stays a tuple of records (numba: a ``UniTuple`` when they have
  one type, a heterogeneous ``Tuple`` otherwise, which the composites of several
  joints loop over with ``literal_unroll``);
* a nested component (a dataclass with a ``record`` method) becomes its record;
  ``None`` is left out;
* a component may add derived fields (``record(..., c2=centres)``), which
  take the place of a field of the same name.

numba compiles a function once per record *type* and caches it on disk. A
record class is named after its component and a hash of its field names and
of the source of the component's module (``ETABTCRecord_3f2a...``), and it is
placed in this module's namespace: numba's cache index names the classes of
the signatures it holds, and any process can resolve those names (a class
of a component this process has not loaded resolves to a placeholder, see
:func:`__getattr__`), so a kind registered by user code can never break the
cache of another process, and an edit of its source compiles anew.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import sys
import threading
from typing import Any, NamedTuple

import numpy as np

__all__ = ["make_record", "record_class", "owner_of"]

_THIS = sys.modules[__name__]
#: record class -> component class
_OWNERS: dict[type, type] = {}
_CLASSES: dict[tuple[type, tuple[str, ...]], type] = {}
_SOURCE_HASH: dict[type, str] = {}
#: record classes are created once even when runs on threads build their first records together
_LOCK = threading.Lock()


def _source_hash(cls: type) -> str:
    """Hash of the source file of ``cls``'s module (its compiled functions live there)."""
    h = _SOURCE_HASH.get(cls)
    if h is None:
        try:
            text = inspect.getsource(sys.modules[cls.__module__])
        except (OSError, TypeError, KeyError):
            text = cls.__module__ + cls.__qualname__
        h = hashlib.sha256(text.encode()).hexdigest()[:12]
        _SOURCE_HASH[cls] = h
    return h


def record_class(cls: type, names: tuple[str, ...]) -> type:
    """The NamedTuple class of component ``cls`` with fields ``names`` (created once)."""
    key = (cls, names)
    rc = _CLASSES.get(key)
    if rc is None:
        with _LOCK:
            return _CLASSES.get(key) or _new_record_class(cls, names, key)
    return rc


def _new_record_class(cls: type, names: tuple[str, ...], key: tuple) -> type:
    """Create, register and return the record class of ``record_class`` (called under the lock)."""
    digest = hashlib.sha256(
        ("|".join(names) + _source_hash(cls) + cls.__module__).encode()
    ).hexdigest()[:12]
    name = f"{cls.__name__}Record_{digest}"
    rc = NamedTuple(name, [(n, Any) for n in names])
    rc.__module__ = __name__
    rc.__qualname__ = name
    rc.__doc__ = f"Compiled parameter record of :class:`{cls.__module__}.{cls.__qualname__}`."
    setattr(_THIS, name, rc)
    _CLASSES[key] = rc
    _OWNERS[rc] = cls
    return rc


def _encode(owner: type, name: str, value: Any) -> Any:
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # already a record
        return value
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return value
    if isinstance(value, tuple) and value and all(
            hasattr(v, "_fields") or (dataclasses.is_dataclass(v) and hasattr(v, "record")) for v in value):
        return tuple(v if hasattr(v, "_fields") else v.record() for v in value)
    if isinstance(value, str):
        choices = getattr(owner, "CHOICES", {}).get(name)
        if choices is None:
            raise TypeError(f"{owner.__name__}.{name} is a str field without CHOICES")
        return choices.index(value)
    if isinstance(value, tuple):
        return np.array(value, dtype=float)
    if isinstance(value, np.ndarray):
        return value
    if hasattr(value, "record"):
        return value.record()
    raise TypeError(f"{owner.__name__}.{name}: no record encoding for {type(value).__name__}")


def make_record(obj: Any, **derived: Any) -> Any:
    """The record of component ``obj``: its fields (encoded, see the module docstring), then ``derived``.

    A derived value replaces the field of the same name; a derived value of
    ``None`` removes it.
    """
    values: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if not f.init or f.name in derived:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        values[f.name] = _encode(type(obj), f.name, v)
    for k, v in derived.items():
        if v is not None:
            values[k] = _encode(type(obj), k, v)
    rc = record_class(type(obj), tuple(values))
    return rc(**values)


def owner_of(record_type: type) -> type | None:
    """The component class of a record class (None if it is not a record of this module)."""
    return _OWNERS.get(record_type)


def __getattr__(name: str) -> Any:
    """A placeholder for a record class this process has not created.

    numba's cache index of a compiled function names the record classes of all
    its cached signatures; unpickling it must not fail because one of them
    belongs to a component of another program. The placeholder never matches
    a real record, so nothing is loaded for it.

    The placeholder is kept in this module's namespace (until
    :func:`record_class` replaces it by the real class of that name): numba
    writes the index back with cloudpickle, which pickles a class by name only
    if the module returns that very class for its name, and otherwise by value.
    A placeholder pickled by value would stay in the index for good, and the
    signature it stood for would never be found again by any process: every
    process would compile that kernel anew (measured: 75 cached signatures of
    ``run_kernel`` after the test suite, 47 of them distinct).
    """
    if "Record_" in name and not name.startswith("__"):
        rc = NamedTuple(name, [("placeholder", Any)])  # noqa: UP014 (a name known only at run time)
        rc.__module__ = __name__
        rc.__qualname__ = name
        setattr(_THIS, name, rc)
        return rc
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
