"""BufferRecorder: the rows kept in one buffer of doubles, the log equal to the rows as
given (what ``RunLog.from_rows`` makes of the tuples), and a bad row refused whole."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d.runlog import BufferRecorder, Event, MemoryRecorder, RunLog

SPEC = (("t_s", 1), ("position_m", 3), ("mode", 1))
WIDTH = 5

_field = st.floats(allow_nan=True, allow_infinity=True, width=64)
_rows = st.lists(st.tuples(*[_field] * WIDTH), max_size=60)


def _recorded(rows, events=(), complete=True) -> BufferRecorder:
    rec = BufferRecorder()
    rec.open(SPEC, {"robot": "r"})
    for row in rows:
        rec.append(row)
    for ev in events:
        rec.event(*ev)
    rec.close(complete)
    return rec


@settings(max_examples=60, deadline=None)
@given(_rows)
def test_log_equals_the_rows_as_given(rows):
    rec = _recorded(rows)
    want = RunLog.from_rows(SPEC, np.array(rows, dtype=np.float64).reshape(-1, WIDTH))
    assert rec.log is not None and len(rec.log) == len(rows) == rec.rows_written
    for name in want.columns:
        assert rec.log[name].shape == want[name].shape
        assert np.array_equal(rec.log[name], want[name], equal_nan=True), name


@settings(max_examples=40, deadline=None)
@given(_rows)
def test_the_same_log_as_the_memory_recorder(rows):
    logs = []
    for rec in (MemoryRecorder(), BufferRecorder()):
        rec.open(SPEC, {"robot": "r"})
        for row in rows:
            rec.append(row)
        rec.event(0.5, 3, "hi")
        rec.close(False)
        logs.append(rec.log)
    a, b = logs
    assert a is not None and b is not None
    assert a.meta == b.meta and a.events == b.events and a.complete == b.complete
    assert list(a.columns) == list(b.columns)
    for name in a.columns:
        assert a[name].shape == b[name].shape
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_a_simulation_keeps_its_log_with_either():
    from cobot3d.scenario import load_scenario
    from cobot3d.sim.runner import simulate

    sc = load_scenario("thesis-6.3", {"run.duration_s": 0.3, "operator.start_s": 0.1})
    a = simulate(sc.simulation, recorder=MemoryRecorder()).log
    b = simulate(sc.simulation, recorder=BufferRecorder()).log
    assert a is not None and b is not None and len(a) == len(b) == 300
    for name in a.columns:
        if name != "compute_s":  # (the machine's time per period)
            assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_meta_events_and_flag_kept():
    rec = _recorded([(0.0, 1.0, 2.0, 3.0, 0.0)], [(0.5, 3, "hi")], complete=False)
    log = rec.log
    assert log is not None
    assert log.meta == {"robot": "r"} and log.complete is False
    assert log.events == (Event(0.5, 3, "hi"),)


def test_numpy_scalars_ints_and_bools_are_numbers():
    rec = _recorded([(np.float64(0.25), np.float32(1.5), 2, True, np.int64(4))])
    assert rec.log is not None
    assert rec.log["t_s"].tolist() == [0.25]
    assert rec.log["position_m"].tolist() == [[1.5, 2.0, 1.0]]
    assert rec.log["mode"].tolist() == [4.0]


def test_a_row_of_the_wrong_width_is_refused_and_not_kept():
    rec = BufferRecorder()
    rec.open(SPEC, {})
    rec.append((0.0,) * WIDTH)
    with pytest.raises(ValueError, match="a row of 4 fields; the columns need 5"):
        rec.append((1.0,) * 4)
    with pytest.raises(ValueError, match="a row of 6 fields"):
        rec.append((1.0,) * 6)
    rec.append((2.0,) * WIDTH)
    rec.close()
    assert rec.log is not None and rec.log["t_s"].tolist() == [0.0, 2.0]


@pytest.mark.parametrize(
    ("bad", "column"),
    [
        ((1.0, 2.0, "abc", 4.0, 5.0), "position_m[1]"),  # two fields taken before it
        ((1.0, 10**400, 3.0, 4.0, 5.0), "position_m[0]"),  # OverflowError in the buffer
        ((1.0, 2.0, 3.0, (4.0, 4.5), 5.0), "position_m[2]"),
    ],
)
def test_a_field_that_is_not_a_number_refuses_the_row_whole(bad, column):
    rec = BufferRecorder()
    rec.open(SPEC, {})
    with pytest.raises(TypeError, match=rf"log column {re.escape(column)} = .*: not a number"):
        rec.append(bad)
    rec.append((6.0, 7.0, 8.0, 9.0, 10.0))
    rec.close()
    assert rec.log is not None and rec.rows_written == 1
    assert rec.log.rows().tolist() == [[6.0, 7.0, 8.0, 9.0, 10.0]]


def test_what_numpy_takes_as_a_number_is_taken_as_before():
    # the log's array was np.asarray(rows, float64): None became NaN, "1.5" 1.5
    rec = _recorded([(1.0, None, "1.5", 3, True)])
    assert rec.log is not None
    got = rec.log.rows()[0]
    assert np.isnan(got[1]) and got[[0, 2, 3, 4]].tolist() == [1.0, 1.5, 3.0, 1.0]


def test_an_interrupt_inside_a_field_leaves_no_part_of_the_row():
    class Stop:
        def __float__(self):
            raise KeyboardInterrupt

    rec = BufferRecorder()
    rec.open(SPEC, {})
    with pytest.raises(KeyboardInterrupt):
        rec.append((1.0, 2.0, Stop(), 4.0, 5.0))
    rec.append((6.0, 7.0, 8.0, 9.0, 10.0))
    rec.close()
    assert rec.log is not None and rec.log.rows().tolist() == [[6.0, 7.0, 8.0, 9.0, 10.0]]


def test_append_before_open_is_refused():
    with pytest.raises(ValueError, match=r"append before open\(\): no columns yet"):
        BufferRecorder().append((1.0,))


def test_empty_log_and_close_twice():
    rec = _recorded([])
    assert rec.log is not None and len(rec.log) == 0
    assert rec.log["position_m"].shape == (0, 3)
    rec = _recorded([(1.0, 2.0, 3.0, 4.0, 5.0)])
    first = rec.log
    rec.close()
    assert rec.log is not None and first is not None
    assert np.array_equal(rec.log.rows(), first.rows())


def test_the_log_does_not_change_when_the_recorder_goes_on():
    rec = _recorded([(1.0, 2.0, 3.0, 4.0, 5.0)])
    log = rec.log
    rec.append((math.pi,) * WIDTH)  # after close: the log already made is unaffected
    rec.open(SPEC, {})
    rec.append((0.0,) * WIDTH)
    assert log is not None and log.rows().tolist() == [[1.0, 2.0, 3.0, 4.0, 5.0]]
