"""Registries: the one place a kind of component is known.

A kind is registered once, in the module that defines it, by one line::

    TRIGGERS.register(MixedTrigger, check=mixed_check)

which records its name (the ``kind`` of the TOML section, ``cls.NAME``), its
integer code (the registration order) and its compiled functions. Sections
and the functions each kind provides (signatures in the base modules):

=============  ==========================================================
``PLANTS``     ``rhs(p, x, u, dx)`` (``x`` 4 n states, ``u`` n torques);
               optional ``rhs_scalar(p, x, u0, dx)`` for a one-joint plant, the
               torque a float (the engine calls it with ``u[0]``: faster)
``REFERENCES`` ``eval(p, t, out)`` (one joint) or ``eval_vec(p, t, yd)``
               (``yd`` of shape ``(n, N_DERIV)``, one row per joint)
``CONTROLLERS````eval(p, t, x, yd, xc, mem, at_sample, dxc, diag) -> u_hat``
               (one joint) or ``eval_vec(p, t, x, yd, xc, mem, at_sample,
               dxc, diag, u_hat)`` (any n, writes ``u_hat[0..n-1]``);
               optional ``init(p, t, x, yd, xc, mem)`` (one joint, ``yd``
               one row) or ``init_vec`` (``yd`` all rows)
``TRIGGERS``   ``check(p, ts, s) -> cause`` (one actuator) or
               ``check_vec(p, ts, first, k, t, T_s, xm, yd, u_hat, hold,
               sat, cause)`` (any n, writes ``cause[0..n-1]``)
=============  ==========================================================

A kind registers either the one-joint function or the ``_vec`` one (or
both). The compiled code calls the generic functions of this module
(:func:`ctrl_eval_vec`, :func:`ref_eval_vec`, and
:func:`flexjoint.triggers.base.trig_check_vec`): for a one-joint kind
they call its function on joint 0 (row 0 of ``yd``, ``u_hat[0]``, actuator 0);
the engine lets a one-joint kind run only on a one-joint plant (the config
refuses anything else). Their implementation is chosen
when numba compiles a caller, from the *type* of the record it is given
(:mod:`flexjoint.records`): each record class belongs to one component class,
and the registry gives that class's function. So the dispatch is generated
from the registry, each combination of kinds compiles (and is cached) once,
a kind added by user code works everywhere the built-in ones do, and a
record nobody registered is a compile-time error, never a silent fallback.
(The built-in single-actuator trigger rules reach the engine in one record
type, :class:`flexjoint.triggers.bank.RuleBank`, registered unlisted, so
they count as one kind there: one engine per controller serves all of them.)
Looking a kind up by name (:meth:`Registry.lookup`) raises a one-line
:class:`~flexjoint.errors.ConfigError` that names the key and the allowed
kinds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

from numba import njit
from numba.core import types as nbtypes
from numba.core.errors import TypingError
from numba.extending import overload

from ._numba_cache import compiled_only
from .errors import ConfigError, check_choice
from .records import owner_of

__all__ = [
    "Registry",
    "SIM_BACKENDS",
    "register_backend",
    "PLANTS",
    "REFERENCES",
    "CONTROLLERS",
    "TRIGGERS",
    "plant_rhs",
    "ref_eval",
    "ctrl_eval",
    "ctrl_init",
    "trig_check",
    "ref_eval_vec",
    "ctrl_eval_vec",
    "ctrl_init_vec",
]


class Registry(Mapping):
    """Kinds of one section, by name, in registration order (a read-only mapping name -> class).

    Parameters
    ----------
    section : str
        TOML section (``"trigger"``); errors name ``section.kind``.
    functions : tuple of str
        Names of the compiled functions every kind provides.
    optional : dict
        Compiled functions a kind may leave out, with the default used then.
    one_of : tuple of tuple of str
        Groups of compiled functions of which a kind provides at least one
        (``("eval", "eval_vec")``: the one-joint or the any-joint form).
    """

    def __init__(self, section: str, functions: tuple[str, ...], optional: dict | None = None,
                 one_of: tuple[tuple[str, ...], ...] = ()) -> None:
        self.section = section
        self.functions = functions
        self.optional = dict(optional or {})
        self.one_of = one_of
        self._kinds: dict[str, type] = {}
        self._impls: dict[type, dict[str, Callable]] = {}
        self._unlisted: dict[str, type] = {}  # names of the records registered with listed=False

    # ---- registration ------------------------------------------------------
    def register(self, cls: type, *, listed: bool = True, **impls: Callable) -> type:
        """Register component class ``cls`` (its ``NAME`` is the kind) with its compiled functions.

        Returns ``cls``; sets ``cls.KIND`` to the kind's integer code. ``listed=False``
        registers only the compiled functions of a record the library builds itself
        (e.g. :class:`flexjoint.triggers.bank.RuleBank`): it is not a kind, so no
        configuration can name it and it has no code.
        """
        name = getattr(cls, "NAME", None)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{cls.__name__} needs a NAME (the {self.section}.kind value)")
        taken = self._kinds.get(name) or self._unlisted.get(name)
        if taken is not None and taken is not cls:
            raise ValueError(f"{self.section} kind {name!r} is already registered "
                             f"by {taken.__qualname__}")
        missing = [f for f in self.functions if f not in impls]
        missing += [" or ".join(g) for g in self.one_of if not any(f in impls for f in g)]
        alternatives = {f for g in self.one_of for f in g}
        unknown = [f for f in impls if f not in self.functions and f not in self.optional
                   and f not in alternatives]
        if missing or unknown:
            raise ValueError(f"{self.section} kind {name!r}: needs compiled functions "
                             f"{self.functions} and one of each of {self.one_of} (+ optional "
                             f"{tuple(self.optional)}); missing {missing}, unknown {unknown}")
        # the dispatch below is called from compiled code only: the kinds' twins without
        # Python wrappers (flexjoint._numba_cache.compiled_only; the registered functions
        # themselves stay callable from Python)
        full = {k: None if f is None else compiled_only(f) for k, f in {**self.optional, **impls}.items()}
        self._impls[cls] = full
        if not listed:
            self._unlisted[name] = cls
            return cls
        self._kinds[name] = cls
        cls.KIND = list(self._kinds).index(name)
        return cls

    # ---- lookup ------------------------------------------------------------
    def lookup(self, name: Any, key: str | None = None) -> type:
        """The class of kind ``name``; a ConfigError naming ``key`` (default ``section.kind``) if unknown."""
        check_choice(key or f"{self.section}.kind", name, tuple(self._kinds))  # one-line error
        return self._kinds[name]

    def __getitem__(self, name: str) -> type:
        return self._kinds[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._kinds)

    def __len__(self) -> int:
        return len(self._kinds)

    def code(self, name: str) -> int:
        """Integer code of kind ``name`` (its registration order)."""
        return list(self._kinds).index(self.lookup(name).NAME)

    def name_of(self, obj: Any) -> str:
        """The kind name of component instance ``obj``."""
        for name, cls in self._kinds.items():
            if type(obj) is cls:
                return name
        raise ConfigError(self.section, f"{type(obj).__name__} is not a registered {self.section} kind")

    def has(self, cls: type, function: str) -> bool:
        """Whether registered class ``cls`` provides compiled ``function`` (e.g. ``"eval_vec"``)."""
        return function in self._impls.get(cls, {})

    def impl(self, record_type: Any, function: str) -> Callable | None:
        """The compiled ``function`` of the kind whose record has numba type ``record_type``.

        ``None`` for a function of a ``one_of`` group that the kind did not register.
        """
        cls = owner_of(getattr(record_type, "instance_class", None)) if isinstance(
            record_type, nbtypes.BaseNamedTuple) else None
        impls = self._impls.get(cls) if cls is not None else None
        if impls is None:
            raise TypingError(f"no registered {self.section} kind takes a record of type {record_type}; "
                              f"registered: {', '.join(self._kinds)}")
        return impls.get(function)


@njit(cache=True)
def _no_init(p, t, x, yd, xc, mem) -> None:  # pragma: no cover - compiled
    """Default ``init``: a controller without states or memory to set."""
    return


#: Plant back-ends other than the compiled engine, by ``plant.backend`` name: a function
#: ``run(cfg, run_name=None) -> SimResult`` (registered by their modules, e.g. MuJoCo's).
SIM_BACKENDS: dict[str, Callable] = {}


def register_backend(name: str, run: Callable) -> None:
    """Register the runner of plant back-end ``name`` (``plant.backend``)."""
    if name in SIM_BACKENDS and SIM_BACKENDS[name] is not run:
        raise ValueError(f"plant backend {name!r} is already registered")
    SIM_BACKENDS[name] = run


PLANTS = Registry("plant", ("rhs",), {"rhs_scalar": None})
REFERENCES = Registry("reference", (), one_of=(("eval", "eval_vec"),))
CONTROLLERS = Registry("controller", (), {"init": _no_init, "init_vec": None},
                       one_of=(("eval", "eval_vec"),))
TRIGGERS = Registry("trigger", (), one_of=(("check", "check_vec"),))


# ---------------------------------------------------------------------------
# generic compiled functions, implemented per record type from the registries
# (inlined: the call goes straight to the kind's function, no extra call level)
# ---------------------------------------------------------------------------
def plant_rhs(p, x, u, dx):  # pragma: no cover - replaced in compiled code
    """Plant state derivative into ``dx`` (``PLANTS``' ``rhs`` of ``p``'s kind).

    ``u`` is the array of the ``n`` applied torques; a float is accepted for a one-joint
    plant (it is put in a one-entry array).
    """
    raise NotImplementedError("compiled-only; call the kind's function from Python")


def ref_eval(p, t, out):  # pragma: no cover
    """Reference ``y_d`` and derivatives 1..4 at ``t`` into ``out`` (``REFERENCES``' ``eval``)."""
    raise NotImplementedError("compiled-only")


def ctrl_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag):  # pragma: no cover
    """``u_hat`` of the controller of record ``p`` (``CONTROLLERS``' ``eval``)."""
    raise NotImplementedError("compiled-only")


def ctrl_init(p, t, x, yd, xc, mem):  # pragma: no cover
    """Initial controller state (``CONTROLLERS``' ``init``)."""
    raise NotImplementedError("compiled-only")


def trig_check(p, ts, s):  # pragma: no cover
    """Cause code of the trigger of record ``p`` at sample ``s`` (``TRIGGERS``' ``check``)."""
    raise NotImplementedError("compiled-only")


@overload(plant_rhs, inline="always")
def _plant_rhs(p, x, u, dx):
    fn = PLANTS.impl(p, "rhs")
    one = PLANTS.impl(p, "rhs_scalar")
    if one is not None:  # a one-joint plant with a float-torque form: no array in the innermost call
        if isinstance(u, nbtypes.Number):
            def impl_one_float(p, x, u, dx):
                one(p, x, u, dx)

            return impl_one_float

        def impl_one(p, x, u, dx):
            one(p, x, u[0], dx)

        return impl_one
    def impl(p, x, u, dx):
        fn(p, x, u, dx)

    return impl


@overload(ref_eval, inline="always")
def _ref_eval(p, t, out):
    fn = REFERENCES.impl(p, "eval")

    def impl(p, t, out):
        fn(p, t, out)

    return impl


@overload(ctrl_eval, inline="always")
def _ctrl_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag):
    fn = CONTROLLERS.impl(p, "eval")

    def impl(p, t, x, yd, xc, mem, at_sample, dxc, diag):
        return fn(p, t, x, yd, xc, mem, at_sample, dxc, diag)

    return impl


@overload(ctrl_init, inline="always")
def _ctrl_init(p, t, x, yd, xc, mem):
    fn = CONTROLLERS.impl(p, "init")

    def impl(p, t, x, yd, xc, mem):
        fn(p, t, x, yd, xc, mem)

    return impl


@overload(trig_check, inline="always")
def _trig_check(p, ts, s):
    fn = TRIGGERS.impl(p, "check")

    def impl(p, ts, s):
        return fn(p, ts, s)

    return impl


# ---------------------------------------------------------------------------
# the generic functions for plants of any size (what the engine calls)
# ---------------------------------------------------------------------------
def ref_eval_vec(p, t, yd):  # pragma: no cover
    """References of all joints at ``t`` into ``yd`` (shape ``(n, N_DERIV)``).

    A one-joint kind writes row 0 (its ``eval``), an any-joint kind all rows (``eval_vec``).
    """
    raise NotImplementedError("compiled-only")


def ctrl_eval_vec(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat):  # pragma: no cover
    """Control law outputs of all joints into ``u_hat`` (shape ``(n,)``).

    ``eval_vec`` of the kind, or its one-joint ``eval`` on ``yd[0]`` into ``u_hat[0]``.
    """
    raise NotImplementedError("compiled-only")


def ctrl_init_vec(p, t, x, yd, xc, mem):  # pragma: no cover
    """Initial controller state (``init_vec``, else ``init`` on ``yd[0]``)."""
    raise NotImplementedError("compiled-only")



@overload(ref_eval_vec, inline="always")
def _ref_eval_vec(p, t, yd):
    vec = REFERENCES.impl(p, "eval_vec")
    if vec is not None:
        def impl_vec(p, t, yd):
            vec(p, t, yd)

        return impl_vec
    fn = REFERENCES.impl(p, "eval")

    def impl(p, t, yd):
        fn(p, t, yd[0])

    return impl


@overload(ctrl_eval_vec, inline="always")
def _ctrl_eval_vec(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat):
    vec = CONTROLLERS.impl(p, "eval_vec")
    if vec is not None:
        def impl_vec(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat):
            vec(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat)

        return impl_vec
    fn = CONTROLLERS.impl(p, "eval")

    def impl(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat):
        u_hat[0] = fn(p, t, x, yd[0], xc, mem, at_sample, dxc, diag)

    return impl


@overload(ctrl_init_vec, inline="always")
def _ctrl_init_vec(p, t, x, yd, xc, mem):
    vec = CONTROLLERS.impl(p, "init_vec")
    if vec is not None:
        def impl_vec(p, t, x, yd, xc, mem):
            vec(p, t, x, yd, xc, mem)

        return impl_vec
    fn = CONTROLLERS.impl(p, "init")

    def impl(p, t, x, yd, xc, mem):
        fn(p, t, x, yd[0], xc, mem)

    return impl

