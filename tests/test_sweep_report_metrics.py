"""The metric names of a sweep file's ``[report]`` are checked when it is read (a
new-user review: ``metrics = ["no.such"]`` ran and wrote an empty Sensitivity section;
``metric = "no.such"`` was silently ignored)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from cobot3d.errors import ConfigError
from cobot3d.sweep.report import DEFAULT_METRICS, metric_names
from cobot3d.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]

HEAD = """name = "tiny"
base = "thesis-6.3"
design = "lhs"
samples = 2
seed = 3
[set]
run.duration_s = 1.5
operator.start_s = 0.2
[vary]
operator.speed_mm_per_s = {uniform = [60.0, 140.0]}
[report]
"""


def _write(tmp_path: Path, report: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(HEAD + report, encoding="utf-8")
    return p


def _cobot3d(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cobot3d", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_known_names_are_the_numeric_columns_of_real_runs_in_both_engines():
    """metric_names() (from run_metrics on a synthetic log) holds every numeric metric
    column a batched and a scalar run of thesis-6.3 make, and no text column."""
    from cobot3d.sweep.engine import run_chunk
    from cobot3d.sweep.resolve import run_key

    over = {"run.duration_s": 1.5, "operator.start_s": 0.2}
    key = run_key("thesis-6.3", over)
    known = metric_names()
    for engine in ("auto", "scalar"):
        (row,) = run_chunk("thesis-6.3", [(0, key, over)], engine=engine)
        assert row["error"] is None
        assert row["engine"] == ("batch" if engine == "auto" else "scalar")
        numeric = {
            k
            for k, v in row.items()
            if isinstance(v, int | float)
            and not k.startswith("in.")
            and k != "run_index"
            and math.isfinite(v)
        }
        assert numeric - known == set(), engine
        assert {"error_mm.max", "steering_true.sigma_min_max", "events.JOINT_LIMIT"} <= numeric
    assert not {"name", "controller", "io", "error_source"} & known
    assert {"error_after_convergence_mm.p95", "t_reach_s.5mm", "by_mode.LOCK.rows"} <= known


def test_the_default_metrics_are_known():
    assert set(DEFAULT_METRICS) <= metric_names()


@pytest.mark.parametrize(
    "path",
    ["thesis-6.3-sensitivity", ROOT / "sweeps" / "thesis-6.3-sensitivity.toml"],
    ids=["shipped", "repo"],
)
def test_the_shipped_sensitivity_sweep_names_only_known_metrics(path):
    spec = load_sweep(path)
    assert set(spec.report["metrics"]) <= metric_names()
    assert spec.report["metric"] in metric_names()


@pytest.mark.parametrize(
    ("report", "match"),
    [
        ('metrics = ["error_mm.max", "no.such"]\n', r"s\.toml:12: report\.metrics = 'no\.such'"),
        (
            'metrics = [\n  "error_mm.max",\n  "no.such",\n]\n',
            r"s\.toml:14: report\.metrics = 'no\.such'",
        ),
        (
            'metric = "no.such"\nband_mm = [0.0, 20.0]\n',
            r"s\.toml:12: report\.metric = 'no\.such'",
        ),
    ],
    ids=["metrics", "metrics-multiline", "metric"],
)
def test_an_unknown_report_metric_is_one_line_naming_file_line_key_and_value(
    tmp_path, report, match
):
    with pytest.raises(ConfigError, match=match) as exc:
        load_sweep(_write(tmp_path, report))
    msg = str(exc.value)
    assert "\n" not in msg
    assert "not a metric of a run" in msg and "error_mm.final" in msg  # a few known ones


def test_a_near_miss_suggests_the_closest_known_metric(tmp_path):
    with pytest.raises(ConfigError, match=r"did you mean 'error_after_convergence_mm\.max'\?"):
        load_sweep(_write(tmp_path, 'metrics = ["error_after_convergence.max"]\n'))


@pytest.mark.parametrize(
    ("report", "match"),
    [
        ('metric = "error_mm.max"\n', r"s\.toml:12: report\.metric: needs report\.band_mm"),
        ("band_mm = [0.0, 20.0]\n", r"s\.toml:12: report\.band_mm: needs report\.metric"),
        (
            'metric = "error_mm.max"\nband_mm = [20.0, 0.0]\n',
            r"s\.toml:13: report\.band_mm = \[20\.0, 0\.0\]: needs lo < hi",
        ),
        ('metrics = "error_mm.max"\n', r"report\.metrics: must be a list of names"),
        ('metricz = ["error_mm.max"]\n', r"report\.metricz: unknown key"),
    ],
)
def test_metric_and_band_come_together_and_other_report_keys_are_refused(tmp_path, report, match):
    with pytest.raises(ConfigError, match=match):
        load_sweep(_write(tmp_path, report))


def test_the_cli_refuses_an_unknown_metric_with_exit_2_and_writes_nothing(tmp_path):
    _write(tmp_path, 'metrics = ["no.such"]\n', "badmetrics.toml")
    r = _cobot3d("sweep", "badmetrics.toml", "--out", "o", "--workers", "0", cwd=tmp_path)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1
    assert "badmetrics.toml:12: report.metrics = 'no.such'" in lines[0]
    assert not (tmp_path / "o").exists()


def test_a_good_band_metric_is_ranked_and_explained_even_when_metrics_omits_it(tmp_path):
    _write(
        tmp_path,
        'metrics = ["error_mm.final"]\nmetric = "error_mm.max"\nband_mm = [0.0, 20.0]\n',
        "good.toml",
    )
    r = _cobot3d("sweep", "good.toml", "--out", "o", "--workers", "0", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    assert "### `error_mm.final`" in report
    assert "### `error_mm.max`" in report  # ranked: the band's metric
    assert "## What explains 0–20 mm" in report


def test_a_known_metric_no_run_has_gets_a_section_saying_so(tmp_path):
    import pyarrow as pa

    from cobot3d.sweep.report import write_report

    spec = load_sweep(
        _write(tmp_path, 'metrics = ["error_mm.max", "by_mode.LOCK.rows"]\n', "s.toml")
    )
    table = pa.Table.from_pylist(
        [
            {
                "run_index": i,
                "run_key": f"k{i}",
                "in.operator.speed_mm_per_s": 60.0 + 10 * i,
                "engine": "batch",
                "engine_note": None,
                "error": None,
                "error_mm.max": 10.0 + i,
            }
            for i in range(4)
        ]
    )
    report = write_report(spec, table, tmp_path).read_text(encoding="utf-8")
    assert "### `error_mm.max` (10 … 13)" in report
    assert "### `by_mode.LOCK.rows` (no values)" in report
