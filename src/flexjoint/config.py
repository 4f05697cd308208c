"""Scenarios: one frozen :class:`Config` holds every component of a run.

A config is built from a nested dict (a TOML file or a preset) by
:func:`config_from_dict`, which rejects unknown keys and wrong types with a
:class:`~flexjoint.errors.ConfigError` that names the dotted key. Sections::

    name, description        what the scenario is
    [plant]                  kind = "single-link" (default) | any registered plant kind,
                             then its fields, plus backend = "analytic" | "mujoco"
    [plant.friction]         Friction fields (single-link)
    [saturation]             kind, u_max
    [reference]              kind = "sines" | "smooth_step", then its fields
    [controller]             kind = "etabtc" | "feedforward" | "pd_gravity" | ..., then its fields
    [trigger]                kind = "periodic" | "mixed" | ..., then its fields
    [sim]                    SimOptions fields
    [noise]                  Noise fields
    [network]                Network fields (the controller-actuator channel, off by default)

:func:`apply_overrides` applies ``--set dotted.key=value`` pairs (values
parsed as TOML literals, else taken as strings) to the nested dict before it
is built, so every override is validated like a file value.

Composite kinds (``controller.kind = "decentralised"``, ``reference.kind =
"per-joint"``, ``trigger.kind = "per-actuator"``) hold arrays of tables
(``[[controller.joints]]``), each a complete one-joint table with its own
``kind``; the component class names them in ``SUB_KINDS`` and they are built
here like a section. One table is broadcast to every joint
(``broadcast(n)`` of the component, called once the plant is known).
"""

from __future__ import annotations

import copy
import functools
import math
import re
import tomllib
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import tomli_w

from .controllers import CONTROLLERS, ETABTC
from .errors import ConfigError, check_choice, check_nonnegative, check_positive
from .network.channel import Network
from .plant import PlantParams
from .plants.independent import IndependentLinks  # noqa: F401  (registers plant.kind "independent-links")
from .records import make_record
from .reference import paper_reference
from .registry import PLANTS, REFERENCES
from .robots.plants import TwoLinkPlant  # noqa: F401  (registers plant.kind "two-link" and "urdf")
from .saturation import Saturation
from .triggers import TRIGGERS, Periodic

__all__ = [
    "Config",
    "SimOptions",
    "Noise",
    "config_from_dict",
    "config_to_dict",
    "apply_overrides",
    "value_at",
    "load_config",
    "dumps_config",
    "REFERENCES",
]

BACKENDS = ("analytic", "mujoco")
X0_MODES = ("given", "reference")
INTEGRATIONS = ("joint", "sampled")
JOINT = INTEGRATIONS.index("joint")
#: Largest recording a run may allocate, bytes (``sim.record_every`` thins long runs).
RECORDING_BUDGET = 2 * 1024**3
#: The kind a section has when its table does not name one.
_DEFAULT_KINDS = {"controller": "etabtc", "trigger": "periodic", "reference": "sines",
                  "plant": PlantParams.NAME}


@dataclass(frozen=True)
class SimOptions:
    """Integration and sampling options.

    Parameters
    ----------
    h : float
        RK4 step, s (> 0). Default 1e-4.
    t_end : float
        Horizon, s (> 0). Default 20.
    sample_period : float
        Controller sample period ``T_s``, s; a whole multiple of ``h``.
        Default 1e-4 (= h).
    x0 : tuple of float
        Initial plant state (rad, rad/s), ``plant.n_state`` entries (checked
        by :class:`Config`): ``[q, q', q_m, q_m']`` for one joint,
        ``[q_1..q_n, q_1'..q_n', theta_1..theta_n, theta_1'..theta_n']`` for n.
        Paper: zeros. The default (four zeros) means zeros of any length.
    x0_mode : {"given", "reference"}
        ``"reference"`` starts on the flat-output state matching ``y_d(0)``
        (inverse dynamics) instead of ``x0``.
    controller_integration : {"joint", "sampled"}
        Controller states integrated with the plant (``"joint"``) or advanced
        once per sample with the measurement held (``"sampled"``, as the
        step API and the MuJoCo backend do).
    divergence_bound : float
        A state or ``u_hat`` above this magnitude ends the run as diverged.
    seed : int
        Seed of the measurement noise generator (>= 0).
    record_every : int
        Record every ``record_every``-th controller sample (and the last one),
        >= 1. Default 1 (every sample). The metrics are computed on the
        recorded rows.
    """

    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "x0_mode": X0_MODES, "controller_integration": INTEGRATIONS,
    }

    h: float = 1e-4
    t_end: float = 20.0
    sample_period: float = 1e-4
    x0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    x0_mode: str = "given"
    controller_integration: str = "joint"
    divergence_bound: float = 1e6
    seed: int = 0
    record_every: int = 1

    def __post_init__(self) -> None:
        h = check_positive("sim.h", self.h)
        t_end = check_positive("sim.t_end", self.t_end)
        ts = check_positive("sim.sample_period", self.sample_period)
        object.__setattr__(self, "h", h)
        object.__setattr__(self, "t_end", t_end)
        object.__setattr__(self, "sample_period", ts)
        ratio = ts / h
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ConfigError(
                "sim.sample_period",
                f"must be a whole multiple of sim.h={h:g} (got {ts:g}, ratio {ratio:.6g})",
            )
        if t_end < ts * (1.0 - 1e-9):
            raise ConfigError(
                "sim.t_end", f"is shorter than one controller sample (sim.sample_period={ts:g})"
            )
        n = t_end / ts
        if abs(n - round(n)) > 1e-6 * max(n, 1.0):
            raise ConfigError(
                "sim.t_end", f"must be a whole multiple of sim.sample_period={ts:g} (got {t_end:g})"
            )
        if round(n) > 50_000_000:
            raise ConfigError(
                "sim.t_end", "more than 5e7 controller samples; raise sim.sample_period"
            )
        if round(n) * round(ratio) > 2_000_000_000:
            raise ConfigError(
                "sim.h", f"more than 2e9 RK4 steps over the horizon (h = {h:g} s); raise sim.h"
            )
        x0 = tuple(self.x0)
        if len(x0) == 0 or len(x0) % 4:
            raise ConfigError("sim.x0", f"needs 4 n values, n the joints ([q, q_dot, q_m, q_m_dot] for "
                              f"one joint; got {len(x0)})")
        for i, v in enumerate(x0):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"sim.x0[{i}]", f"must be a finite number (got {v!r})")
        object.__setattr__(self, "x0", tuple(float(v) for v in x0))
        for name, allowed in self.CHOICES.items():
            check_choice(f"sim.{name}", getattr(self, name), allowed)
        object.__setattr__(
            self, "divergence_bound", check_positive("sim.divergence_bound", self.divergence_bound)
        )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**63:
            raise ConfigError("sim.seed", f"must be an integer in [0, 2**63) (got {self.seed!r})")
        if isinstance(self.record_every, bool) or not isinstance(self.record_every, int) or \
                self.record_every < 1:
            raise ConfigError("sim.record_every", f"must be an integer >= 1 (got {self.record_every!r})")

    @property
    def steps_per_sample(self) -> int:
        """``m = T_s / h``."""
        return int(round(self.sample_period / self.h))

    @property
    def n_samples(self) -> int:
        """Number of controller sample intervals over the horizon."""
        return int(round(self.t_end / self.sample_period))

    @property
    def T_s(self) -> float:
        """The sample period every path runs on, ``m h`` s (``sample_period`` up to rounding).

        The sample clock is ``t_k = k m h``; the compiled engine, the step API
        and the other back-ends all take ``T_s`` from here.
        """
        return self.steps_per_sample * self.h

    @property
    def n_rows(self) -> int:
        """Rows of the recording: samples ``0, r, 2r, ...`` (``r = record_every``) and the last."""
        n, r = self.n_samples, self.record_every
        return n // r + 1 + (1 if n % r else 0)

    def row_samples(self) -> np.ndarray:
        """Sample index of each recorded row."""
        idx = np.arange(0, self.n_samples + 1, self.record_every)
        if idx[-1] != self.n_samples:
            idx = np.append(idx, self.n_samples)
        return idx

    def record(self) -> Any:
        """The compiled record: the fields by name, plus ``steps_per_sample``, ``n_samples``, ``T_s``."""
        return make_record(self, steps_per_sample=self.steps_per_sample, n_samples=self.n_samples,
                           T_s=self.T_s)


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise on what the controller sees, held over each sample.

    Parameters
    ----------
    std : tuple of float, or float
        Standard deviations for ``[q, q', q_m, q_m']`` (rad, rad/s), >= 0. One
        number applies to all four channels (``std = 1e-3`` in TOML, like
        ``--noise-std 1e-3``); it is stored as the 4-tuple. With n joints: a
        list of ``4 n`` (the state order), or one number (or four equal
        ones) for all channels.
    """

    std: tuple[float, ...] | float = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if isinstance(self.std, int | float) and not isinstance(self.std, bool):
            s = (check_nonnegative("noise.std", self.std),) * 4
        elif isinstance(self.std, list | tuple):
            s = tuple(self.std)
        else:
            raise ConfigError("noise.std", f"must be a number or a list of 4 numbers (got {self.std!r})")
        if len(s) == 0 or len(s) % 4:
            raise ConfigError("noise.std", f"needs 4 values (4 n for n joints; got {len(s)})")
        object.__setattr__(
            self, "std", tuple(check_nonnegative(f"noise.std[{i}]", v) for i, v in enumerate(s))
        )

    @property
    def active(self) -> bool:
        """Whether any channel is noisy."""
        return any(v > 0.0 for v in self.std)

    def stds(self, nx: int) -> np.ndarray:
        """The ``nx`` channels' standard deviations (four equal values are broadcast)."""
        s = np.asarray(self.std, dtype=float)
        if s.size == nx:
            return s
        if s.size == 4 and np.all(s == s[0]):
            return np.full(nx, s[0])
        raise ConfigError("noise.std", f"needs 1 or {nx} values, one per plant state (got {s.size})")


@dataclass(frozen=True)
class Config:
    """A complete scenario: plant, actuator, reference, controller, trigger, options.

    ``backend`` is the ``[plant]`` table's ``backend`` key: ``"analytic"``
    (the compiled model) or ``"mujoco"`` (MuJoCo as the plant). ``plant`` is
    any registered plant kind (:data:`flexjoint.registry.PLANTS`); the other
    components are checked against its ``n_joints`` (one-joint kinds only on
    one joint, lists of the right length, ``sim.x0`` of ``n_state`` entries).
    """

    name: str = "custom"
    description: str = ""
    plant: Any = field(default_factory=PlantParams)
    backend: str = "analytic"
    saturation: Saturation = field(default_factory=Saturation)
    reference: Any = field(default_factory=paper_reference)
    controller: Any = field(default_factory=ETABTC)
    trigger: Any = field(default_factory=Periodic)
    sim: SimOptions = field(default_factory=SimOptions)
    noise: Noise = field(default_factory=Noise)
    network: Network = field(default_factory=Network)

    def __post_init__(self) -> None:
        check_choice("plant.backend", self.backend, BACKENDS)
        self._check_sizes()
        if self.network.active and self.sim.controller_integration != "sampled":
            raise ConfigError(
                "network",
                "a channel needs sim.controller_integration = 'sampled' (a controller across a "
                "network sees only the sampled measurements)",
            )
        self._check_recording()

    @property
    def n_joints(self) -> int:
        """Joints (= actuators) of the plant."""
        return int(self.plant.n_joints)

    def _check_sizes(self) -> None:
        """Fit every component to the plant's joints (broadcast composites, check lengths)."""
        n = self.n_joints
        kind = f"plant.kind = {self.plant.NAME!r} ({n} joints)"
        for section in ("controller", "trigger", "reference"):
            comp = getattr(self, section)
            if hasattr(comp, "broadcast"):
                object.__setattr__(self, section, comp.broadcast(n))
        c = self.controller
        c_joints = getattr(c, "n_joints", 1)
        if c_joints is not None and c_joints != n:
            hint = " (use controller.kind = 'decentralised' with [[controller.joints]])" \
                if c_joints == 1 else ""
            raise ConfigError("controller.kind", f"{c.NAME!r} is a law for {c_joints} joint(s), "
                              f"the plant has {kind}{hint}")
        r = self.reference
        r_joints = getattr(r, "n_joints", 1)
        if r_joints != n:
            hint = " (use reference.kind = 'per-joint' with [[reference.joints]])" if r_joints == 1 else ""
            raise ConfigError("reference.kind", f"{r.NAME!r} is a reference for {r_joints} joint(s), "
                              f"the plant has {kind}{hint}")
        tr = self.trigger
        t_act = getattr(tr, "n_actuators", getattr(tr, "ACTUATORS", 1))
        if t_act is not None and t_act != n:
            hint = " (use trigger.kind = 'per-actuator' or 'vector')" if t_act == 1 else ""
            raise ConfigError("trigger.kind", f"{tr.NAME!r} is a rule for {t_act} actuator(s), the "
                              f"plant has {kind}{hint}")
        self.saturation.limits(n)  # a list of u_max must have one entry per actuator
        nx = self.plant.n_state
        x0 = self.sim.x0
        if len(x0) != nx:
            if x0 == (0.0, 0.0, 0.0, 0.0):  # the default: zeros of the plant's size
                object.__setattr__(self, "sim", replace(self.sim, x0=(0.0,) * nx))
            else:
                names = ", ".join(self.plant.state_names())
                raise ConfigError("sim.x0", f"needs {nx} values [{names}] for {kind} (got {len(x0)})")
        self.noise.stds(nx)
        if self.network.active and n != 1:
            raise ConfigError("network", f"the channel carries one actuator's command; {kind}")

    def recording_bytes(self) -> int:
        """Memory of this run's recording, bytes (8 per float, 1 per cause, per row; 8 per actuator)."""
        nx = self.plant.n_state
        nu = self.n_joints
        per_row = 8 * (nx + self.controller.n_states + 5 * nu + 3 * nu + len(self.controller.diag_names)) \
            + nu
        return self.sim.n_rows * per_row + 8 * nu  # + the per-actuator update counts

    def _check_recording(self) -> None:
        need = self.recording_bytes()
        if need > RECORDING_BUDGET:
            raise ConfigError(
                "sim.t_end",
                f"the recording would need {need / 1024**3:.1f} GiB (budget "
                f"{RECORDING_BUDGET / 1024**3:.0f} GiB); shorten sim.t_end, raise "
                f"sim.sample_period or record fewer rows with sim.record_every",
            )

    def with_overrides(self, overrides: dict[str, Any]) -> Config:
        """A copy with dotted-key overrides applied (``{"plant.K": 2.2}``), validated."""
        return config_from_dict(apply_overrides(config_to_dict(self), overrides))

    def replace(self, **changes: Any) -> Config:
        """``dataclasses.replace`` on the top level."""
        return replace(self, **changes)


# ---------------------------------------------------------------------------
# dict <-> dataclass
# ---------------------------------------------------------------------------
def _is_optional_dc(tp: Any) -> type | None:
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and is_dataclass(args[0]):
            return args[0]
    return None


def _coerce(tp: Any, value: Any, key: str) -> Any:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"must be a number (got {value!r})")
        if not math.isfinite(float(value)):
            raise ConfigError(key, f"must be a finite number (got {value!r})")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"must be an integer (got {value!r})")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"must be a string (got {value!r})")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"must be true or false (got {value!r})")
        return value
    origin = typing.get_origin(tp)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(key, f"must be a list (got {value!r})")
        args = typing.get_args(tp)
        elem = args[0] if args else float
        if len(args) > 1 and args[1] is not Ellipsis and len(value) != len(args):
            raise ConfigError(key, f"needs {len(args)} values (got {len(value)})")
        return tuple(_coerce(elem, v, f"{key}[{i}]") for i, v in enumerate(value))
    dc = _is_optional_dc(tp) or (tp if is_dataclass(tp) else None)
    if dc is not None:
        if value is None:
            return None
        if not isinstance(value, dict):
            raise ConfigError(key, f"must be a table (got {value!r})")
        try:
            return _build(dc, value, key)
        except ConfigError as err:
            # component validators name their own section ("plant.J"); re-root
            # the field at this key ("controller.nominal.J")
            own = {"PlantParams": "plant", "Friction": "plant.friction"}.get(dc.__name__)
            if own and err.field.startswith(own + ".") and not err.field.startswith(key + "."):
                raise ConfigError(key + err.field[len(own) :], err.message) from None
            raise
    return value


@functools.cache
def _fields_of(cls: type) -> tuple[dict[str, Any], tuple[str, ...]]:
    """Resolved type hints and ``init`` field names of dataclass ``cls``, computed once per class.

    ``typing.get_type_hints`` evaluates every annotation string (about 1 ms a
    class); a Monte Carlo job builds thousands of configs from the same classes.
    """
    return typing.get_type_hints(cls), tuple(f.name for f in fields(cls) if f.init)


def _build(cls: type, data: dict, prefix: str, skip: tuple[str, ...] = ()) -> Any:
    hints, names = _fields_of(cls)
    allowed = [n for n in names if n not in skip]
    subs = getattr(cls, "SUB_KINDS", {})
    kwargs = {}
    for key, value in data.items():
        if key in skip:
            continue
        if key not in allowed:
            raise ConfigError(f"{prefix}.{key}", f"unknown key; allowed: {', '.join(allowed)}")
        if key in subs:
            kwargs[key] = _kinded_list(value, f"{prefix}.{key}", subs[key])
        else:
            kwargs[key] = _coerce(hints[key], value, f"{prefix}.{key}")
    return cls(**kwargs)


def _kinded_list(value: Any, key: str, registry: Any) -> tuple:
    """An array of kinded tables (``[[controller.joints]]``) as a tuple of components."""
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list | tuple) or not value:
        raise ConfigError(key, f"must be a non-empty array of tables ([[{key}]]; got {value!r})")
    out = []
    for i, table in enumerate(value):
        if is_dataclass(table):  # already a component
            out.append(table)
            continue
        if not isinstance(table, dict):
            raise ConfigError(f"{key}[{i}]", f"must be a table (got {table!r})")
        cls = registry.lookup(table.get("kind", _DEFAULT_KINDS[registry.section]), f"{key}[{i}].kind")
        try:
            out.append(_build(cls, table, f"{key}[{i}]", skip=("kind",)))
        except ConfigError as err:  # the entry's own checks name its section ("controller.k1")
            own = registry.section + "."
            if err.field.startswith(own) and not err.field.startswith(key):
                raise ConfigError(f"{key}[{i}].{err.field[len(own):]}", err.message) from None
            raise
    return tuple(out)


def _section(data: dict, name: str) -> dict:
    sec = data.get(name, {})
    if not isinstance(sec, dict):
        raise ConfigError(name, f"must be a table (got {sec!r})")
    return dict(sec)


def _kinded(data: dict, name: str, registry: Any, default: str) -> Any:
    sec = _section(data, name)
    cls = registry.lookup(sec.get("kind", default))
    return _build(cls, sec, name, skip=("kind",))


def config_from_dict(data: dict) -> Config:
    """Build and validate a :class:`Config` from a nested dict (TOML layout)."""
    if not isinstance(data, dict):
        raise ConfigError("", "a config must be a table")
    known = {
        "name",
        "description",
        "plant",
        "saturation",
        "reference",
        "controller",
        "trigger",
        "sim",
        "noise",
        "network",
    }
    for key in data:
        if key not in known:
            raise ConfigError(key, f"unknown section; allowed: {', '.join(sorted(known))}")
    plant_sec = _section(data, "plant")
    backend = plant_sec.pop("backend", "analytic")
    if not isinstance(backend, str):
        raise ConfigError("plant.backend", f"must be a string (got {backend!r})")
    plant = _build(PLANTS.lookup(plant_sec.get("kind", PlantParams.NAME)), plant_sec, "plant", skip=("kind",))
    name = data.get("name", "custom")
    desc = data.get("description", "")
    if not isinstance(name, str):
        raise ConfigError("name", f"must be a string (got {name!r})")
    if not isinstance(desc, str):
        raise ConfigError("description", f"must be a string (got {desc!r})")
    return Config(
        name=name,
        description=desc,
        plant=plant,
        backend=backend,
        saturation=_build(Saturation, _section(data, "saturation"), "saturation"),
        reference=_kinded(data, "reference", REFERENCES, "sines"),
        controller=_kinded(data, "controller", CONTROLLERS, "etabtc"),
        trigger=_kinded(data, "trigger", TRIGGERS, "periodic"),
        sim=_build(SimOptions, _section(data, "sim"), "sim"),
        noise=_build(Noise, _section(data, "noise"), "noise"),
        network=_build(Network, _section(data, "network"), "network"),
    )


def _dc_to_dict(obj: Any) -> dict:
    out: dict[str, Any] = {}
    for f in fields(obj):
        if not f.init:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        if f.name in getattr(obj, "SUB_KINDS", {}):  # kinded tables (composites of several joints)
            if isinstance(v, tuple):
                out[f.name] = [{"kind": e.NAME, **_dc_to_dict(e)} for e in v]
            else:
                out[f.name] = {"kind": v.NAME, **_dc_to_dict(v)}
        elif is_dataclass(v):
            out[f.name] = _dc_to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = [_dc_to_dict(e) if is_dataclass(e) else e for e in v]
        else:
            out[f.name] = v
    return out


def config_to_dict(cfg: Config) -> dict:
    """The complete nested-dict form of ``cfg`` (every field, defaults included)."""
    # kind after the fields: a single-link table reads as before ("[plant]\nM = 0.25 ...")
    plant = {**_dc_to_dict(cfg.plant), "kind": PLANTS.name_of(cfg.plant), "backend": cfg.backend}
    return {
        "name": cfg.name,
        "description": cfg.description,
        "plant": plant,
        "saturation": _dc_to_dict(cfg.saturation),
        "reference": {"kind": REFERENCES.name_of(cfg.reference), **_dc_to_dict(cfg.reference)},
        "controller": {"kind": CONTROLLERS.name_of(cfg.controller), **_dc_to_dict(cfg.controller)},
        "trigger": {"kind": TRIGGERS.name_of(cfg.trigger), **_dc_to_dict(cfg.trigger)},
        "sim": _dc_to_dict(cfg.sim),
        "noise": _dc_to_dict(cfg.noise),
        **({"network": _dc_to_dict(cfg.network)} if cfg.network.active else {}),
    }


def dumps_config(cfg: Config) -> str:
    """The complete TOML text of ``cfg``."""
    return tomli_w.dumps(config_to_dict(cfg))


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


# ---------------------------------------------------------------------------
# overrides (--set)
# ---------------------------------------------------------------------------
#: ``*`` in an override key: every entry of a list (``controller.joints[*].k1``).
ALL_ENTRIES = "*"
_KEY_PART = re.compile(r"([^\[\]]+)((?:\[[^\[\]]*\])*)")
_KEY_FORM = ("an override key is dotted names like plant.K; an entry of a list is plant.K[0] or plant.K.0 "
             "(counted from 0), every entry plant.K[*]")
#: Sections whose table is one class, and sections whose ``kind`` picks the class.
_PLAIN_SECTIONS: dict[str, type] = {"saturation": Saturation, "sim": SimOptions, "noise": Noise,
                                    "network": Network}
_KINDED_SECTIONS = {"plant": PLANTS, "controller": CONTROLLERS, "trigger": TRIGGERS, "reference": REFERENCES}


def _parse_key(key: str) -> list[str | int]:
    """``"controller.joints[1].k1"`` or ``"controller.joints.1.k1"`` -> ``["controller", "joints", 1, "k1"]``.

    An index counts from 0; ``*`` (:data:`ALL_ENTRIES`) stays a string.
    """
    path: list[str | int] = []
    for part in key.split("."):
        m = _KEY_PART.fullmatch(part.strip())
        if m is None:
            raise ConfigError(key, _KEY_FORM)
        name, brackets = m.groups()
        inner = re.findall(r"\[([^\[\]]*)\]", brackets)
        tokens = [(name.strip(), False)] + [(t.strip(), True) for t in inner]
        for tok, bracketed in tokens:
            if re.fullmatch(r"[0-9]+", tok):
                path.append(int(tok))
            elif tok == ALL_ENTRIES:
                path.append(ALL_ENTRIES)
            elif bracketed or not tok:
                raise ConfigError(key, _KEY_FORM)
            else:
                path.append(tok)
    if not isinstance(path[0], str) or path[0] == ALL_ENTRIES:
        raise ConfigError(key, _KEY_FORM)
    return path


def _path_text(path: Sequence[str | int]) -> str:
    """``path`` as errors name a field: dotted, list entries in brackets (``controller.joints[1].k1``)."""
    out = ""
    for p in path:
        out += f"[{p}]" if _is_index(p) else (f".{p}" if out else str(p))
    return out


def _is_index(p: str | int) -> bool:
    return isinstance(p, int) or p == ALL_ENTRIES


def _what(v: Any) -> str:
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, str):
        return f"a string ({v!r})"
    if v is None:
        return "not set"
    return f"{v!r}"


def _table_class(path: Sequence[str | int], node: dict, parent: type | None) -> type | None:
    """The component class the table ``node`` at ``path`` builds (``None``: not known, nothing to fill in)."""
    try:
        if len(path) == 1:
            reg = _KINDED_SECTIONS.get(path[0])
            if reg is not None:
                return reg.lookup(node.get("kind", _DEFAULT_KINDS[path[0]]))
            return _PLAIN_SECTIONS.get(path[0])
        if parent is None or not is_dataclass(parent):
            return None
        hints = _fields_of(parent)[0]
        if isinstance(path[-1], int):  # an entry of the list field path[-2]
            reg = getattr(parent, "SUB_KINDS", {}).get(path[-2])
            if reg is not None:
                return reg.lookup(node.get("kind", _DEFAULT_KINDS[reg.section]))
            args = typing.get_args(hints.get(path[-2]))  # tuple[PlantParams, ...]
            return args[0] if args and is_dataclass(args[0]) else None
        tp = hints.get(path[-1])
        return _is_optional_dc(tp) or (tp if is_dataclass(tp) else None)
    except ConfigError:  # a bad kind: config_from_dict names it
        return None


def _plant_joints(root: dict) -> int:
    """Joints of the plant in ``root`` (how many one broadcast table stands for)."""
    sec = _section(root, "plant")
    sec.pop("backend", None)
    cls = PLANTS.lookup(sec.get("kind", PlantParams.NAME))
    return int(_build(cls, sec, "plant", skip=("kind",)).n_joints)


def _entries(root: dict, node: dict, cls: type | None, path: Sequence[str | int], index: str | int) -> list:
    """``node[path[-1]]`` as a list that has entry ``index``, stored back into ``node``.

    A list in the table is used as it is; a single table in a list field of
    kinded tables (``[controller.joints]``) is a list of one; any other value
    is replaced by the one the component built from ``node`` holds (``plant.K
    = 100``, or no ``K``, on a two-link plant: both joints' values). A list of
    one kinded table, which the config uses for every joint, is written out
    for every joint when one entry is named (``*`` keeps the one table).
    """
    name, where = path[-1], _path_text(path)
    value = node.get(name)
    kinded = name in getattr(cls, "SUB_KINDS", {})
    if isinstance(value, dict) and kinded:
        value = [value]
    if not isinstance(value, list):
        built = None
        if cls is not None:
            names = _fields_of(cls)[1]
            if name not in names:
                raise ConfigError(where, f"unknown key; allowed: {', '.join(names)}")
            comp = _build(cls, {k: v for k, v in node.items() if k in names}, _path_text(path[:-1]))
            built = _dc_to_dict(comp).get(name)
        if not isinstance(built, list):
            raise ConfigError(where, f"is {_what(value if value is not None else built)}, not a list; an "
                              f"index ({where}[0] or {where}.0, counted from 0) selects an entry of a list")
        value = built
    n = len(value)
    broadcast = kinded and n == 1 and typing.get_origin(_fields_of(cls)[0].get(name)) is tuple
    if broadcast and isinstance(index, int):
        n = _plant_joints(root)
        if index < n:
            value = [copy.deepcopy(value[0]) for _ in range(n)]
    if isinstance(index, int) and index >= len(value):
        one = f" (one table, used for all {n} joints)" if broadcast else ""
        have = n if broadcast else len(value)
        if n == 0:
            raise ConfigError(f"{where}[{index}]", f"no such entry: {where} has no entries")
        raise ConfigError(f"{where}[{index}]", f"no such entry: {where} has {have} "
                          f"entries{one}, indices 0 to {n - 1} (counted from 0: joint 1 is {where}[0])")
    node[name] = value
    return value


def _assign(root: dict, node: Any, cls: type | None, path: list[str | int], i: int, value: Any,
            entry_kind: str | None) -> None:
    """Set ``path[i:]`` below ``node`` to ``value``.

    ``node`` is a table of class ``cls`` (``None``: unknown), or a list whose
    owner table has class ``cls``. ``entry_kind`` is the default kind of
    ``node`` when it is an entry of a list of kinded tables (a change of its
    ``kind`` drops the old kind's keys, as for a section), else ``None``.
    """
    part, last = path[i], i == len(path) - 1
    if isinstance(node, list):  # part is an index that _entries checked, or *
        reg = getattr(cls, "SUB_KINDS", {}).get(path[i - 1])
        for j in range(len(node)) if part == ALL_ENTRIES else [part]:
            if last:
                node[j] = copy.deepcopy(value)
                continue
            entry, sub = node[j], [*path[:i], j]
            if not isinstance(entry, dict):
                raise ConfigError(_path_text(path), f"{_path_text(sub)} is {_what(entry)}, not a table")
            _assign(root, entry, _table_class(sub, entry, cls), path, i + 1, value,
                    _DEFAULT_KINDS[reg.section] if reg is not None else None)
        return
    if _is_index(part):
        raise ConfigError(_path_text(path[:i]), "is a table, not a list; an index "
                          f"({_path_text(path[: i + 1])}) selects an entry of a list")
    if last:
        if part == "kind" and (i == 1 or entry_kind is not None):
            current = node.get("kind", _DEFAULT_KINDS.get(path[0]) if i == 1 else entry_kind)
            if current != value:
                plant = i == 1 and path[0] == "plant" and "backend" in node
                keep = {"backend": node["backend"]} if plant else {}
                node.clear()
                node.update(keep)
        node[part] = value
        return
    here = path[: i + 1]
    if _is_index(path[i + 1]):
        if i == 0:
            raise ConfigError(part, f"is a section (a table), not a list; {_path_text(path[:2])} selects an "
                              "entry of a list")
        _assign(root, _entries(root, node, cls, here, path[i + 1]), cls, path, i + 1, value, None)
        return
    child = node.get(part)
    if child is None:
        child = node[part] = {}
    if isinstance(child, list):
        w = _path_text(here)
        raise ConfigError(w, f"is a list of {len(child)} entries; name one ({w}[0].{path[i + 1]} or "
                          f"{w}.0.{path[i + 1]}, counted from 0) or all ({w}[*].{path[i + 1]})")
    if not isinstance(child, dict):
        raise ConfigError(_path_text(path), f"{_path_text(here)} is {_what(child)}, not a table")
    _assign(root, child, _table_class(here, child, cls), path, i + 1, value, None)


def canonical_key(key: str) -> str:
    """The one spelling of override key ``key``: list entries in brackets (``plant.K.1`` -> ``plant.K[1]``).

    Raises
    ------
    ConfigError
        ``key`` is not an override key.
    """
    return _path_text(_parse_key(key))


def value_at(data: dict, key: str) -> Any:
    """The value at override key ``key`` (``plant.K[1]``, ``controller.joints.0.k1``) in nested ``data``.

    Nothing is filled in: use the complete dict of :func:`config_to_dict` to
    read per-joint values that the scenario file leaves to their defaults.

    Raises
    ------
    KeyError
        ``data`` has no value there (``*`` names no single value).
    ConfigError
        ``key`` is not an override key.
    """
    node: Any = data
    for p in _parse_key(key):
        if isinstance(p, int) and isinstance(node, list) and p < len(node):
            node = node[p]
        elif isinstance(p, str) and p != ALL_ENTRIES and isinstance(node, dict) and p in node:
            node = node[p]
        else:
            raise KeyError(key)
    return node


def apply_overrides(data: dict, overrides: dict[str, Any] | list[str]) -> dict:
    """Return a copy of ``data`` with dotted-key overrides applied.

    ``overrides`` is a mapping ``{"plant.K": 2.2}`` or a list of
    ``"plant.K=2.2"`` strings (values parsed as TOML literals, else strings).
    A changed ``controller.kind`` / ``trigger.kind`` / ``reference.kind`` /
    ``plant.kind`` drops the old kind's other keys (``plant.backend`` stays).

    An entry of a list is named by its index, counted from 0, in brackets or
    as a dotted part: ``controller.joints[1].k1`` = ``controller.joints.1.k1``
    (joint 2's table of ``[[controller.joints]]``), ``plant.K[0]`` (joint 1's
    stiffness); ``*`` names every entry (``trigger.actuators[*].eps_s``). The
    list is the one the scenario has, or the one its component fills in: a
    per-joint value given as one number (``plant.K = 100``) or left out, and
    one table that stands for every joint (``[[trigger.actuators]]`` once),
    are written out per joint first. A changed ``kind`` of a list entry drops
    that entry's other keys.
    """
    out = copy.deepcopy(data)
    items: list[tuple[str, Any]] = []
    if isinstance(overrides, dict):
        items = list(overrides.items())
    else:
        for item in overrides:
            if "=" not in item:
                raise ConfigError(item, "an override must look like section.key=value")
            key, _, text = item.partition("=")
            items.append((key.strip(), _parse_value(text.strip())))
    for key, value in items:
        _assign(out, out, None, _parse_key(key), 0, value, None)
    return out


def load_config(path: str | Path) -> dict:
    """Read a TOML scenario file into a nested dict (not yet validated)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(path), "config file not found")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"malformed TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(str(path), "not a UTF-8 text file") from None
