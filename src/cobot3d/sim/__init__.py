"""Simulation: steering actuators, the operator (speed profile, wandering push, force), the
kinematic and the dynamic plant, and the fixed-step runner."""

from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.dynamic_plant import DynamicCobot, DynamicState
from cobot3d.sim.operator import ForceOperator, PushWander, SpeedProfile
from cobot3d.sim.plant import KinematicCobot
from cobot3d.sim.runner import DynamicConfig, SimResult, Simulation, simulate

__all__ = [
    "DynamicCobot",
    "DynamicConfig",
    "DynamicState",
    "ForceOperator",
    "KinematicCobot",
    "MotorState",
    "PushWander",
    "SimResult",
    "Simulation",
    "SpeedProfile",
    "SteeringMotors",
    "simulate",
]
