"""Joint-side limits, and the motor and gear data they are derived from (paper, Table 1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RPM = 2.0 * np.pi / 60.0  # rad/s per rpm


@dataclass(frozen=True)
class Motor:
    """One servo motor as listed in Table 1 of the paper (motor side, SI units).

    Attributes:
        rated_power: W.
        rated_torque, max_torque: N m.
        rated_speed, max_speed: rad/s.
        torque_constant: N m per A rms.
        rotor_inertia: kg m^2 (the brake-less figure; see `rotor_inertia_with_brake`).
        rotor_inertia_with_brake: kg m^2.
        allowable_load_inertia: largest load inertia, reflected to the motor, that the servo is
            rated to drive, kg m^2.
    """

    rated_power: float
    rated_torque: float
    max_torque: float
    rated_speed: float
    max_speed: float
    torque_constant: float
    rotor_inertia: float
    rotor_inertia_with_brake: float
    allowable_load_inertia: float


@dataclass(frozen=True)
class Drive:
    """A motor driving one joint through a gear of ratio N and efficiency eta."""

    motor: Motor
    gear_ratio: float
    efficiency: float
    brake: bool = False

    @property
    def rotor_inertia(self) -> float:
        """Rotor inertia on the motor side, kg m^2 (with brake when the joint has one)."""
        return self.motor.rotor_inertia_with_brake if self.brake else self.motor.rotor_inertia

    @property
    def armature(self) -> float:
        """Rotor inertia reflected to the joint, N^2 J_rotor, kg m^2."""
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def torque_gain(self) -> float:
        """Joint torque per motor torque, N eta (what MuJoCo's actuator gear is set to)."""
        return self.gear_ratio * self.efficiency

    def joint_torque(self, motor_torque: float) -> float:
        return self.torque_gain * motor_torque

    def motor_torque(self, joint_torque: np.ndarray | float) -> np.ndarray | float:
        return np.asarray(joint_torque) / self.torque_gain

    def motor_speed(self, joint_speed: np.ndarray | float) -> np.ndarray | float:
        """Motor speed in rad/s for a joint speed in rad/s."""
        return np.asarray(joint_speed) * self.gear_ratio

    def motor_current(self, joint_torque: np.ndarray | float) -> np.ndarray | float:
        """Motor current in A rms for a joint torque in N m."""
        return self.motor_torque(joint_torque) / self.motor.torque_constant

    @property
    def acceleration_max(self) -> float:
        """Joint acceleration at maximum motor torque with no load but the rotor, rad/s^2.

        N eta tau_max / (N^2 J_rotor): the motor cannot accelerate the joint faster even if the
        arm weighed nothing, so this is a hard physical bound, not a tuning value. With the arm
        and payload attached the torque limit (through the dynamics) binds long before it,
        which is what planning "within Table 1 (torque, speed)" means.
        """
        return self.joint_torque(self.motor.max_torque) / self.armature


@dataclass(frozen=True)
class JointLimits:
    """Joint-side limits, one entry per joint (rad, rad/s, rad/s^2, N m)."""

    position_min: np.ndarray
    position_max: np.ndarray
    velocity_max: np.ndarray
    acceleration_max: np.ndarray
    torque_rated: np.ndarray
    torque_max: np.ndarray

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_drives(cls, position_min, position_max, drives: list[Drive]) -> "JointLimits":
        """Derive speed, acceleration and torque limits from the motors and gears."""
        return cls(
            position_min=position_min,
            position_max=position_max,
            velocity_max=[d.motor.max_speed / d.gear_ratio for d in drives],
            acceleration_max=[d.acceleration_max for d in drives],
            torque_rated=[d.joint_torque(d.motor.rated_torque) for d in drives],
            torque_max=[d.joint_torque(d.motor.max_torque) for d in drives],
        )
