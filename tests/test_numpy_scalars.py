"""numpy's scalars as the integer, boolean and optional-real arguments of the compiled
modules' public constructors, alike in both builds (cobot3d._args).

The compiled build (mypyc) checks an ``int``/``bool``/``float | None`` argument before
the body runs and would refuse ``np.int64(3)`` as a seed; pure Python would keep it.
Both builds now accept numpy's scalars, store Python's, and refuse anything else with an
InputTypeError naming the argument. The suite runs against both builds (``make test``,
``make test-pure``), so each case here is checked in each.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from cobot3d import Robot
from cobot3d._args import as_bool, as_int, as_opt_real, as_vec3
from cobot3d.control.modes import ModeEntry, ModeSpec, ModeSwitcher
from cobot3d.errors import InputError, InputTypeError
from cobot3d.estimation.state import EncoderEstimator
from cobot3d.kinematics.reach import Reach
from cobot3d.paths import Line
from cobot3d.paths.shapes import CompositePath
from cobot3d.runtime.clock import FakeClock
from cobot3d.runtime.loop import DeadlineLoop
from cobot3d.sim.actuators import SteeringMotors
from cobot3d.sim.dynamic_plant import DynamicCobot
from cobot3d.sim.operator import PushWander, SpeedProfile
from cobot3d.sim.person import Person
from cobot3d.sim.sensors import ForceSensor
from cobot3d.types import Timing

PARAMS = Robot.prototype().params
LINE = Line((0.3, 0.0, 0.1), (0.3, 0.1, 0.1))

# (label, build(value) -> object, read(object) -> the stored value, a Python value,
#  its numpy twins, a wrong value)
Case = tuple[str, Callable[[Any], Any], Callable[[Any], Any], Any, tuple[Any, ...], Any]
CASES: list[Case] = [
    ("SteeringMotors.ideal", lambda v: SteeringMotors(ideal=v), lambda o: o.ideal, True,
     (np.bool_(True),), 1),
    ("SteeringMotors.wrap", lambda v: SteeringMotors(wrap=v), lambda o: o.wrap, False,
     (np.bool_(False),), "no"),
    ("SteeringMotors.from_params ideal", lambda v: SteeringMotors.from_params(PARAMS, ideal=v),
     lambda o: o.ideal, True, (np.bool_(True),), None),
    ("PushWander.seed", lambda v: PushWander(seed=v), lambda o: o.seed, 7,
     (np.int64(7), np.int32(7), np.uint8(7)), 7.0),
    ("Person.seed", lambda v: Person(seed=v), lambda o: o.seed, 3, (np.int64(3),), "3"),
    ("ForceSensor.seed", lambda v: ForceSensor(seed=v), lambda o: o.seed, 5, (np.int64(5),),
     True),
    ("ForceSensor.bias", lambda v: ForceSensor(bias=v), lambda o: o.bias, (0.5, -0.25, 0.125),
     (np.array([0.5, -0.25, 0.125]), [np.float64(0.5), -0.25, np.float32(0.125)]),
     (0.1, 0.2)),
    ("SpeedProfile.reverse_at", lambda v: SpeedProfile(reverse_at=v), lambda o: o.reverse_at,
     2.0, (np.float64(2.0), np.float32(2.0), np.int64(2)), "2"),
    ("Timing.physics_substeps", lambda v: Timing(physics_substeps=v),
     lambda o: o.physics_substeps, 4, (np.int64(4), np.int16(4)), 4.0),
    ("ModeEntry.at_s", lambda v: ModeEntry("free", at_s=v), lambda o: o.at_s, 1.5,
     (np.float32(1.5), np.float64(1.5)), "1.5"),
    ("ModeEntry.path_end", lambda v: ModeEntry("free", path_end=v), lambda o: o.path_end,
     True, (np.bool_(True),), 1),
    ("ModeSpec.force_above", lambda v: ModeSpec("free", force_above=v),
     lambda o: o.force_above, 5.0, (np.float32(5.0), np.int64(5)), [5.0]),
    ("ModeSpec.caster_length", lambda v: ModeSpec("free", caster_length=v),
     lambda o: o.caster_length, 0.05, (np.float64(0.05),), True),
    ("ModeSwitcher.path_length",
     lambda v: ModeSwitcher((ModeEntry("free"),), 20.0, 1e-3, path_length=v),
     lambda o: o.path_length, 2.0, (np.float32(2.0), np.int64(2)), "2"),
    ("DynamicCobot.counterbalance", lambda v: DynamicCobot(PARAMS, counterbalance=v),
     lambda o: o.counterbalance, True, (np.bool_(True),), 1),
    ("EncoderEstimator.rest_speed", lambda v: EncoderEstimator(PARAMS, rest_speed=v),
     lambda o: o.rest_speed, 0.25, (np.float32(0.25), np.float64(0.25)), "fast"),
    ("EncoderEstimator.offsets", lambda v: EncoderEstimator(PARAMS, offsets=v),
     lambda o: o._jo, (1, 2, 3), (np.array([1, 2, 3]), (np.int64(1), 2, np.int32(3))),
     (1.0, 2.0, 3.0)),
    ("CompositePath.closed", lambda v: CompositePath([LINE], closed=v), lambda o: o.closed,
     False, (np.bool_(False),), 0),
    ("DeadlineLoop.seed", lambda v: DeadlineLoop(FakeClock(), seed=v),
     lambda o: o._res._rng.random(), 2, (np.int64(2),), 2.5),
    ("DeadlineLoop.samples", lambda v: DeadlineLoop(FakeClock(), samples=v),
     lambda o: o._res.capacity, 64, (np.int64(64),), 64.0),
    ("Timing.control_period", lambda v: Timing(control_period=v), lambda o: o.control_period,
     0.5 ** 10, (np.float32(0.5 ** 10), np.float64(0.5 ** 10)), None),
    ("Person.points", lambda v: Person(intent="goal", points=v), lambda o: o.points,
     ((0.5, 0.0, 0.25),), ([np.array([0.5, 0.0, 0.25])], [[0.5, 0, np.float32(0.25)]]),
     ((0.5, 0.0),)),
    ("DeadlineLoop.period", lambda v: DeadlineLoop(FakeClock(), v), lambda o: o.period,
     0.5 ** 10, (np.float32(0.5 ** 10),), None),
    ("DynamicCobot.joint_rate_max", lambda v: DynamicCobot(PARAMS, joint_rate_max=v),
     lambda o: o.joint_rate_max, 2.5, (np.float32(2.5), np.int64(2) + 0.5), None),
    ("Reach.elbow_margin_deg", lambda v: Reach(PARAMS, v), lambda o: o.elbow_margin,
     2.5, (np.float32(2.5),), None),
]  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_numpy_scalars_are_accepted_and_stored_as_pythons(case: Case) -> None:
    _, build, read, value, twins, _ = case
    expected = read(build(value))
    for twin in twins:
        got = read(build(twin))
        assert got == expected
        # stored as Python's own type (a numpy scalar would compute in its own precision)
        assert type(got) is type(expected), (twin, type(got))
        if isinstance(got, tuple):
            assert all(type(a) is type(b) for a, b in zip(got, expected, strict=True))


@pytest.mark.parametrize("case", [c for c in CASES if c[5] is not None], ids=lambda c: c[0])
def test_a_wrong_type_is_an_input_error_naming_the_argument(case: Case) -> None:
    label, build, _, _, _, wrong = case
    name = label.split(".")[-1].split()[-1]
    with pytest.raises(InputError) as info:  # InputTypeError, or InputError (a range)
        build(wrong)
    assert info.value.argument.startswith(name)
    assert name in str(info.value)


def test_the_checks() -> None:
    assert as_int("n", np.uint64(3)) == 3 and type(as_int("n", np.uint64(3))) is int
    for bad in (True, np.bool_(False), 3.0, np.float64(3.0), "3", None):
        with pytest.raises(InputTypeError, match=r"^n = .*expected an integer"):
            as_int("n", bad)
    with pytest.raises(InputError, match=r"seed = -1: must be an integer >= 0"):
        as_int("seed", np.int64(-1), minimum=0)
    assert as_bool("f", np.bool_(True)) is True
    for bad in (0, 1, "True", None, np.int64(1)):
        with pytest.raises(InputTypeError, match=r"^f = .*expected True or False"):
            as_bool("f", bad)
    assert as_opt_real("x", None) is None
    assert type(as_opt_real("x", np.float32(0.5))) is float
    for bad in (True, "1", 1j, np.complex128(1)):
        with pytest.raises(InputTypeError, match=r"^x = "):
            as_opt_real("x", bad)
    assert as_vec3("v", np.array([1, 2, 3])) == (1.0, 2.0, 3.0)
    for bad in ((1.0, 2.0), "abc", (1.0, float("nan"), 0.0), (1.0, True, 0.0), 3.0, None):
        with pytest.raises(InputError, match=r"^v = .*must be three finite numbers"):
            as_vec3("v", bad)


def test_offsets_that_are_not_three_integers_are_named() -> None:
    for bad in (5, "123", (1, 2), (1.0, 2, 3)):
        with pytest.raises(InputTypeError, match=r"^offsets"):
            EncoderEstimator(PARAMS, offsets=bad)  # type: ignore[arg-type]
