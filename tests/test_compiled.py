"""The compiled build (``make fast``; ``make demo`` / ``make test`` build it;
``cobot3d._build``, ``cobot3d._select``; docs/speed.md).

* The tests run what is installed: the compiled build after ``make test`` on a machine
  with a C compiler, pure Python under ``make test-pure``. A build must match the
  sources: an extension module does not follow edits of its ``.py``, so a stale build is
  never imported — pure Python runs, with a warning naming the file.
* Built into a temporary copy of the sources (never into ``src/``), the compiled
  cycle's logs on every shipped scenario equal the pure ones bit for bit (only the
  measured compute time differs). Skipped without a C compiler or mypyc.
* The float-typed forms the compiled period calls instead of a backend-generic formula
  give the generic one's values bit for bit (in pure Python too).
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from cobot3d import _build
from cobot3d._backend import MATH
from cobot3d.kinematics.chain import ik_jacobian_scalar
from cobot3d.kinematics.joint import ik_derivatives_core
from cobot3d.scenario import builtin_scenarios
from helpers import COMPILED

ROOT = Path(__file__).resolve().parents[1]
# every shipped scenario: the thesis runs, the people, both plants, every path and mode
SCENARIOS = tuple(builtin_scenarios())
# the one column that is a wall-clock measurement, not a result
TIMED = ("compute_s",)

_DUMP = """
import json, sys
import numpy as np
import cobot3d.step
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate
out = {"compiled": cobot3d.step.__file__.endswith(%(suffix)r)}
for name in json.loads(sys.argv[1]):
    log = simulate(load_scenario(name).simulation).log
    np.savez(sys.argv[2] + "/" + name + ".npz", **{c: log[c] for c in log})
    out[name] = [(e.t_s, int(e.kind), e.message) for e in log.events]
print(json.dumps(out))
"""


def test_an_installed_build_matches_its_sources() -> None:
    import cobot3d._select

    if cobot3d._select.REASON == "COBOT3D_PURE is set":
        pytest.skip("COBOT3D_PURE=1: pure Python runs whatever is built")
    _, stale = _build.status()
    assert not stale, (
        f"compiled modules older than their sources: {stale} — run `make fast` to rebuild "
        "or `make pure` to remove the build"
    )


def test_every_compiled_module_exists() -> None:
    for m in _build.MODULES:
        assert (_build.SRC / m).is_file(), m


def test_the_scalar_joint_jacobian_is_the_generic_one_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    L1, L2 = 0.4, 0.25
    for t1, t2, t3 in rng.uniform(-3.0, 3.0, size=(2000, 3)).tolist():
        got = ik_jacobian_scalar(L1, L2, t1, t2, t3)
        want = ik_derivatives_core(MATH, L1, L2, t1, t2, t3, hessians=False)
        assert [v.hex() for v in got] == [float(v).hex() for v in want]
    for form in (ik_jacobian_scalar, lambda *a: ik_derivatives_core(MATH, *a, hessians=False)):
        with pytest.raises(ZeroDivisionError):  # on the x axis: w = L2 s23 + L1 c2 = 0
            form(1.0, 1.0, 0.0, 0.0, -0.5 * np.pi)


def _dump(pythonpath: Path, names: tuple[str, ...], out: Path) -> dict[str, object]:
    suffix = str(sysconfig.get_config_var("EXT_SUFFIX"))
    run = subprocess.run(
        [sys.executable, "-c", _DUMP % {"suffix": suffix}, json.dumps(names), str(out)],
        env={"PYTHONPATH": str(pythonpath), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, object] = json.loads(run.stdout)
    return result


needs_compiler = pytest.mark.skipif(
    (shutil.which("cc") is None and shutil.which("gcc") is None)
    or importlib.util.find_spec("mypyc") is None
    or COMPILED,
    reason="no C compiler or mypyc not installed, or the suite already runs compiled "
    "(make test; make test-pure builds a copy and compares)",
)


@pytest.fixture(scope="module")
def compiled_src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sources built with mypyc into a temporary copy (once for this module)."""
    root = tmp_path_factory.mktemp("compiled")
    copy = root / "src"
    shutil.copytree(
        ROOT / "src", copy, ignore=shutil.ignore_patterns("__pycache__", "*.so", "_compiled.json")
    )
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    built = _build.build(copy)
    assert len(built) == len(_build.MODULES) + 1  # the modules and their shared library
    return copy


# Both snippets below start here: one object maker per compiled class whose objects can
# be weakly referenced (every such class must have one).
_MAKERS = """
import gc, inspect, importlib, weakref
from cobot3d import _build
from cobot3d.paths.curves import Polyline
from cobot3d.paths.shapes import Arc, Circle, CompositePath, Helix, Line
c = (0.3, 0.0, 0.1)
make = {
    Line: lambda: Line(c, (0.3, 0.1, 0.1)),
    Arc: lambda: Arc(c, 0.05, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), 2.0),
    Circle: lambda: Circle(c, 0.05),
    Helix: lambda: Helix(c, 0.05, 0.02, 1.5),
    CompositePath: lambda: CompositePath([Line(c, (0.3, 0.1, 0.1))]),
    Polyline: lambda: Polyline([c, (0.3, 0.1, 0.1), (0.35, 0.1, 0.1)], 0.01),
}
# every compiled class whose objects can be weakly referenced is exercised here
for m in _build.MODULES:
    mod = importlib.import_module(m[:-3].replace("/", "."))
    assert not mod.__file__.endswith(".py"), m
    for cls in vars(mod).values():
        if (
            inspect.isclass(cls)
            and cls.__module__ == mod.__name__
            and cls.__weakrefoffset__
            and not getattr(cls, "_is_protocol", False)
        ):
            assert cls in make, f"{cls.__qualname__}: weakly referenceable, not tested"
"""

# Weak references to compiled objects, then the objects dropped: mypyc before 2.5 left
# the references dangling in the deallocator of a compiled class with a Python base
# (paths.shapes' classes derive from paths.base.Path, then an ABC): the next garbage
# collection walked a freed weakref and the interpreter died with SIGSEGV — hypothesis,
# which keeps weak references to drawn objects, crashed the suite (mypyc#1102).
_WEAKREFS = (
    _MAKERS
    + """
fired = []
for cls, new in make.items():
    cache = weakref.WeakValueDictionary()
    refs = []
    for i in range(200):
        obj = new()
        refs.append(weakref.ref(obj, fired.append))
        cache[i] = obj
        del obj
    gc.collect()
    assert len(cache) == 0, cls
    assert all(r() is None for r in refs), cls
    gc.collect()
assert len(fired) == 200 * len(make), len(fired)
print("ok")
"""
)


# isinstance against the compiled path classes, the cross-class questions first: mypyc
# makes its classes without ABCMeta.__new__, so compiled subclasses of an ABC share the
# base's isinstance cache — isinstance(circle, Helix) (False) made isinstance(circle, Path)
# False as well, and every generated case of the robustness harness failed. paths.base.Path
# is therefore a plain class; no compiled class may be an ABC without its own cache.
_ISINSTANCE = (
    _MAKERS
    + """
import abc
from cobot3d.paths.base import Path
from cobot3d.paths.curves import Spline
for m in _build.MODULES:
    mod = importlib.import_module(m[:-3].replace("/", "."))
    for cls in vars(mod).values():
        if (
            inspect.isclass(cls)
            and cls.__module__ == mod.__name__
            and not getattr(cls, "_is_protocol", False)  # (typing's; never isinstance'd)
        ):
            assert not isinstance(cls, abc.ABCMeta) or "_abc_impl" in vars(cls), cls
make[Spline] = lambda: Spline([c, (0.3, 0.1, 0.1), (0.35, 0.1, 0.12)])
objs = [new() for new in make.values()]
classes = list(make) + [Path]
wrong = []
for order in (classes[::-1], classes):
    for cls in order:
        for obj in objs:
            if isinstance(obj, cls) != (cls in type(obj).__mro__):
                wrong.append((type(obj).__name__, cls.__name__))
assert not wrong, wrong
print("ok")
"""
)


def _run_compiled(snippet: str, src: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-c", snippet],
        env={"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0 and run.stdout.strip() == "ok", (run.returncode, run.stderr)


@needs_compiler
def test_weak_references_to_compiled_objects_are_cleared(compiled_src: Path) -> None:
    _run_compiled(_WEAKREFS, compiled_src)


@needs_compiler
def test_isinstance_against_compiled_path_classes_does_not_depend_on_the_order(
    compiled_src: Path,
) -> None:
    _run_compiled(_ISINSTANCE, compiled_src)


@needs_compiler
def test_the_compiled_cycle_logs_equal_the_pure_ones(compiled_src: Path, tmp_path: Path) -> None:
    copy = compiled_src
    pure_src = tmp_path / "pure"
    shutil.copytree(
        ROOT / "src",
        pure_src,
        ignore=shutil.ignore_patterns("__pycache__", "*.so", "_compiled.json"),
    )
    (tmp_path / "c").mkdir()
    (tmp_path / "p").mkdir()
    compiled = _dump(copy, SCENARIOS, tmp_path / "c")
    pure = _dump(pure_src, SCENARIOS, tmp_path / "p")
    assert compiled.pop("compiled") is True
    assert pure.pop("compiled") is False
    for name in SCENARIOS:
        assert compiled[name] == pure[name], name  # the same events, at the same times
        with (
            np.load(tmp_path / "c" / f"{name}.npz") as c,
            np.load(tmp_path / "p" / f"{name}.npz") as p,
        ):
            assert sorted(c.files) == sorted(p.files)
            for col in p.files:
                if col in TIMED:
                    continue
                a, b = c[col], p[col]
                assert a.shape == b.shape, (name, col)
                # bit for bit (NaN where NaN)
                assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), (name, col)


def test_the_build_refuses_a_mypyc_older_than_2_5(monkeypatch: pytest.MonkeyPatch) -> None:
    """mypyc 2.4 built code that segfaults (weak references, docs/speed.md): refused
    before anything is compiled, naming the version found."""
    assert _build._version_tuple("2.5.0") == (2, 5) >= _build.MIN_MYPY
    assert _build._version_tuple("2.10.1+dev.abc") == (2, 10)
    assert _build._version_tuple("?") == (0, 0)
    monkeypatch.setattr(_build, "_mypy_version", lambda: "2.4.1")
    with pytest.raises(RuntimeError, match=r"mypy 2\.4\.1: the compiled build needs .* >= 2\.5"):
        _build.build(_build.SRC)


_WHICH = """
import warnings, json
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import cobot3d, cobot3d.step, cobot3d.sim.plant
print(json.dumps({
    "build": cobot3d.BUILD,
    "reason": cobot3d._select.REASON,
    "files": [cobot3d.step.__file__, cobot3d.sim.plant.__file__],
    "warnings": [(w.category.__name__, str(w.message)) for w in caught],
}))
"""


def _which(src: Path, **env: str) -> dict[str, object]:
    run = subprocess.run(
        [sys.executable, "-c", _WHICH],
        env={"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin", **env},
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, object] = json.loads(run.stdout)
    return result


@needs_compiler
def test_a_stale_build_is_never_imported(compiled_src: Path, tmp_path: Path) -> None:
    """The compiled copy runs compiled; COBOT3D_PURE=1 runs its sources; a source edited
    after the build makes the whole package run pure Python, with a warning naming the
    file; a source only touched (same content, newer) does not."""
    suffix = str(sysconfig.get_config_var("EXT_SUFFIX"))
    ok = _which(compiled_src)
    assert ok["build"] == "compiled" and ok["warnings"] == []
    assert all(str(f).endswith(suffix) for f in ok["files"])  # type: ignore[attr-defined]
    forced = _which(compiled_src, COBOT3D_PURE="1")
    assert forced["build"] == "pure" and forced["reason"] == "COBOT3D_PURE is set"
    assert all(str(f).endswith(".py") for f in forced["files"])  # type: ignore[attr-defined]
    assert forced["warnings"] == []

    hint = (
        ": running pure Python; `make fast` (python -m cobot3d._build) rebuilds, `make "
        "pure` removes the compiled build, COBOT3D_PURE=1 runs pure Python without this "
        "warning"
    )
    # a compiled module edited; a module the compiled ones import edited (mypyc copies
    # its Final constants: paths/base.py's MAX_LENGTH_M into paths/shapes); an extension
    # module removed (an incomplete build)
    for edit, why in (
        ("cobot3d/sim/plant.py", "cobot3d/sim/plant.py changed after the compiled build"),
        ("cobot3d/paths/base.py", "cobot3d/paths/base.py changed after the compiled build"),
        (
            "cobot3d/types" + suffix,
            "the compiled build is incomplete (cobot3d/types.py is not compiled)",
        ),
    ):
        copy = tmp_path / edit.replace("/", "_") / "src"
        shutil.copytree(compiled_src, copy)
        target = copy / edit
        if edit.endswith(".py"):
            text = target.read_text()
            target.write_text(text)  # the same content, a newer file: still compiled
            assert _which(copy)["build"] == "compiled"
            target.write_text(text + "\n# edited after the build\n")
        else:
            target.unlink()
        stale = _which(copy)
        assert stale["build"] == "pure", edit
        assert all(str(f).endswith(".py") for f in stale["files"])  # type: ignore[attr-defined]
        assert stale["warnings"] == [["StaleBuildWarning", f"cobot3d: {why}{hint}"]]
        assert not _build.up_to_date(copy)
    assert _build.up_to_date(compiled_src)
    assert "cobot3d/paths/base.py" in _build.dependencies(compiled_src)


def test_ensure_skips_without_the_tools_and_builds_with_them(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``make demo`` / ``make test`` run ``ensure``: without a C compiler it says so and
    succeeds (pure Python runs); with the tools and no build it builds; a failing build
    is an error."""
    monkeypatch.delenv("COBOT3D_TEST_BUILD", raising=False)
    monkeypatch.setattr(_build.shutil, "which", lambda name: None)
    assert _build.missing_tools() == "no C compiler (cc or gcc) on PATH"
    assert _build.main(["ensure", "--target", str(tmp_path)]) == 0
    assert "compiled build skipped: cannot build here (no C compiler" in capsys.readouterr().out
    assert _build.main(["ensure", "--strict", "--target", str(tmp_path)]) == 1
    monkeypatch.setattr(_build.shutil, "which", lambda name: "/usr/bin/" + name)
    real = _build.sysconfig.get_paths
    monkeypatch.setattr(
        _build.sysconfig, "get_paths", lambda: {**real(), "include": str(tmp_path / "none")}
    )
    assert (_build.missing_tools() or "").startswith("no Python headers")
    monkeypatch.setattr(_build.sysconfig, "get_paths", real)
    monkeypatch.setattr(_build, "_mypy_version", lambda: "2.4.1")
    assert _build.missing_tools() == "mypy 2.4.1 is older than 2.5"
    monkeypatch.setattr(_build, "_mypy_version", lambda: "2.5.0")
    if importlib.util.find_spec("mypyc") is not None:
        assert _build.missing_tools() is None
        calls: list[Path] = []

        def fail(src: Path, *, verbose: bool = False) -> list[Path]:
            calls.append(src)
            raise RuntimeError("the mypyc build failed (exit 1)")

        monkeypatch.setattr(_build, "build", fail)
        # reported, and pure Python runs (make demo goes on); an error when strict (CI)
        assert _build.main(["ensure", "--target", str(tmp_path)]) == 0
        err = capsys.readouterr().err
        assert "the mypyc build failed" in err and "pure Python runs" in err
        assert _build.main(["ensure", "--strict", "--target", str(tmp_path)]) == 1
        monkeypatch.setenv("COBOT3D_TEST_BUILD", "compiled")
        assert _build.main(["ensure", "--target", str(tmp_path)]) == 1
        assert calls == [tmp_path.resolve()] * 3


def test_simulations_and_their_parts_copy_and_pickle() -> None:
    """copy.deepcopy and pickle of every shipped scenario's simulation (its path, motors,
    person, …) and of a Reach, in the build under test (the compiled path classes and
    Reach are ``serializable`` for mypyc: without it they failed compiled)."""
    import copy
    import pickle

    from cobot3d import Robot
    from cobot3d.kinematics.reach import Reach
    from cobot3d.scenario import load_scenario

    for name in SCENARIOS:
        sim = load_scenario(name).simulation
        for twin in (copy.deepcopy(sim), pickle.loads(pickle.dumps(sim))):
            assert twin.path.length == sim.path.length, name
            assert twin.path.evaluate(0.3 * sim.path.length) == sim.path.evaluate(
                0.3 * sim.path.length
            ), name
    reach = Reach(Robot.prototype().params, 3.0, 0.02)
    for twin in (copy.deepcopy(reach), pickle.loads(pickle.dumps(reach))):
        assert (twin.L1, twin.L2, twin.elbow_margin, twin.axis_margin) == (
            reach.L1,
            reach.L2,
            reach.elbow_margin,
            reach.axis_margin,
        )
