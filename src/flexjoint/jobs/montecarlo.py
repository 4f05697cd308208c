"""Monte Carlo jobs: plant parameters drawn from their uncertainty, noise, initial spread.

Run ``i`` of a job with seed ``S`` has the seed ``s_i = run_seed(S, i)``
(the state of ``SeedSequence(S).spawn(n)[i]``); it is the run's
``sim.seed`` (measurement noise), and every drawn quantity ``KEY`` comes
from its own stream ``SeedSequence(s_i, spawn_key=(crc32(KEY),))``. So a run
is reproducible alone from its row, and adding a distribution does not
change the draws of the others. Each row stores the exact overrides; its
``replay`` column is the ``flexjoint simulate`` command that reruns it.

Distributions (``--dist KEY=SPEC``):

* ``rel:f``          uniform in ``nominal * [1 - f, 1 + f]`` (default for
  ``plant.K``, ``plant.J``, ``plant.B``, ``plant.M`` with ``f = --spread``);
* ``uniform:lo:hi``  uniform in ``[lo, hi]``;
* ``normal:mu:sd``   normal (a draw the config rejects, e.g. a negative
  stiffness, is an ``"error"`` row).

Initial-condition spread (``--x0-spread``): the run starts at its nominal
initial state (``sim.x0``, or the flat-output state on ``y_d(0)`` of the
drawn plant when ``sim.x0_mode = "reference"``) plus a uniform offset in
``[-s_j, s_j]`` per state, written as ``sim.x0`` with ``sim.x0_mode = "given"``.
With ``n`` joints four half-widths are those of ``q, q', theta, theta'`` of
every joint (or give ``4 n``, one per state).

Result columns: one per drawn key (``plant.K``); a key with one value per
joint (``plant.K`` of a robot) has one column per joint, ``plant.K[0]``,
``plant.K[1]``, ... (counted from 0, the ``--set`` names of the entries);
the initial-state spread has ``sim.x0[0]`` ... ``sim.x0[4 n - 1]``.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config, canonical_key, config_to_dict, value_at
from ..errors import ConfigError
from ..sim.simulate import initial_state
from .design import (
    Column,
    RunSpec,
    check_design_size,
    check_key,
    child_rng,
    config_leaves,
    parse_assignment,
    run_seed,
)
from .executor import Job

__all__ = [
    "Distribution",
    "parse_dist",
    "default_dists",
    "with_default_dists",
    "draw_overrides",
    "montecarlo_job",
    "DEFAULT_KEYS",
]

DEFAULT_KEYS = ("plant.K", "plant.J", "plant.B", "plant.M")
DIST_KINDS = ("rel", "uniform", "normal")


@dataclass(frozen=True)
class Distribution:
    """Distribution of one scalar config value (``rel`` also of a list: each entry drawn alone).

    Parameters
    ----------
    key : str
        Dotted config key (a float).
    kind : {"rel", "uniform", "normal"}
        See the module docstring.
    a, b : float
        ``rel``: ``a = f``; ``uniform``: ``[a, b]``; ``normal``: mean ``a``, std ``b``.
    """

    key: str
    kind: str
    a: float
    b: float = 0.0

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """One value; ``nominal`` is the base config's value."""
        if self.kind == "rel":
            return float(nominal * (1.0 + self.a * (2.0 * rng.random() - 1.0)))
        if self.kind == "uniform":
            return float(self.a + (self.b - self.a) * rng.random())
        return float(self.a + self.b * rng.standard_normal())

    def describe(self) -> str:
        """Text form, as on the command line."""
        if self.kind == "rel":
            return f"{self.key}=rel:{self.a:g}"
        return f"{self.key}={self.kind}:{self.a:g}:{self.b:g}"


def _float(text: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(where, f"{text!r} is not a number") from None
    if not np.isfinite(v):
        raise ConfigError(where, f"{text!r} is not a finite number")
    return v


def parse_dist(text: str, base: dict[str, Any]) -> Distribution:
    """Parse ``KEY=rel:f``, ``KEY=uniform:lo:hi`` or ``KEY=normal:mu:sd``."""
    key, spec = parse_assignment(text, "--dist")
    key = canonical_key(key)  # plant.K.1 and plant.K[1]: one entry, one stream, one column name
    where = f"--dist {key}"
    leaves = _with_entry(config_leaves(base), base, key)
    cur = leaves.get(key)
    kind = spec.split(":")[0]
    per_joint = (kind == "rel" and isinstance(cur, list) and bool(cur)
                 and all(isinstance(v, int | float) and not isinstance(v, bool) for v in cur))
    if key in leaves and not per_joint and (isinstance(cur, bool) or not isinstance(cur, int | float)):
        raise ConfigError(where, f"is not a number (value {cur!r})")
    if key in leaves and isinstance(cur, int):
        raise ConfigError(where, f"is an integer setting (value {cur!r}); draw real-valued keys only, "
                          "or use flexjoint sweep for integer values")
    kind, *args = spec.split(":")
    if kind not in DIST_KINDS:
        raise ConfigError(where, f"kind must be one of {', '.join(DIST_KINDS)} (got {kind!r})")
    want = 1 if kind == "rel" else 2
    if len(args) != want:
        form = {"rel": "rel:f", "uniform": "uniform:lo:hi", "normal": "normal:mu:sd"}[kind]
        raise ConfigError(where, f"must look like {form} (got {spec!r})")
    vals = [_float(a, where) for a in args]
    if kind == "rel" and not 0.0 <= vals[0] < 1.0:
        raise ConfigError(where, f"relative spread must be in [0, 1) (got {vals[0]:g})")
    if kind == "uniform" and not vals[1] > vals[0]:
        raise ConfigError(where, f"empty range: need lo < hi (got {spec!r})")
    if kind == "normal" and vals[1] < 0.0:
        raise ConfigError(where, f"standard deviation must be >= 0 (got {vals[1]:g})")
    if key not in leaves:
        check_key(base, key, vals[0], "--dist")
        if kind == "rel":
            raise ConfigError(where, "rel:f needs a key with a value in the base config")
    return Distribution(key, kind, *vals)


def default_dists(spread: float, keys: Sequence[str] = DEFAULT_KEYS) -> list[Distribution]:
    """``rel:spread`` on each of ``keys`` (none when ``spread == 0``)."""
    if isinstance(spread, bool) or not isinstance(spread, int | float) or not 0.0 <= spread < 1.0:
        raise ConfigError("--spread", f"must be in [0, 1) (got {spread!r})")
    if spread == 0.0:
        return []
    return [Distribution(k, "rel", float(spread)) for k in keys]


def with_default_dists(given: Sequence[Distribution], spread: float,
                       present: dict[str, Any]) -> list[Distribution]:
    """The draws of a Monte Carlo job: the default ``rel:spread`` ones, then ``given``.

    A default draw is left out when its key is not in the scenario (``present``,
    e.g. a robot has no ``plant.M``) or when ``given`` draws that key or one of
    its entries (``plant.K[1]`` replaces the default ``plant.K`` draw).
    """
    keys = {d.key for d in given}
    kept = [d for d in default_dists(spread)
            if d.key in present and not any(k == d.key or k.startswith(d.key + "[") for k in keys)]
    return kept + list(given)


def _with_entry(leaves: dict[str, Any], data: dict, key: str) -> dict[str, Any]:
    """``leaves`` with the value of ``key`` added when it names a list entry (``plant.K[1]``, canonical)."""
    if key not in leaves and "[" in key:
        try:
            leaves[key] = value_at(data, key)
        except (KeyError, ConfigError):
            pass
    return leaves


def _key_stream(seed: int, key: str) -> np.random.Generator:
    return child_rng(seed, zlib.crc32(key.encode()))


def draw_overrides(
    base: Config,
    dists: Sequence[Distribution],
    seed: int,
    x0_spread: Sequence[float] | None = None,
) -> dict[str, Any]:
    """The overrides of one Monte Carlo run with seed ``seed`` (no ``sim.seed`` entry).

    Parameters
    ----------
    base : Config
        Base configuration (nominal values).
    dists : sequence of Distribution
        Drawn values.
    seed : int
        The run's seed.
    x0_spread : sequence of float, optional
        Half-widths of the uniform initial-state offsets (rad, rad/s): 4 (of
        ``q, q', theta, theta'``, for every joint) or one per state.
    """
    data = config_to_dict(base)
    leaves = config_leaves(data)
    out: dict[str, Any] = {}
    for d in dists:
        nominal = _with_entry(leaves, data, d.key).get(d.key, 0.0)
        if isinstance(nominal, list | tuple):  # one value per joint: each drawn from its own stream
            out[d.key] = [d.draw(_key_stream(seed, f"{d.key}[{i}]"), float(v)) for i, v in enumerate(nominal)]
        else:
            out[d.key] = d.draw(_key_stream(seed, d.key), float(nominal))
    if x0_spread is not None and any(s > 0 for s in x0_spread):
        spread = _state_spread(base, x0_spread)
        try:
            nominal = initial_state(base.with_overrides(out))
        except ConfigError:  # the drawn config is invalid: the run will be an error row
            nominal = np.asarray(base.sim.x0, dtype=float)
        u = _key_stream(seed, "sim.x0").random(spread.size)  # one link: the first 4 of the same stream
        out["sim.x0"] = [float(nominal[j] + spread[j] * (2.0 * u[j] - 1.0)) for j in range(spread.size)]
        if base.sim.x0_mode != "given":
            out["sim.x0_mode"] = "given"
    return out


def _state_spread(base: Config, x0_spread: Sequence[float]) -> np.ndarray:
    """Half-width per plant state: 4 values are ``q, q', theta, theta'`` of every joint (state order)."""
    s = np.asarray(x0_spread, dtype=float)
    nx, n = base.plant.n_state, base.n_joints
    if s.size == nx:
        return s
    if s.size == 4:
        return np.repeat(s, n)  # [q_1..q_n, q'_1..q'_n, theta_1.., theta'_1..]
    allowed = "1 or 4" if nx == 4 else f"1, 4 (q, q', theta, theta' of every joint) or {nx} (one per state)"
    raise ConfigError("--x0-spread", f"needs {allowed} values (got {s.size})")


def _columns(base: Config, dists: Sequence[Distribution]) -> list[Column]:
    """One column per drawn key, one per joint for a key with a list of values (``plant.K[0]``, ...)."""
    leaves = config_leaves(config_to_dict(base))
    out = []
    for d in dists:
        nominal = leaves.get(d.key)
        if isinstance(nominal, list | tuple):  # drawn per joint by draw_overrides
            out += [Column(f"{d.key}[{i}]", d.key, i, "float64") for i in range(len(nominal))]
        else:
            out.append(Column(d.key, d.key, None, "float64"))
    return out


def montecarlo_job(
    base: Config,
    source: dict[str, Any],
    n: int,
    seed: int,
    dists: Sequence[Distribution],
    x0_spread: Sequence[float] | None = None,
) -> Job:
    """A Monte Carlo :class:`~.executor.Job` of ``n`` runs (see the module docstring)."""
    if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
        raise ConfigError("--n", f"must be an integer > 0 (got {n!r})")
    check_design_size(n, "--n", "Monte Carlo runs", "use a smaller --n")
    keys = [d.key for d in dists]
    if len(set(keys)) != len(keys):
        raise ConfigError("--dist", f"a key has two distributions ({', '.join(keys)})")
    for k in keys:
        whole = k.split("[")[0]
        if whole != k and whole in keys:
            raise ConfigError("--dist", f"{whole} and its entry {k} are both drawn: draw the whole list "
                                        "or single entries, not both")
    if x0_spread is not None:
        _state_spread(base, x0_spread)  # a wrong length is bad input, not n error rows
    specs = []
    for i in range(n):
        s = run_seed(seed, i)
        specs.append(RunSpec(i, s, {"sim.seed": s, **draw_overrides(base, dists, s, x0_spread)}))
    columns = _columns(base, dists)
    if x0_spread is not None and any(v > 0 for v in x0_spread):
        columns += [Column(f"sim.x0[{j}]", "sim.x0", j, "float64") for j in range(base.plant.n_state)]
    info = {
        "seed": seed,
        "distributions": [d.describe() for d in dists],
        "x0_spread": list(x0_spread) if x0_spread is not None else None,
        "noise_std": list(base.noise.std),
    }
    return Job("montecarlo", config_to_dict(base), source, tuple(specs), tuple(columns), info)
