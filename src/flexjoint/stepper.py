"""The step API: run a controller and its trigger one sample at a time.

For use outside the simulator (a real actuator, another physics engine, a
hardware-in-the-loop rig)::

    rt = ControllerRuntime.from_config(cfg)
    rt.reset(x0)
    for k in range(n):
        out = rt.step(x_measured)      # at t = k T_s
        if out.update:
            send_to_actuator(out.u_c)

The measurement must be a finite float vector of the plant's state size
(``cfg.plant.state_names()``: 4 entries ``[q, q_dot, q_m, q_m_dot]`` for the
single link), each entry within ``sim.divergence_bound``. Anything else (a
scalar, shape ``(1, 4)``, a string, ``None``, a NaN or inf entry, an absurd
value) is refused with a :class:`~flexjoint.errors.MeasurementError` naming
what is wrong, before any state is touched. Should the compiled step still
produce a non-finite command or state, the runtime rolls its state back to the
copy it had before the step and refuses the measurement the same way. So after
a refused measurement the next good one gives exactly what a runtime that never
saw the bad one gives.

Fault policy (``ControllerRuntime(cfg, on_fault=...)``):

``"raise"`` (default)
    A refused measurement raises; nothing changes, not even the clock: the
    caller decides (retry the sample, stop the actuator).
``"hold"``
    For a real loop that must not stop: a refused measurement returns a
    :class:`StepOutput` with ``update=False``, ``u_c`` the last good command
    held (also in ``u_hat``), ``cause="none"`` and ``fault`` saying what was
    wrong. The controller and trigger states stay as before the sample; the
    clock advances to the next sample. (If the very first sample is refused,
    there is no "initial" update: the trigger decides when the first command is
    sent, and the actuator holds 0 N m until then.) ``n_faults`` counts them.

A failed :meth:`ControllerRuntime.reset` (bad ``x0``, or non-finite initial
controller states) always raises and leaves the runtime not ready.

The caller saturates ``u_c`` (the actuator's limit, ``cfg.saturation``) and
calls :meth:`ControllerRuntime.step` once per ``cfg.sim.sample_period``.

Each call evaluates the control law, asks the trigger, holds the command,
and advances the controller's continuous states over the next sample with
the measurement held (one RK4 step of length ``T_s``). This is the same
compiled function the simulator calls at every sample
(:func:`flexjoint.sim.engine.controller_sample`), with the same sample clock
``t_k = k m h`` and period ``T_s = m h`` (:attr:`flexjoint.config.SimOptions.T_s`);
the simulator in ``sim.controller_integration = "sampled"`` mode reproduces a
loop driven through this API bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .config import Config
from .controllers.base import MAX_DIAG
from .errors import ConfigError, MeasurementError, check_choice
from .reference import N_DERIV
from .sim.bound import STEP_BAD_INPUT, STEP_OK, bind, step_entry
from .sim.engine import (
    Workspace,
    controller_derivative,
    controller_init,
    controller_output,
    new_workspace,
)
from .sim.simulate import controller_records
from .triggers.base import CAUSES

__all__ = ["ControllerRuntime", "StepOutput", "FAULT_POLICIES"]

#: What a runtime does with a measurement it refuses (see the module docstring).
FAULT_POLICIES = ("raise", "hold")

_F64 = np.dtype(np.float64)
_ND = np.ndarray
_new_tuple = tuple.__new__


class StepOutput(NamedTuple):
    """What one controller sample produced (an immutable named tuple: cheap to build every sample).

    Attributes
    ----------
    t : float
        Sample time, s.
    u_hat : float
        Control law output, N m.
    u_c : float
        Command held at the actuator after this sample, N m.
    update : bool
        Whether the actuator must be updated (send ``u_c``).
    cause : str
        Why (``"initial"``, ``"periodic"``, ``"internal"``, ``"external"``,
        ``"both"``) or ``"none"``.
    fault : str or None
        ``None`` for a good sample; under ``on_fault="hold"``, why the
        measurement was refused (the command was held, ``update`` is False).

    With ``n > 1`` actuators ``u_hat`` and ``u_c`` are arrays of ``n``,
    ``cause`` a tuple of ``n`` names and ``update`` whether any actuator was updated.
    """

    t: float
    u_hat: float | np.ndarray
    u_c: float | np.ndarray
    update: bool
    cause: str | tuple[str, ...]
    fault: str | None = None


class ControllerRuntime:
    """A controller, its trigger and its held command, stepped one sample at a time.

    Parameters
    ----------
    cfg : Config
        Scenario providing the controller, trigger, reference, saturation,
        the plant (for model-based controllers and the measurement size),
        ``sim.sample_period`` and ``sim.divergence_bound`` (the largest
        measurement entry accepted).
    on_fault : {"raise", "hold"}
        What a refused measurement does (module docstring). Default ``"raise"``.
    """

    def __init__(self, cfg: Config, on_fault: str = "raise") -> None:
        if not isinstance(cfg, Config):
            raise ConfigError("config", f"needs a Config (got {type(cfg).__name__})")
        check_choice("on_fault", on_fault, FAULT_POLICIES)
        self.on_fault = on_fault
        self._hold_on_fault = on_fault == "hold"
        #: Why the last sample was refused under ``on_fault="hold"`` (None if it was not).
        self.last_fault: str | None = None
        #: Samples refused under ``on_fault="hold"`` since the last reset.
        self.n_faults = 0
        self._names = tuple(cfg.plant.state_names())
        self._nx = len(self._names)
        self._shape = (self._nx,)
        self._bound = float(cfg.sim.divergence_bound)
        self.cfg = cfg
        c = cfg.controller
        self._ctrl, self._trig, self._sat, self._ref = controller_records(cfg)  # the engine's records
        #: Sample period ``T_s = m h``, s (the engine's).
        self.sample_period = cfg.sim.T_s
        self._m = cfg.sim.steps_per_sample
        self._h = cfg.sim.h
        nc = c.n_states
        self._nc = nc
        # The state a step changes lives in one buffer (views below), so that the
        # step guard can check, keep or undo it with one copy (flexjoint.sim.bound.bound_step).
        nu = cfg.n_joints
        self._nu = nu
        nmem = max(c.n_mem, 1)
        nd = max(MAX_DIAG, len(c.diag_names))
        sizes = (nc, nmem, max(cfg.trigger.state_size, 1), nu)
        self._ncheck = sum(sizes)
        self._offs = tuple(int(v) for v in np.cumsum((0, *sizes, nd)))
        self._st = np.zeros(self._offs[-1])
        self._bak = np.zeros_like(self._st)
        self._yd = np.zeros((nu, N_DERIV))
        self._dxc = np.zeros(nc)
        self._wdiag = np.zeros(nd)
        self._w = np.zeros((5, nc))
        self._uhat = np.zeros(nu)
        self._wu = np.zeros(nu)
        self._cause = np.zeros(nu, dtype=np.int64)
        self._yds = np.zeros((nu, N_DERIV))
        if nu > 1:
            self.step_raw = self._step_raw_vec  # arrays of the n actuators (step_raw's docstring)
        self._xm = np.zeros(self._nx)
        self._bind_views()
        self.k = 0
        self._ready = False

    def _bind_views(self) -> None:
        """Make ``_xc, _mem, _ts, _hold, _diag`` views into the state buffer ``_st``."""
        o = self._offs
        self._xc, self._mem, self._ts, self._hold, self._diag = (
            self._st[a:b] for a, b in zip(o[:-1], o[1:], strict=True)
        )
        w = self._w
        self._ws = Workspace(self._yd, self._dxc, self._diag, w[0], w[1], w[2], w[3], w[4], self._wdiag,
                             self._uhat, self._wu, self._cause, self._yds)
        # the records and buffers, held once by compiled code (flexjoint.sim.bound)
        self._bound_sample = bind(self._ctrl, self._trig, self._ref, self._sat, self.sample_period,
                                  self._m, self._h, self._bound, self._xm, self._xc, self._mem,
                                  self._ts, self._hold, self._ws, self._st, self._bak, self._ncheck)
        # bound_step's compiled function for this record type, called without numba's dispatch
        # (which types the StructRef in Python on every call); step_raw checks the measurement first
        self._step = step_entry(self._bound_sample)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for name in ("_xc", "_mem", "_ts", "_hold", "_diag", "_ws", "_bound_sample", "_step"):
            del state[name]  # views and what holds them: rebuilt from _st
        state.pop("step_raw", None)  # the bound method of several actuators: bound again
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a copy or an unpickled runtime, its views into its own buffer."""
        self.__dict__.update(state)
        self._bind_views()

    @classmethod
    def from_config(cls, cfg: Config) -> ControllerRuntime:
        """Same as ``ControllerRuntime(cfg)``."""
        return cls(cfg)

    # ---- state --------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the next sample, s."""
        return self.k * self._m * self._h

    @property
    def state(self) -> dict[str, float]:
        """Controller states by name (a copy)."""
        return dict(zip(self.cfg.controller.state_names, self._xc.tolist(), strict=True))

    @property
    def diagnostics(self) -> dict[str, float]:
        """Intermediate signals of the last sample by name."""
        names = self.cfg.controller.diag_names
        return dict(zip(names, self._diag[: len(names)].tolist(), strict=True))

    @property
    def u_c(self) -> float:
        """Command currently held at the actuator, N m."""
        return float(self._hold[0])

    @property
    def xc(self) -> np.ndarray:
        """Controller states as an array (a read-only view)."""
        v = self._xc.view()
        v.flags.writeable = False
        return v

    @property
    def yd(self) -> np.ndarray:
        """Reference ``y_d`` and its derivatives 1..4 at the last sample (a copy)."""
        return self._yd[0].copy() if self._nu == 1 else self._yd.copy()

    @property
    def diag_array(self) -> np.ndarray:
        """Diagnostics of the last sample as an array, in ``diag_names`` order (a copy)."""
        return self._diag[: len(self.cfg.controller.diag_names)].copy()

    def set_states(self, xc: np.ndarray) -> None:
        """Overwrite the controller states (for a caller integrating them with the plant)."""
        self._xc[:] = xc
        self._bak[:] = self._st

    def derivative(self, t: float, x_meas: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """``xc'`` at time ``t`` for measurement ``x_meas`` and states ``xc``.

        No controller state or held value changes; the law may refresh its evaluation cache in
        the runtime's memory (ETABTC's RBF norms, keyed by the measurement), which does not change
        any later result.
        """
        ws = new_workspace(xc.shape[0], self._diag.shape[0], self._nu)
        controller_derivative(self._ctrl, self._ref, t, np.ascontiguousarray(x_meas, dtype=float),
                              np.ascontiguousarray(xc, dtype=float), self._mem, ws)
        return ws.dxc

    def output(self, x_meas: np.ndarray) -> float | np.ndarray:
        """The control law's output for ``x_meas`` at the current time, changing nothing.

        What the simulator records on its last row (no trigger, no hold, no
        advance); :attr:`yd` and :attr:`diag_array` then hold that evaluation.
        """
        xm = np.ascontiguousarray(x_meas, dtype=float)
        u0 = controller_output(self._ctrl, self._ref, self.t, xm, self._xc, self._mem.copy(), self._ws)
        return self._uhat.copy() if self._nu > 1 else u0

    @property
    def n_actuators(self) -> int:
        """Actuators (= joints) of the plant: the length of ``u_hat``, ``u_c`` for ``n > 1``."""
        return self._nu

    @property
    def u_c_all(self) -> np.ndarray:
        """Commands currently held at every actuator, N m (a copy, shape ``(n,)``)."""
        return self._hold.copy()

    # ---- public API: validation, then the internals -------------------------
    def reset(self, x0: np.ndarray) -> None:
        """Start again at ``t = 0`` from measured state ``x0`` (controller init, e.g. (15)).

        Raises
        ------
        MeasurementError
            ``x0`` is not a finite vector of the plant's state size within
            ``sim.divergence_bound``, or the initial controller states it gives
            are not finite. A failed reset leaves the runtime not ready
            (``step`` refuses) until a reset succeeds.
        """
        self._ready = False
        x = self._check_measurement("x0", x0)
        self._reset(x)
        if not bool(np.isfinite(self._st[: self._ncheck]).all()):
            raise MeasurementError(
                "x0", f"the controller's initial states are not finite from x0 = {x.tolist()}", "output"
            )
        self._bak[:] = self._st
        self.last_fault = None
        self.n_faults = 0
        self._ready = True

    def step(self, x_meas: np.ndarray) -> StepOutput:
        """Process the measurement taken at ``t = k T_s`` and advance to the next sample.

        Raises
        ------
        MeasurementError
            Under ``on_fault="raise"``, for a refused measurement (module
            docstring); the runtime is left exactly as before the call.
        """
        t = self.t  # before the sample advances k
        u_hat, u_c, cause = self.step_raw(x_meas)
        if self._nu > 1:
            return StepOutput(t, u_hat, u_c, bool(np.any(cause != 0)), tuple(CAUSES[c] for c in cause),
                              self.last_fault)
        # the tuple built directly: StepOutput(...) goes through the named tuple's Python __new__
        # (about 0.35 us of a 5 us sample); u_c is already a float (bound_step, _held)
        return _new_tuple(StepOutput, (t, u_hat, u_c, cause != 0, CAUSES[cause], self.last_fault))

    def step_raw(self, x_meas: np.ndarray, *, advance: bool = True) -> tuple[float, float, int]:
        """Like :meth:`step` without building an object: ``(u_hat, u_c, cause code)``.

        The sample time is the engine's clock ``t = k m h`` (not ``k T_s``), so a loop
        driven through this API reproduces the simulator bit for bit. Under
        ``on_fault="hold"`` a refused sample returns ``(u_c, u_c, 0)`` and sets
        :attr:`last_fault`. With several actuators the three are arrays of ``n``
        (copies: ``u_hat``, the held commands, the causes). With ``advance=False``
        the controller states are left where they are (a caller that integrates them with the plant sets them
        with :meth:`set_states`).
        """
        if not self._ready:
            raise ConfigError("x0", "call reset(x0) before the first step (it initialises the filters)")
        x = x_meas
        # one compiled call checks the measurement's values, takes the sample and guards the state
        # (flexjoint.sim.bound). It is called without numba's type checks (flexjoint.sim.bound.step_entry),
        # so only what is exactly its type gets there: an ndarray of native float64 of the state's shape
        # (any strides); anything else goes through _check_measurement (a checked copy)
        if type(x) is _ND and x.dtype is _F64 and x.shape == self._shape:
            status, _, u_hat, u_c, cause = self._step(self._bound_sample, x, self.k, advance)
        else:
            status = STEP_BAD_INPUT
        if status == STEP_BAD_INPUT:
            try:
                x = self._check_measurement("x_meas", x)  # raises, saying what is wrong
            except MeasurementError as err:
                if self._hold_on_fault:
                    return self._held(err)
                raise
            status, _, u_hat, u_c, cause = self._step(self._bound_sample, x, self.k, advance)
        if status == STEP_OK:
            self.k += 1
            self.last_fault = None
            return u_hat, u_c, cause
        err = MeasurementError(  # STEP_BAD_OUTPUT: the compiled guard rolled the state back
            "x_meas",
            f"the controller produced a non-finite command or state from {np.asarray(x).tolist()} at "
            f"t = {self.t:.6g} s; its state was rolled back to before this sample",
            "output",
        )
        if self._hold_on_fault:
            return self._held(err)
        raise err

    def _step_raw_vec(self, x_meas: np.ndarray, *, advance: bool = True) -> tuple:
        """:meth:`step_raw` for several actuators: ``(u_hat, u_c, cause)`` arrays of ``n`` (copies)."""
        ControllerRuntime.step_raw(self, x_meas, advance=advance)
        if self.last_fault is not None:  # a held sample: nothing sent
            return self._hold.copy(), self._hold.copy(), np.zeros(self._nu, dtype=np.int64)
        return self._uhat.copy(), self._hold.copy(), self._cause.copy()

    def _held(self, err: MeasurementError) -> tuple[float, float, int]:
        """``on_fault="hold"``: skip this sample keeping the last good command."""
        self.last_fault = str(err)
        self.n_faults += 1
        self.k += 1
        u_c = float(self._hold[0])
        return u_c, u_c, 0

    def _check_measurement(self, field: str, x: object) -> np.ndarray:
        """``x`` as a checked float64 copy, or a :class:`MeasurementError` saying exactly what is wrong."""
        n, names = self._nx, self._names
        want = f"a vector of {n} real numbers [{', '.join(names)}]"
        if x is None or isinstance(x, str | bytes | dict | set):
            raise MeasurementError(field, f"needs {want} (got {type(x).__name__} {x!r:.60})", "type")
        try:
            a = np.asarray(x)
        except (ValueError, TypeError) as err:
            raise MeasurementError(field, f"needs {want} (got {x!r:.60}: {err})", "type") from None
        if a.shape != self._shape:
            got = "a scalar" if a.ndim == 0 else f"shape {a.shape}"
            raise MeasurementError(field, f"needs shape ({n},), {want} (got {got})", "shape")
        if a.dtype.kind not in "fiu":
            raise MeasurementError(field, f"needs real numbers (got dtype {a.dtype})", "dtype")
        a = np.array(a, dtype=np.float64)  # a copy: ints, float32, strided or foreign byte order
        bad = [i for i, v in enumerate(a.tolist()) if not math.isfinite(v)]
        if bad:
            which = ", ".join(f"entry {i} ({names[i]}) is {a[i]}" for i in bad)
            raise MeasurementError(field, f"needs finite numbers: {which}", "nonfinite")
        big = [i for i, v in enumerate(a.tolist()) if abs(v) > self._bound]
        if big:
            which = ", ".join(f"entry {i} ({names[i]}) = {a[i]:.6g}" for i in big)
            raise MeasurementError(
                field, f"{which}: beyond sim.divergence_bound = {self._bound:g} (not a plausible state)",
                "bound",
            )
        return a

    # ---- internals ----------------------------------------------------------
    def _reset(self, x: np.ndarray) -> None:
        """Zero the state and initialise the controller from the validated ``x``."""
        self.k = 0
        controller_init(self._ctrl, self._ref, x, self._xc, self._mem, self._ts, self._hold, self._ws)
