"""Linear analysis of the sampled closed loop exactly as the graph runs it (poles, modes, margins).

The loop is composed from the matrices of the very objects the offline episode and the nodes
step (no re-derivation):

* the plant's exact ZOH model ``x_{k+1} = Phi x_k + Gamma d`` (:class:`flexlink_sim.plant.Plant`:
  ``discrete.Phi``, ``discrete.Gamma``; the current loop / amplifier electrics are states of it);
* the readings the controller really gets, linearized: the encoder angle and the strain-gauge
  tip deflection of eq. 3.41 (the root curvature read as ``(L^2/3) y''(0)``, not the true tip),
  ``Plant.reading_rows``;
* the control law's exact one-tick map with its filters (:meth:`Controller.linear_model`);
* the amplifier's gain (:attr:`flexlink_sim.amplifier.Amplifier.gain`, 0.5 A/V);
* the one-tick command delay of the graph (DESIGN.md "One tick": the drive answering tick j acts
  over [t_{j+1}, t_{j+2})), or none with ``zero_delay=True`` (the offline option).

State of the closed loop: ``z = [x (plant), c (controller), d_prev (delay line)]``,
``z_{k+1} = A z_k + b theta_d``. It is the linearization of :func:`flexlink_control.episode.
simulate_episode`: the nonlinear parts are left out and named where results are reported --
quantization (encoder counts, ADC), noise, the output clip, the amplifier's current limit and
I^2t fold-back, the voltage compliance, the hard stops, and any Coulomb friction of the plant.

The loop transfer ``L(z)`` is broken at the plant input (the drive), in the negative-feedback
convention of python-control (the closed loop is ``feedback(L, 1)``); gain, phase and disk
margins are those of ``L``. Frequencies of the closed-loop modes come from ``s = ln(z) / dt``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_control.law import Controller, LinearController
from flexlink_control.tip_feedback import ControlError

__all__ = [
    "NONLINEAR_PARTS",
    "ClosedLoop",
    "LoopAnalysis",
    "Mode",
    "analyze_loop",
    "closed_loop",
    "loop_modes",
    "step_response",
]

FloatArray = NDArray[np.float64]

#: What the linearization leaves out (reported beside every verdict).
NONLINEAR_PARTS = (
    "encoder and ADC quantization",
    "strain-gauge noise",
    "controller output clip",
    "amplifier current limit and I^2t fold-back",
    "voltage compliance",
    "hard stops",
    "Coulomb (static) friction, when the preset has it",
)

_DEADBEAT = 1e-8  # |z| below this: a pole at the origin (the delay, the 10 kHz current loop)


@dataclass(frozen=True)
class ClosedLoop:
    """The linear one-tick map of the closed loop and its loop transfer at the plant input.

    Attributes
    ----------
    A : ndarray, shape (nz, nz)
        ``z_{k+1} = A z_k + b theta_d``.
    b : ndarray, shape (nz,)
        Setpoint column [per rad].
    dt_s : float
        Sample period [s].
    state_names : tuple of str
        Plant states, then ``ctrl:<name>``, then the delay line ``d_prev_1`` (the drive of
        the last tick) .. ``d_prev_m`` (the drive the plant applies).
    outputs : dict of str to ndarray (nz,)
        Rows of ``z``: ``hub_angle_rad``, ``tip_deflection_m`` (true y(L)), ``tip_position_m``
        (true), ``measured_tip_deflection_m`` (strain gauge), ``measured_tip_position_m``,
        ``command_v`` (u of the state, without the setpoint term), ``drive`` (applied).
    command_setpoint : float
        ``u = outputs["command_v"] @ z + command_setpoint * theta_d`` [V/rad].
    loop : control.StateSpace
        ``L(z)`` at the plant input (drive in, drive out), negative-feedback convention.
    zero_delay : bool
        The drive acts in the tick that computed it (no one-tick delay).
    delay_ticks : int
        Ticks from a command to the tick its drive acts in (1 in the graph).
    n_plant, n_controller : int
        Sizes of the plant and controller parts of ``z``.
    rest_per_rad : ndarray, shape (nz,)
        The loop at rest, undeflected, at a hub angle of 1 rad, the law's filters as its
        ``reset`` puts them (the rest state is linear in the angle).
    """

    A: FloatArray
    b: FloatArray
    dt_s: float
    state_names: tuple[str, ...]
    outputs: dict[str, FloatArray]
    command_setpoint: float
    loop: control.StateSpace
    zero_delay: bool
    delay_ticks: int
    n_plant: int
    n_controller: int
    rest_per_rad: FloatArray

    def rest_state(self, hub_angle_rad: float = 0.0) -> FloatArray:
        """Loop state at rest, undeflected, at ``hub_angle_rad`` [rad], filters at rest."""
        return float(hub_angle_rad) * self.rest_per_rad


def closed_loop(
    plant: Plant,
    controller: Controller,
    amplifier: Amplifier,
    *,
    zero_delay: bool = False,
    command_delay_ticks: int = 0,
    true_tip: bool = False,
    index: int = 0,
) -> ClosedLoop:
    """Compose the linear closed loop of arm ``index`` from the objects the episode steps.

    Parameters
    ----------
    plant : Plant
        Its ``discrete`` ZOH model at the loop's sample period and ``reading_rows``.
    controller : Controller
        Either law; its :meth:`~Controller.linear_model` of arm ``index``.
    amplifier : Amplifier
        Its :attr:`~Amplifier.gain`; mode must match the plant's drive.
    zero_delay : bool
        Leave out the one-tick command delay.
    command_delay_ticks : int
        Extra whole ticks of command delay, as ``simulate_episode``'s option of that name (a
        slower board or link): the plant applies ``d_{j-1-k}`` (``d_{j-k}`` with
        ``zero_delay``).
    true_tip : bool
        Feed the law the true tip deflection y(L) instead of the strain-gauge reading (a
        what-if no graph runs: the old docs/model.md table analysed this loop).
    index : int
        Batch row of the controller whose gains are analysed.

    Returns
    -------
    ClosedLoop
    """
    if plant.config.drive != amplifier.mode:
        raise ControlError(
            f"plant drive {plant.config.drive!r} does not match amplifier mode {amplifier.mode!r}"
        )
    if abs(controller.dt_s - plant.dt_s) > 1e-12 or abs(amplifier.dt_s - plant.dt_s) > 1e-12:
        raise ControlError(
            f"sample periods differ: plant {plant.dt_s}, controller {controller.dt_s}, "
            f"amplifier {amplifier.dt_s}"
        )
    lin: LinearController = controller.linear_model(index)
    Phi, Gam = plant.discrete.Phi, plant.discrete.Gamma
    R = plant.reading_rows.copy()  # (n, 2): encoder angle, strain-gauge deflection
    if true_tip:
        R[:, 1] = plant.model.tip_deflection_row
    g = amplifier.gain
    n, nc = plant.n_states, lin.n_states
    k = command_delay_ticks
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k <= 1000:
        raise ControlError(f"command_delay_ticks must be an integer in [0, 1000], got {k!r}")
    nd = int(k) + (0 if zero_delay else 1)  # the drive applied at tick j is d_{j-nd}
    nz = n + nc + nd
    ix, ic = slice(0, n), slice(n, n + nc)
    # controller: c' = Ac c + Bc[:, :2] R^T x + Bc[:, 2] r ;  u = Cc c + Dc[:2] R^T x + Dc[2] r
    Bx = lin.B[:, :2] @ R.T  # (nc, n)
    u_row = np.zeros(nz)
    u_row[ix] = lin.D[:2] @ R.T
    u_row[ic] = lin.C
    A = np.zeros((nz, nz))
    b = np.zeros(nz)
    A[ix, ix] = Phi
    A[ic, ix] = Bx
    A[ic, ic] = lin.A
    b[ic] = lin.B[:, 2]
    if nd == 0:
        A[ix, :] += np.outer(Gam, g * u_row)
        b[ix] += Gam * g * lin.D[2]
        drive_row = g * u_row
    else:
        # delay line: slot 0 holds d_{k-1} (this tick's drive, next tick), slot nd-1 the
        # drive the plant applies now, d_{k-nd}
        first, last = n + nc, n + nc + nd - 1
        A[ix, last] = Gam
        A[first, :] = g * u_row
        b[first] = g * lin.D[2]
        for i in range(first + 1, last + 1):
            A[i, i - 1] = 1.0
        drive_row = np.zeros(nz)
        drive_row[last] = 1.0
    # loop transfer at the plant input: d_in -> plant -> readings -> law -> amplifier (-> delay)
    A_o = A.copy()
    B_o = np.zeros((nz, 1))
    if nd == 0:
        A_o[ix, :] -= np.outer(Gam, g * u_row)
        C_o = g * u_row
    else:
        A_o[ix, n + nc + nd - 1] = 0.0
        C_o = drive_row
    B_o[ix, 0] = Gam
    loop = control.ss(A_o, B_o, -C_o.reshape(1, -1), np.zeros((1, 1)), plant.dt_s)

    def pad(row: FloatArray) -> FloatArray:
        out = np.zeros(nz)
        out[ix] = row
        return out

    m = plant.model
    outputs = {
        "hub_angle_rad": pad(m.hub_angle_row),
        "tip_deflection_m": pad(m.tip_deflection_row),
        "tip_position_m": pad(m.tip_position_row),
        "measured_tip_deflection_m": pad(R[:, 1]),
        "measured_tip_position_m": pad(plant.length_m * R[:, 0] + R[:, 1]),
        "command_v": u_row,
        "drive": drive_row,
    }
    names = (
        *plant.state_names,
        *(f"ctrl:{s}" for s in lin.state_names),
        *(f"d_prev_{i + 1}" for i in range(nd)),
    )
    # rest state per rad: plant at rest at 1 rad, the law's filters as reset() puts them
    rest = np.zeros(nz)
    rest[ix] = m.rest_state(1.0)
    saved = [controller.state(i) for i in range(controller.batch)]
    controller.reset(1.0, 0.0)
    rest[ic] = controller.state(index)
    for i, c in enumerate(saved):
        controller.set_state(c, i)
    return ClosedLoop(
        A=A,
        b=b,
        dt_s=plant.dt_s,
        state_names=names,
        outputs=outputs,
        command_setpoint=float(lin.D[2]),
        loop=loop,
        zero_delay=zero_delay,
        delay_ticks=nd,
        n_plant=n,
        n_controller=nc,
        rest_per_rad=rest,
    )


@dataclass(frozen=True)
class Mode:
    """One closed-loop mode (a real pole or a conjugate pair, listed once).

    Attributes
    ----------
    freq_hz : float
        Natural frequency ``|s| / 2 pi`` with ``s = ln(z) / dt`` [Hz].
    zeta : float
        Damping ratio ``-Re(s) / |s|`` (negative: growing).
    magnitude : float
        ``|z|`` (> 1: unstable).
    z : complex
        The discrete eigenvalue (upper half plane of the pair).
    """

    freq_hz: float
    zeta: float
    magnitude: float
    z: complex

    def as_dict(self) -> dict[str, float]:
        """JSON-ready fields."""
        return {
            "freq_hz": self.freq_hz,
            "zeta": self.zeta,
            "magnitude": self.magnitude,
            "real": self.z.real,
            "imag": self.z.imag,
        }


def loop_modes(eigenvalues: NDArray[np.complex128], dt_s: float) -> list[Mode]:
    """Modes of discrete eigenvalues, one per conjugate pair, sorted by frequency.

    Poles at the origin (``|z| < 1e-8``: the delay, the 10 kHz current loop at 1 kHz) have no
    finite ``s`` and are left out.
    """
    out = []
    for lam in np.asarray(eigenvalues, dtype=complex):
        if abs(lam) < _DEADBEAT or lam.imag < -1e-12 * max(1.0, abs(lam)):
            continue
        s = complex(np.log(lam)) / dt_s
        wn = abs(s)
        zeta = -s.real / wn if wn > 0 else 1.0
        out.append(Mode(wn / (2 * math.pi), zeta, float(abs(lam)), complex(lam)))
    return sorted(out, key=lambda m: (m.freq_hz, m.zeta))


def _finite_or_none(value: float) -> float | None:
    v = float(value)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class LoopAnalysis:
    """Verdict and margins of a :class:`ClosedLoop`.

    Attributes
    ----------
    eigenvalues : ndarray of complex
        Of ``ClosedLoop.A``.
    spectral_radius : float
        ``max |z|``.
    stable : bool
        ``spectral_radius < 1``.
    modes : list of Mode
        :func:`loop_modes`.
    least_damped, slowest : Mode
        Smallest damping ratio among the oscillatory modes (or all, when none oscillates);
        largest ``|z|`` (slowest decay, or fastest growth).
    gain_margin_db, phase_margin_deg : float or None
        Of ``L`` at the plant input (python-control ``stability_margins``); None when there is
        no crossover.
    gain_crossover_hz, phase_crossover_hz : float or None
        Frequencies of the phase margin (|L| = 1) and of the gain margin (phase -180 deg).
    disk_margin : float or None
        Smallest symmetric (skew 0) disk margin alpha of ``L`` over frequency
        (python-control ``disk_margins``).
    disk_gain_margin_db, disk_phase_margin_deg : float or None
        The gain and phase variations that disk guarantees.
    """

    eigenvalues: NDArray[np.complex128]
    spectral_radius: float
    stable: bool
    modes: list[Mode]
    least_damped: Mode
    slowest: Mode
    gain_margin_db: float | None
    phase_margin_deg: float | None
    gain_crossover_hz: float | None
    phase_crossover_hz: float | None
    disk_margin: float | None
    disk_gain_margin_db: float | None
    disk_phase_margin_deg: float | None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (None for a margin that does not exist)."""
        return {
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "modes": [m.as_dict() for m in self.modes],
            "least_damped": self.least_damped.as_dict(),
            "slowest": self.slowest.as_dict(),
            "gain_margin_db": self.gain_margin_db,
            "phase_margin_deg": self.phase_margin_deg,
            "gain_crossover_hz": self.gain_crossover_hz,
            "phase_crossover_hz": self.phase_crossover_hz,
            "disk_margin": self.disk_margin,
            "disk_gain_margin_db": self.disk_gain_margin_db,
            "disk_phase_margin_deg": self.disk_phase_margin_deg,
            "notes": list(self.notes),
        }


def frequency_grid(dt_s: float, n: int = 2000) -> FloatArray:
    """Log-spaced angular frequencies from 0.01 Hz to just below Nyquist [rad/s]."""
    nyq = math.pi / dt_s
    return np.logspace(math.log10(2 * math.pi * 0.01), math.log10(0.999 * nyq), n)


def analyze_loop(loop: ClosedLoop) -> LoopAnalysis:
    """Eigenvalues, modes, stability and the margins of ``L`` at the plant input."""
    eig = np.asarray(np.linalg.eigvals(loop.A), dtype=np.complex128)
    rho = float(np.max(np.abs(eig)))
    modes = loop_modes(eig, loop.dt_s)
    osc = [m for m in modes if m.z.imag > 0] or modes
    least = min(osc, key=lambda m: m.zeta)
    slowest = max(modes, key=lambda m: m.magnitude)
    notes = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _sm, wpc, wgc, _wms = control.stability_margins(loop.loop)
        omega = frequency_grid(loop.dt_s)
        dm, dgm, dpm = control.disk_margins(loop.loop, omega, skew=0.0, returnall=False)
    gm_db = 20 * math.log10(gm) if gm is not None and math.isfinite(gm) and gm > 0 else math.inf
    if not rho < 1.0:
        notes.append("the closed loop is unstable: the margins describe L, not a working loop")
    return LoopAnalysis(
        eigenvalues=eig,
        spectral_radius=rho,
        stable=bool(rho < 1.0),
        modes=modes,
        least_damped=least,
        slowest=slowest,
        gain_margin_db=_finite_or_none(gm_db),
        phase_margin_deg=_finite_or_none(pm),
        gain_crossover_hz=_finite_or_none(wgc / (2 * math.pi)),
        phase_crossover_hz=_finite_or_none(wpc / (2 * math.pi)),
        disk_margin=_finite_or_none(float(np.asarray(dm))),
        disk_gain_margin_db=_finite_or_none(float(np.asarray(dgm))),  # python-control: in dB
        disk_phase_margin_deg=_finite_or_none(float(np.asarray(dpm))),
        notes=notes,
    )


def step_response(
    loop: ClosedLoop, setpoint_rad: float, duration_s: float, initial_hub_angle_rad: float = 0.0
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Iterate the linear loop from rest for ``round(duration / dt)`` ticks (tick j at j dt).

    Returns
    -------
    time_s : ndarray, shape (T,)
    outputs : dict of str to ndarray (T,)
        Every row of :attr:`ClosedLoop.outputs` at each tick (``command_v`` with its setpoint
        term).
    """
    T = round(duration_s / loop.dt_s)
    z = loop.rest_state(initial_hub_angle_rad)
    Z = np.zeros((T, z.size))
    for j in range(T):
        Z[j] = z
        z = loop.A @ z + loop.b * setpoint_rad
    out = {k: Z @ row for k, row in loop.outputs.items()}
    out["command_v"] = out["command_v"] + loop.command_setpoint * setpoint_rad
    return np.arange(T, dtype=np.float64) * loop.dt_s, out
