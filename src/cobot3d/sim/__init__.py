"""Simulation: steering actuators, the human's speed profile, the kinematic plant, and
the fixed-step runner."""

from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.operator import SpeedProfile
from cobot3d.sim.plant import KinematicCobot
from cobot3d.sim.runner import SimResult, Simulation, simulate

__all__ = [
    "KinematicCobot",
    "MotorState",
    "SimResult",
    "Simulation",
    "SpeedProfile",
    "SteeringMotors",
    "simulate",
]
