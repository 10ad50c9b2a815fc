"""Sweep files, robot overrides and run keys (issue 12)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d.errors import ConfigError
from cobot3d.scenario import scenario_dir
from cobot3d.sweep.resolve import RunKeys, check_spec, load_run, run_key, toml_text
from cobot3d.sweep.spec import load_sweep, sweep_dir


def _write(tmp_path, text: str):
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_product_design_runs_every_grid_combination_with_seeded_draws(tmp_path):
    p = _write(
        tmp_path,
        'base = "thesis-6.3"\ndesign = "product"\nsamples = 2\nseed = 5\n[vary]\n'
        "operator.speed_mm_per_s = {grid = [50, 100, 150]}\n"
        "actuators.tau_s = {grid = [0.0, 0.03]}\n"
        "plant.slip = {uniform = [0.0, 0.2]}\n",
    )
    spec = load_sweep(p)
    runs = spec.runs()
    assert len(runs) == 3 * 2 * 2
    combos = {(r["operator.speed_mm_per_s"], r["actuators.tau_s"]) for r in runs}
    assert len(combos) == 6
    assert all(0.0 <= r["plant.slip"] <= 0.2 for r in runs)
    assert runs == load_sweep(p).runs()  # seeded: the same draws


def test_latin_hypercube_puts_one_run_in_each_stratum_of_each_parameter(tmp_path):
    n = 40
    p = _write(
        tmp_path,
        f'base = "thesis-6.3"\ndesign = "lhs"\nsamples = {n}\n[vary]\n'
        "operator.speed_mm_per_s = {uniform = [50.0, 150.0]}\n"
        "actuators.encoder_counts = {loguniform = [500, 8192], integer = true}\n"
        "actuators.tau_s = {grid = [0.0, 0.02, 0.04, 0.06]}\n",
    )
    runs = load_sweep(p).runs()
    assert len(runs) == n
    u = (np.array([r["operator.speed_mm_per_s"] for r in runs]) - 50.0) / 100.0
    assert sorted(np.floor(u * n).astype(int).tolist()) == list(range(n))
    counts = [r["actuators.encoder_counts"] for r in runs]
    assert all(isinstance(c, int) and 500 <= c <= 8192 for c in counts)
    taus = [r["actuators.tau_s"] for r in runs]
    assert all(taus.count(v) == n // 4 for v in (0.0, 0.02, 0.04, 0.06))


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('design = "lhs"\n[vary]\nplant.slip = {uniform = [0.0, 0.1]}', r"samples = None.*lhs"),
        ("[vary]\nplant.slip = {uniform = [0.2, 0.1]}", r"s\.toml:\d+: vary\.plant\.slip.*a < b"),
        ("[vary]\nplant.slip = 0.1", r"vary\.plant\.slip = 0\.1: must be a table"),
        ("[vary]\nplant.slip = {range = [0, 1]}", r"vary\.plant\.slip\.range = \[0, 1\]: must be"),
        ("[vary]\nplant.slip = {grid = [1], uniform = [0, 1]}", r"exactly one of grid, uniform"),
        ("colour = 1\n[vary]\nplant.slip = {grid = [0.1]}", r"colour: unknown key"),
        ("[set]\nplant.slip = 0.1\n[vary]\nplant.slip = {grid = [0.1]}", r"both in \[set\]"),
        ("[vary]\nplant.slip = {grid = [0.1]}\n[report]\nband = [0, 20]", r"report\.band: unknown"),
        ("[vary]\nplant.slip = {grid = [0.1]}\n[report]\nband_mm = 20", r"must be \[lo, hi\]"),
    ],
)
def test_a_bad_sweep_file_is_one_line_naming_the_key(tmp_path, body, match):
    p = _write(tmp_path, 'base = "thesis-6.3"\n' + body + "\n")
    with pytest.raises(ConfigError, match=match) as exc:
        load_sweep(p)
    assert "\n" not in str(exc.value)


def test_values_are_validated_like_set_up_front_naming_the_sweep_file_line(tmp_path):
    p = _write(
        tmp_path,
        'base = "thesis-6.3"\n[vary]\nplant.slip = {uniform = [0.0, 0.1]}\n'
        "actuators.tau_s = {uniform = [-0.01, 0.06]}\n",
    )
    with pytest.raises(
        ConfigError,
        match=r"s\.toml:4: vary\.actuators\.tau_s = -0\.01: .*greater than or equal to 0",
    ):
        check_spec(load_sweep(p))
    p = _write(tmp_path, 'base = "thesis-6.3"\n[vary]\nrobot.geometry.rho = {grid = [1.0, -1.0]}\n')
    with pytest.raises(
        ConfigError, match=r"s\.toml:3: vary\.robot\.geometry\.rho = -1\.0: .*greater than 0"
    ):
        check_spec(load_sweep(p))
    p = _write(tmp_path, 'base = "thesis-6.3"\n[vary]\noperator.speeed = {grid = [1.0]}\n')
    with pytest.raises(ConfigError, match=r"unknown key"):
        check_spec(load_sweep(p))


def test_robot_overrides_reach_the_robot_and_are_validated_as_the_robot_file():
    sc = load_run("thesis-6.3", {"robot.geometry.rho": 1.05, "robot.limits.theta1_deg": [-70, 70]})
    assert sc.simulation.robot.params.rho == 1.05
    assert sc.simulation.robot.params.joint_limits[0][1] == pytest.approx(np.radians(70))
    assert "rho = 1.05" in sc.robot_toml
    with pytest.raises(ConfigError, match=r"prototype\.toml \(--set robot\.geometry\.L3_m\)"):
        load_run("thesis-6.3", {"robot.geometry.L3_m": 0.1})
    with pytest.raises(ConfigError, match=r"--set robot\.geometry\.rho.*greater than 0"):
        load_run("thesis-6.3", {"robot.geometry.rho": 0.0})


def test_run_keys_hash_the_resolved_scenario_and_robot():
    base = run_key("thesis-6.3", {})
    assert run_key("thesis-6.3", {"operator.speed_mm_per_s": 100}) == base  # the file's value
    assert run_key("thesis-6.3", {"robot.geometry.rho": 1.0}) == base
    a = run_key("thesis-6.3", {"plant.slip": 0.2, "robot.geometry.rho": 1.1})
    assert a == run_key("thesis-6.3", {"robot.geometry.rho": 1.1, "plant.slip": 0.2})
    assert a != base and a != run_key("thesis-6.3", {"plant.slip": 0.2})


# dotted keys of every kind: the base's values and tables, new keys and tables, keys
# whose way meets a value (refused), the robot file's, and the robot file renamed
_KEYS = (
    "operator.speed_mm_per_s",
    "operator.seed",
    "operator",
    "operator.new.deep",
    "plant.slip",
    "actuators.tau_s",
    "run.duration_s",
    "run",
    "newtable.x",
    "newtable.y.z",
    "operator.speed_mm_per_s.x",
    "robot.geometry.rho",
    "robot.geometry",
    "robot.limits.theta1_deg",
    "robot.new.key",
    "robot.geometry.rho.x",
    "robot",
)
_VALUES = st.one_of(
    st.integers(-3, 200),
    st.floats(-1e3, 1e3, allow_nan=False),
    st.booleans(),
    st.sampled_from(["prototype", "tangent", "x"]),
    st.lists(st.integers(-90, 90), min_size=0, max_size=3),
    st.dictionaries(st.sampled_from(["a", "b", "rho"]), st.floats(0, 2), max_size=2),
)


def _key_or_error(f, *args):
    try:
        return f(*args)
    except (ConfigError, TypeError) as exc:  # TypeError: a table with a non-string key
        return (type(exc).__name__, str(exc))


_SHARED = RunKeys("thesis-6.3")  # one instance for every example: no run may change
# what the next one is keyed against (the base's canonical tables are shared)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(_KEYS), _VALUES), max_size=5))
def test_fast_run_keys_equal_run_key(items):
    overrides = dict(items)
    fast = _key_or_error(_SHARED, overrides)
    assert fast == _key_or_error(run_key, "thesis-6.3", overrides)
    assert _SHARED({}) == run_key("thesis-6.3", {})


def test_fast_run_keys_with_tables_as_values_and_a_base_without_its_robot(tmp_path):
    shared: dict = {}
    odd = {"newtable": shared, "other": shared, "newtable.k": 1}  # one table, twice
    assert _SHARED(odd) == run_key("thesis-6.3", odd) and shared == {}  # not modified
    assert _key_or_error(_SHARED, {"t": {1: "a"}, "t.1": "b"}) == _key_or_error(
        run_key, "thesis-6.3", {"t": {1: "a"}, "t.1": "b"}
    )
    # a base naming a robot file that is not there: runs that name another still key
    base = tmp_path / "nope.toml"
    text = (scenario_dir() / "thesis-6.3.toml").read_text(encoding="utf-8")
    base.write_text('robot = "missing.toml"\n' + _without_robot(text), encoding="utf-8")
    keys = RunKeys(str(base))
    assert keys({"robot": "prototype"}) == run_key(str(base), {"robot": "prototype"})
    with pytest.raises(ConfigError, match="no robot file"):
        keys({})


def _without_robot(text: str) -> str:
    lines = text.splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("["))  # top-level keys
    kept = [ln for ln in lines[:head] if not ln.replace(" ", "").startswith("robot=")]
    return "\n".join(kept + lines[head:]) + "\n"


def test_apply_overrides_copies_a_table_given_as_a_value():
    from cobot3d.config import apply_overrides

    table = {"a": 1}
    out = apply_overrides({}, {"x": table, "y": table, "x.b": 2})
    assert out == {"x": {"a": 1, "b": 2}, "y": {"a": 1}} and table == {"a": 1}


def test_fast_run_keys_leave_the_base_alone():
    keys = RunKeys("thesis-6.3")
    base = keys({})
    assert keys({"operator.speed_mm_per_s": 100}) == base == run_key("thesis-6.3", {})
    a = keys({"operator.speed_mm_per_s": 70, "robot.geometry.rho": 1.1, "newtable.x.y": 1})
    b = keys({"robot.geometry.rho": 1.1, "operator.speed_mm_per_s": 70.0, "newtable.x.y": 1})
    assert keys({}) == base and a == b
    assert a != base


def test_toml_text_round_trips_the_robot_file():
    from importlib import resources

    text = (resources.files("cobot3d") / "robots" / "prototype.toml").read_text()
    data = tomllib.loads(text)
    assert tomllib.loads(toml_text(data)) == data


def test_the_shipped_sensitivity_sweep_loads_and_validates():
    assert (sweep_dir() / "thesis-6.3-sensitivity.toml").is_file()
    spec = load_sweep("thesis-6.3-sensitivity")
    keys = {p.key for p in spec.params}
    assert {
        "operator.speed_mm_per_s",
        "actuators.tau_s",
        "actuators.encoder_counts",
        "robot.geometry.rho",
        "controller.G_R_per_mm2",
        "plant.slip",
        "plant.creep_sigma",
    } <= keys
    assert spec.report["band_mm"] == [0.0, 20.0]
    check_spec(spec)


def test_neither_cobot3d_nor_its_cli_nor_the_sweep_package_imports_dask():
    import json
    import subprocess
    import sys

    code = (
        "import json, sys; import cobot3d, cobot3d.cli, cobot3d.sweep, cobot3d.sweep.driver, "
        "cobot3d.sweep.engine, cobot3d.cli.sweep; print(json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout))
    assert not {m for m in loaded if m.split(".")[0] in ("dask", "distributed")}


def test_a_part_keeps_every_rows_columns_whatever_the_first_row_lacks(tmp_path):
    from cobot3d.sweep.driver import _write_part, read_table

    rows = [
        {"run_index": 0, "run_key": "a", "on_path_s": None},  # never came on the path
        {"run_index": 1, "run_key": "b", "on_path_s": 6.5, "error_after_convergence_mm.max": 9.0},
    ]
    kept: dict = {}
    _write_part(tmp_path, rows, kept)
    _write_part(tmp_path, [{"run_index": 1, "run_key": "b", "on_path_s": 6.5}], kept)  # a rerun
    assert len(kept) == 2
    assert read_table(tmp_path, None, kept).equals(read_table(tmp_path))  # memory = disk
    table = read_table(tmp_path).to_pylist()
    assert [r["run_key"] for r in table] == ["a", "b"]  # one row per key
    assert table[0]["error_after_convergence_mm.max"] is None
    assert table[1]["error_after_convergence_mm.max"] == 9.0


def test_a_part_made_where_the_chunk_ran_is_the_part_of_its_rows(tmp_path):
    # a Dask task returns its chunk as a part (file name, Parquet bytes, table): this
    # process only writes the bytes; the same part as the rows written here
    import pyarrow.parquet as pq

    from cobot3d.sweep.driver import _store_part, _write_part, chunk_part, plan_iter
    from cobot3d.sweep.engine import run_chunk

    short = {"run.duration_s": 1.5, "operator.start_s": 0.5}
    design = [{"operator.speed_mm_per_s": v, **short} for v in (60.0, 90.0)]
    runs = list(plan_iter(design, "thesis-6.3"))
    kept: dict = {}
    there = _store_part(tmp_path / "a", chunk_part("thesis-6.3", runs), kept)
    here = _write_part(tmp_path / "b", run_chunk("thesis-6.3", runs))
    assert there.name == here.name and list(kept) == [there.name]
    a, b = pq.read_table(there), pq.read_table(here)
    assert a.num_rows == 2 and a.equals(kept[there.name])
    assert a.column("error").to_pylist() == [None, None]
    drop = ["wall_time_s", "realtime_factor"]  # the machine's, not the run's
    assert a.drop_columns(drop).equals(b.drop_columns(drop))
    assert not list((tmp_path / "a" / "parts").glob(".*"))  # no temporary file left


SWEEP_MODULES = [
    "cobot3d.sweep",
    "cobot3d.sweep.spec",
    "cobot3d.sweep.resolve",
    "cobot3d.sweep.batch",
    "cobot3d.sweep.kernel",
    "cobot3d.sweep.engine",
    "cobot3d.sweep.driver",
    "cobot3d.sweep.report",
    "cobot3d.cli.sweep",
]


@pytest.mark.parametrize("module", SWEEP_MODULES)
def test_the_sweep_modules_document_their_public_names_and_take_no_kwargs(module):
    """The meta-tests of tests/test_architecture.py (PUBLIC) applied to the sweep package."""
    import importlib
    import inspect

    mod = importlib.import_module(module)
    assert mod.__doc__, f"{module} has no docstring"
    for name in mod.__all__:
        obj = getattr(mod, name)
        fns = [(name, obj)] if inspect.isfunction(obj) else []
        if inspect.isclass(obj):
            assert obj.__doc__, f"{module}.{name} has no docstring"
            fns += [
                (f"{name}.{m}", f)
                for m, f in vars(obj).items()
                if inspect.isfunction(f) and (not m.startswith("_") or m == "__init__")
            ]
        for qual, fn in fns:
            if not qual.endswith("__init__"):
                assert fn.__doc__, f"{module}.{qual} has no docstring"
            kinds = {p.kind for p in inspect.signature(fn).parameters.values()}
            assert inspect.Parameter.VAR_KEYWORD not in kinds, f"{module}.{qual} takes **kwargs"


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 20_000),
    st.integers(1, 8),
    st.sampled_from(["auto", "scalar", "numpy"]),
)
def test_chunks_shrink_towards_the_end_in_whole_steps(n, workers, engine):
    # guided chunks: every run once, none over chunk_size, never growing, the smaller
    # ones in whole steps (one group of the numba kernel's lanes, a quarter chunk of the
    # numpy kernel's, one scalar run) but for the last; the last ones small when many
    import itertools

    from cobot3d.sweep.batch import kernel_wanted
    from cobot3d.sweep.driver import chunk_size, chunk_sizes
    from cobot3d.sweep.kernel import LANES

    with pytest.MonkeyPatch.context() as mp:
        if engine == "numpy":
            mp.setenv("COBOT3D_SWEEP_KERNEL", "numpy")
        else:
            mp.delenv("COBOT3D_SWEEP_KERNEL", raising=False)
        eng = "auto" if engine == "numpy" else engine
        size = chunk_size(n, workers, eng)
        sizes = chunk_sizes(n, workers, eng)
        numba = eng == "auto" and kernel_wanted() == "numba"  # (numba is an extra)
    assert sum(sizes) == n and all(0 < s <= size for s in sizes)
    assert all(a >= b for a, b in itertools.pairwise(sizes))
    step = 1 if engine == "scalar" else min(size, LANES) if numba else max(1, size // 4)
    assert all(s % step == 0 for s in sizes[:-1] if s < size)
    if n >= 4 * workers * size and size > step:  # many chunks: the tail comes down to a step
        assert sizes[0] == size and sizes[-1] <= step


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(0, 40), max_size=300),
    st.integers(1, 4),
    st.sampled_from([None, 1, 3]),
)
def test_planned_and_split_chunks_hold_every_run_once_in_order(values, workers, chunk):
    # a fresh Dask sweep's chunks as they are planned (a design's repeated runs dropped),
    # and a resumed one's: every run once, in plan order, no empty chunk, the sizes kept
    from cobot3d.sweep.driver import _planned, _split, chunk_sizes

    def plan(design):  # as plan_iter: a repeated combination once
        seen: set[int] = set()
        for i, v in enumerate(design):
            if v not in seen:
                seen.add(v)
                yield i, str(v), {"v": v}

    unique = list(plan(values))
    sizes = [chunk] * len(values) if chunk else chunk_sizes(len(values), workers, "auto")
    runs: list = []
    chunks = list(_planned(plan(values), sizes, runs))
    assert runs == unique and [r for c in chunks for r in c] == unique
    assert all(chunks) and [len(c) for c in chunks[:-1]] == sizes[: len(chunks) - 1]
    resumed = _split(unique, chunk_sizes(len(unique), workers, "auto"))
    assert [r for c in resumed for r in c] == unique and all(resumed)
    assert [len(c) for c in resumed] == chunk_sizes(len(unique), workers, "auto")
