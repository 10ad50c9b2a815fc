"""Rooms import one way (STYLE.md rule 1); the public API is documented."""

import importlib
import inspect
import json
import subprocess
import sys

import pytest

from helpers import docstring

ROOMS = {  # module -> packages it must not pull in
    "cobot3d": ["numpy", "matplotlib", "pydantic", "typer", "cobot3d.robot", "mujoco"],
    "cobot3d.params": ["numpy", "cobot3d.kinematics", "pydantic"],
    "cobot3d.kinematics.joint": ["cobot3d.steering", "cobot3d.robot", "matplotlib", "pydantic"],
    "cobot3d.kinematics.chain": ["numpy", "cobot3d.steering", "cobot3d.robot", "matplotlib"],
    "cobot3d.steering": ["cobot3d.robot", "cobot3d.cli", "matplotlib", "pydantic"],
    "cobot3d.robot": ["cobot3d.cli", "matplotlib", "typer", "pydantic"],
    "cobot3d.dynamics": [
        "cobot3d.paths",
        "cobot3d.control",
        "cobot3d.sim",
        "matplotlib",
        "pydantic",
    ],
    "cobot3d.paths": ["cobot3d.control", "cobot3d.sim", "cobot3d.cli", "matplotlib", "pydantic"],
    "cobot3d.control": [
        "cobot3d.sim",
        "cobot3d.record",
        "cobot3d.viz",
        "cobot3d.cli",
        "matplotlib",
        "pydantic",
    ],
    "cobot3d.types": ["numpy", "cobot3d.robot", "cobot3d.sim", "cobot3d.hw", "cobot3d.record"],
    "cobot3d.runlog": ["cobot3d.sim", "cobot3d.hw", "cobot3d.runtime", "cobot3d.record", "pyarrow"],
    "cobot3d.estimation": [
        "cobot3d.control",
        "cobot3d.step",
        "cobot3d.hw",
        "cobot3d.sim",
        "cobot3d.runtime",
        "cobot3d.record",
    ],
    "cobot3d.step": [
        "numpy",
        "cobot3d.hw",
        "cobot3d.sim",
        "cobot3d.runtime",
        "cobot3d.record",
        "cobot3d.cli",
    ],
    "cobot3d.hw": ["numpy", "cobot3d.sim", "cobot3d.runtime", "cobot3d.record", "cobot3d.cli"],
    "cobot3d.hw.udp": ["numpy", "cobot3d.sim", "cobot3d.runtime", "cobot3d.record", "cobot3d.cli"],
    "cobot3d.hw.server": ["numpy", "cobot3d.sim", "cobot3d.runtime", "cobot3d.record"],
    "cobot3d.hw.sim": ["numpy", "cobot3d.sim", "cobot3d.runtime", "cobot3d.record", "cobot3d.cli"],
    "cobot3d.runtime": ["numpy", "cobot3d.sim", "cobot3d.record", "cobot3d.cli", "cobot3d.viz"],
    "cobot3d.safety": ["numpy", "cobot3d.robot", "cobot3d.steering", "cobot3d.hw"],
    "cobot3d.sim": ["cobot3d.record", "cobot3d.viz", "cobot3d.cli", "matplotlib", "pydantic"],
    "cobot3d.record": ["cobot3d.viz", "cobot3d.cli", "matplotlib"],
    "cobot3d.viz": ["cobot3d.cli", "matplotlib"],
    "cobot3d.cli": ["matplotlib", "numpy", "pydantic", "viser"],
    # the MuJoCo check: mujoco only inside the functions that need it
    "cobot3d.physics": ["mujoco", "cobot3d.cli", "cobot3d.record", "cobot3d.viz", "matplotlib"],
    "cobot3d.kinematics.poses": ["numpy", "viser", "cobot3d.steering", "cobot3d.robot"],
    "cobot3d.view.sources": ["viser", "numpy", "matplotlib", "cobot3d.cli"],
    "cobot3d.view.human": ["viser", "numpy", "cobot3d.cli"],
    # sweeps: Dask only inside the driver's functions (the `sweep` extra)
    "cobot3d.sweep": ["dask", "distributed", "cobot3d.cli", "matplotlib"],
}


@pytest.mark.parametrize("module", sorted(ROOMS))
def test_room_does_not_import_later_rooms(module):
    code = f"import json, sys; import {module}; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    loaded = set(json.loads(out))
    for banned in ROOMS[module]:
        assert not any(m == banned or m.startswith(banned + ".") for m in loaded), (
            f"import {module} pulled in {banned}"
        )


PUBLIC = [
    "cobot3d",
    "cobot3d.steering",
    "cobot3d.kinematics.joint",
    "cobot3d.kinematics.chain",
    "cobot3d.kinematics.sphere",
    "cobot3d.kinematics.coupling",
    "cobot3d.kinematics.transforms",
    "cobot3d.robot",
    "cobot3d.params",
    "cobot3d.errors",
    "cobot3d.dynamics",
    "cobot3d.paths",
    "cobot3d.control",
    "cobot3d.sim",
    "cobot3d.record",
    "cobot3d.viz",
    "cobot3d.scenario",
    "cobot3d.types",
    "cobot3d.safety",
    "cobot3d.runlog",
    "cobot3d.step",
    "cobot3d.estimation",
    "cobot3d.steering.motion",
    "cobot3d.hw",
    "cobot3d.hw.base",
    "cobot3d.hw.sim",
    "cobot3d.hw.protocol",
    "cobot3d.hw.udp",
    "cobot3d.hw.server",
    "cobot3d.runtime",
    "cobot3d.runtime.clock",
    "cobot3d.runtime.loop",
    "cobot3d.runtime.rt",
    "cobot3d.runtime.watchdog",
    "cobot3d.runtime.telemetry",
    "cobot3d.sim.plants",
    "cobot3d.sim.human",
    "cobot3d.record.stream",
    "cobot3d.record.ring",
    "cobot3d.record.exports",
    "cobot3d.cli.run",
]


@pytest.mark.parametrize("module", PUBLIC)
def test_every_public_name_exists_and_is_documented(module):
    mod = importlib.import_module(module)
    assert docstring(mod), f"{module} has no docstring"
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert docstring(obj), f"{module}.{name} has no docstring"
        if inspect.isclass(obj):
            for meth_name, meth in vars(obj).items():
                if inspect.isfunction(meth) and not meth_name.startswith("_"):
                    assert meth.__doc__, f"{module}.{name}.{meth_name} has no docstring"


def _callables(module):
    mod = importlib.import_module(module)
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj):
            yield f"{module}.{name}", obj
        elif inspect.isclass(obj) and not getattr(obj, "_is_protocol", False):
            # (a Protocol's __init__ is typing's placeholder, not the project's)
            for meth_name, meth in vars(obj).items():
                if inspect.isfunction(meth) and (
                    not meth_name.startswith("_") or meth_name == "__init__"
                ):
                    yield f"{module}.{name}.{meth_name}", meth


@pytest.mark.parametrize("module", PUBLIC)
def test_no_public_callable_swallows_unknown_keywords(module):
    """A misspelt keyword (``brnach="home"``) must be an error, never silently ignored:
    no public function or method takes ``**kwargs`` (python-control's meta-test)."""
    for qual, fn in _callables(module):
        kinds = {p.kind for p in inspect.signature(fn).parameters.values()}
        assert inspect.Parameter.VAR_KEYWORD not in kinds, f"{qual} takes **kwargs"


def test_the_meta_test_would_catch_kwargs():
    def sloppy(x, **options):
        return x

    kinds = {p.kind for p in inspect.signature(sloppy).parameters.values()}
    assert inspect.Parameter.VAR_KEYWORD in kinds


def test_missing_matplotlib_extra_is_a_clear_error(monkeypatch):
    from cobot3d import Cobot3dError
    from cobot3d.viz import figures

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if not installed
    with pytest.raises(Cobot3dError, match=r"pip install 'cobot3d\[plot\]'"):
        figures._plt()
