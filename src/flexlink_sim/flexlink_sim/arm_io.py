"""The arm behind the plant topics, as a node's tick loop drives it: the ``ArmIO`` contract.

The ros2_control shape (docs/architecture.md, section 3): the hardware implements read and
write, the manager owns the loop. An ``ArmNode`` (the services, the realtime and lockstep tick
loops, resends, drive latching, statistics, lifecycle, diagnostics) drives any :class:`ArmIO`:

- :class:`SimArmIO` (here): the flexlink_sim :class:`~flexlink_sim.plant.Plant`, the model;
- ``flexlink_hardware.board_arm_io.BoardArmIO``: the arm through a data-acquisition board.

One tick j of the loop (DESIGN.md "One tick"): ``sample(j)`` reads the sensors of the state
x_j and the node publishes them; ``apply(d_{j-1})`` lets the arm run one period to x_{j+1}
under the drive that answered tick j-1 (the loop's one-tick computation delay: d_j, computed
from the readings of tick j, comes back during period j and acts in period j+1). Pure Python
(no rclpy): the node turns an :class:`ArmSample` into messages.

Every value per joint is a tuple of length ``n_joints`` (1 today: the hub of one link; the
libraries' batch axis B is another thing, B = 1 here), so an arm with two joints keeps the
contract.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams
from flexlink_sim.plant import GroundTruth, Plant

__all__ = ["ArmError", "ArmIO", "ArmSample", "SimArmIO", "StopFlag"]

#: Polled by an IO during a long blocking call (a homing or reset move): True ends it (Ctrl-C).
StopFlag = Callable[[], bool]


class ArmError(RuntimeError):
    """The arm must stop: a limit switch on the real arm, a board failure, a garbage reading.

    Raised by an IO. The node zeroes the output and disables (:meth:`ArmIO.safe_stop`), ends a
    running episode with ``success=false`` and this message, and reports ERROR.
    """


@dataclass(frozen=True, slots=True)
class ArmSample:
    """The sensors of one tick, per joint (tuples of length ``n_joints``), SI units.

    Attributes
    ----------
    counts : tuple of int
        Encoder counts (the encoder is on the motor shaft, thesis 3.3.2).
    angle_rad : tuple of float
        Encoder angle, counts x rad per count [rad].
    bridge_voltage_v : tuple of float
        Strain-gauge bridge voltage as the ADC sampled it [V].
    tip_deflection_m : tuple of float
        Tip deflection y(L) calibrated from the bridge, eq. 3.41 [m].
    limit_low, limit_high : tuple of bool
        The hub at a limit switch.
    state : object
        The IO's own record of the tick (the plant's state x_j for :class:`SimArmIO`), for
        :meth:`ArmIO.joint_rates` and :meth:`ArmIO.truth` of a resent tick; not interpreted by
        the node.
    """

    counts: tuple[int, ...]
    angle_rad: tuple[float, ...]
    bridge_voltage_v: tuple[float, ...]
    tip_deflection_m: tuple[float, ...]
    limit_low: tuple[bool, ...]
    limit_high: tuple[bool, ...]
    state: object = None


@runtime_checkable
class ArmIO(Protocol):
    """What an arm implements for the node's tick loop (read/write, lifecycle, diagnostics).

    Attributes
    ----------
    n_joints : int
        Joints of the arm (1 today).
    drive_kind : {"current", "voltage"}
        What a drive value is: an armature current reference [A] or an armature voltage [V];
        the node applies zero for a ``MotorDrive`` of the other mode (``rejected_drives``).
    lockstep_ok : bool
        The arm can wait for the controller (a model, an emulated board); a real arm cannot.
    counts_per_rev : int
        Encoder counts per hub revolution (``EncoderReading.counts_per_rev``).
    has_truth : bool
        :meth:`truth` returns the simulated state (the node offers ``ground_truth``).
    """

    n_joints: int
    drive_kind: Literal["current", "voltage"]
    lockstep_ok: bool
    counts_per_rev: int
    has_truth: bool

    def configure(self, stop: StopFlag) -> None:
        """Connect, calibrate (amplifier disabled, arm still). :class:`ArmError` on failure."""
        ...

    def activate(self, stop: StopFlag) -> None:
        """Enable the amplifier and home the encoder. :class:`ArmError` on failure."""
        ...

    def deactivate(self) -> None:
        """Zero the output and disable the amplifier."""
        ...

    def cleanup(self) -> None:
        """Zero, disable, release the hardware (never raises)."""
        ...

    def reset(self, theta0_rad: Sequence[float], stop: StopFlag) -> tuple[float, ...]:
        """Bring every joint to rest at ``theta0_rad`` [rad]; return the hub angles reached."""
        ...

    def sample(self, tick: int) -> ArmSample:
        """Read the sensors of the current state (tick ``tick``)."""
        ...

    def apply(self, drive: Sequence[float]) -> None:
        """Apply ``drive`` (one value per joint, :attr:`drive_kind`) for one control period."""
        ...

    def joint_rates(self, sample: ArmSample) -> tuple[float, ...]:
        """Return the hub rates [rad/s] at a sample this IO returned (``joint_states``)."""
        ...

    def truth(self, sample: ArmSample) -> GroundTruth | None:
        """Return the simulated truth at a sample this IO returned; None for a real arm."""
        ...

    def idle(self) -> None:
        """Zero the output between episodes, amplifier still enabled (a DAC holds its value)."""
        ...

    def safe_stop(self) -> list[str]:
        """Zero the output and disable; return the errors met as text (never raises)."""
        ...

    def diagnostics(self) -> dict[str, str | float | int | bool]:
        """Key-value pairs of the IO's state for ``/diagnostics``."""
        ...


class SimArmIO:
    """The model as the arm: a :class:`~flexlink_sim.plant.Plant` (B = 1) and its state.

    :meth:`sample` is :meth:`Plant.sense_one` with the limit switches, :meth:`apply` is
    :meth:`Plant.step` (the exact zero-order-hold discretization), :meth:`reset` builds a fresh
    plant with the same noise seed, so every episode draws the same strain-gauge noise as an
    offline :func:`flexlink_control.episode.simulate_episode` run with that seed. A limit
    switch is no fault here: the model holds the hub at the hard stop and reports it.

    Parameters
    ----------
    params : PlantParams
        The physical preset.
    config : ModelConfig
        Beam model (AMM/FEM), its size and the drive (current or voltage).
    dt_s : float
        Control period [s].
    noise_seed : int or None
        Seed of the strain-gauge noise; None: noise-free sensors.
    theta0_rad : float
        Hub angle of the state before the first reset [rad].
    """

    n_joints = 1
    lockstep_ok = True
    has_truth = True

    def __init__(
        self,
        params: PlantParams,
        config: ModelConfig,
        dt_s: float,
        noise_seed: int | None = None,
        theta0_rad: float = 0.0,
    ) -> None:
        self.params = params
        self.config = config
        self.dt_s = float(dt_s)
        self.noise_seed = noise_seed
        self.drive_kind: Literal["current", "voltage"] = (
            "current" if config.drive == "current" else "voltage"
        )
        self.counts_per_rev = int(params.encoder.counts_per_rev)
        self.plant = Plant(params, config, self.dt_s, batch=1, noise_seed=noise_seed)
        self.x = self.plant.initial_state(theta0_rad)
        self._drive = np.zeros(1)

    # ------------------------------------------------------------------ lifecycle: nothing to do
    def configure(self, stop: StopFlag) -> None:
        """Nothing to connect."""

    def activate(self, stop: StopFlag) -> None:
        """Nothing to enable or home: the model's encoder zero is the hub's zero."""

    def deactivate(self) -> None:
        """Nothing to disable."""

    def cleanup(self) -> None:
        """Nothing to release."""

    def idle(self) -> None:
        """Nothing to zero: the drive is applied only by :meth:`apply`."""

    def safe_stop(self) -> list[str]:
        """Nothing to zero: the drive is applied only by :meth:`apply`."""
        return []

    # ------------------------------------------------------------------ the tick
    def reset(self, theta0_rad: Sequence[float], stop: StopFlag | None = None) -> tuple[float, ...]:
        """At rest at ``theta0_rad`` (exact state, link undeflected) with fresh noise."""
        (theta0,) = theta0_rad
        self.plant = Plant(self.params, self.config, self.dt_s, batch=1, noise_seed=self.noise_seed)
        self.x = self.plant.initial_state(float(theta0))
        return (float(theta0),)

    def sample(self, tick: int) -> ArmSample:
        """Sense x_j (:meth:`Plant.sense_one`: quantized encoder, noisy sampled bridge)."""
        x = self.x  # Plant.step returns a new array: x_j stays as it is for a resend
        counts, angle, bridge, defl, theta = self.plant.sense_one(x)
        return ArmSample(
            counts=(counts,),
            angle_rad=(angle,),
            bridge_voltage_v=(bridge,),
            tip_deflection_m=(defl,),
            limit_low=(bool(self.plant.at_low_limit(theta)),),
            limit_high=(bool(self.plant.at_high_limit(theta)),),
            state=x,
        )

    def apply(self, drive: Sequence[float]) -> None:
        """x_{j+1} = Plant.step(x_j, d_j): one period under the drive [A or V]."""
        (self._drive[0],) = drive
        self.x = self.plant.step(self.x, self._drive)

    def joint_rates(self, sample: ArmSample) -> tuple[float, ...]:
        """theta_dot of the sample's state [rad/s] (exact, not a finite difference)."""
        return (float(self.plant.truth_outputs(self._state_of(sample))[0, 1]),)

    def truth(self, sample: ArmSample) -> GroundTruth:
        """:meth:`Plant.truth` of the sample's state."""
        return self.plant.truth(self._state_of(sample))

    def diagnostics(self) -> dict[str, str | float | int | bool]:
        """Return the model behind the readings."""
        c = self.config
        return {
            "sim.model": c.model,
            "sim.n_modes": c.n_modes,
            "sim.n_elements": c.n_elements,
            "sim.drive": c.drive,
            "sim.noise_seed": -1 if self.noise_seed is None else self.noise_seed,
        }

    @staticmethod
    def _state_of(sample: ArmSample) -> np.ndarray:
        if not isinstance(sample.state, np.ndarray):
            raise TypeError("this sample was not returned by a SimArmIO")
        return sample.state
