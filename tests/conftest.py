import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from cobot3d import Robot

ROOT = Path(__file__).resolve().parents[1]

# Property tests: reproducible *and* exploring (STYLE.md rule 8). The seed changes with the
# code (a hash of the sources) and is printed in the header, so
# a CI failure replays with `pytest --hypothesis-seed=N`; no example database, so a run
# depends on the seed alone.
settings.register_profile(
    "default",
    derandomize=False,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.load_profile("default")


def _code_seed() -> int:
    """A hash of the package's and the tests' sources: it changes with the code (so the
    property tests explore new examples as the code changes) and is known before a commit
    (so the seed CI will use can be run first)."""
    h = hashlib.sha256()
    for p in sorted((ROOT / "src").rglob("*.py")) + sorted((ROOT / "tests").rglob("*.py")):
        h.update(p.relative_to(ROOT).as_posix().encode())
        h.update(p.read_bytes())
    return int(h.hexdigest()[:8], 16)


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("hypothesis_seed", None) is None:
        config.option.hypothesis_seed = str(_code_seed())


def _build_in_force() -> tuple[int, str]:
    """How many of the compiled build's modules the imported cobot3d uses, and where."""
    import cobot3d
    from cobot3d import _build

    compiled, _ = _build.status()
    return (len(compiled) if cobot3d.BUILD == "compiled" else 0), str(_build.SRC)


def pytest_report_header(config: pytest.Config) -> list[str]:
    import cobot3d._select

    seed = config.getoption("hypothesis_seed", None)
    n, src = _build_in_force()
    build = (
        f"compiled ({n} modules) in {src}"
        if n
        else f"pure Python in {src} ({cobot3d._select.REASON})"
    )
    return [
        f"hypothesis seed: {seed} (from the code; replay with --hypothesis-seed={seed})",
        f"cobot3d under test: {build}",
    ]


@pytest.hookimpl(trylast=True)
def pytest_sessionstart(session: pytest.Session) -> None:
    # COBOT3D_TEST_BUILD=compiled (.ci/run, `make test-compiled`) or =pure (`make
    # test-pure`): the suite must then really run against that build, not silently
    # against the other
    want = os.environ.get("COBOT3D_TEST_BUILD")
    if want in ("compiled", "pure"):
        from cobot3d import _build

        n, src = _build_in_force()
        if (want == "compiled") != (n == len(_build.MODULES)) or (want == "pure" and n):
            pytest.exit(
                f"COBOT3D_TEST_BUILD={want}, but {n} of {len(_build.MODULES)} modules "
                f"are compiled in {src}",
                returncode=4,
            )


REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "reference-vectors.json"


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.prototype()


@pytest.fixture(scope="session")
def reference() -> dict:
    return json.loads(REFERENCE.read_text())


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
