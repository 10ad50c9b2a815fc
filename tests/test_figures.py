"""The run's figures (issue 8): equal 3-D scale, the thesis's error band and the on-path
threshold, reference lines behind the traces and named, δ on a log scale, the plane's axes
named by their directions in {B}, lock-ups shaded. Checked on the figures ``run_figures``
really draws: ``_save`` is wrapped to keep each figure before it is closed."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate
from cobot3d.viz import figures


@pytest.fixture(scope="module")
def run_64() -> Any:
    sc = load_scenario("thesis-6.4", {"run.duration_s": 6.0})
    return sc, simulate(sc.simulation, meta=sc.meta)


def _draw(
    monkeypatch: pytest.MonkeyPatch, fn: Any, *args: Any, write: bool = False, **kw: Any
) -> tuple[Any, dict]:
    """``fn(*args, **kw)`` and the figures it drew, by file stem; the PNGs are written
    only if ``write`` (rendering is most of the time, and not what is checked)."""
    kept: dict[str, Any] = {}
    save = figures._save

    def keep(fig: Any, path: Path, plt: Any) -> Path:
        kept[path.stem] = fig
        if write:
            return save(fig, path, plt)
        plt.close(fig)
        return path

    monkeypatch.setattr(figures, "_save", keep)
    return fn(*args, **kw), kept


@pytest.fixture(scope="module")
def drawn(run_64: Any, tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    _, result = run_64
    out = tmp_path_factory.mktemp("figs")
    with pytest.MonkeyPatch.context() as mp:
        files, kept = _draw(mp, figures.run_figures, result, out, write=True)
    return files, kept


def _labels(ax: Any) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_files_and_their_names(drawn):
    files, kept = drawn
    assert set(files) == {"path3d", "plane", "error", "steering", "iac", "consistency"}
    for name, f in files.items():
        assert f.name == f"{name}.png" and f.stat().st_size > 10_000
        assert name in kept


def test_path3d_has_equal_scale_on_all_axes(drawn):
    ax = drawn[1]["path3d"].axes[0]
    ranges = [np.ptp(lim) for lim in (ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d())]
    np.testing.assert_allclose(ranges, ranges[0], rtol=1e-9)
    box = ax.get_box_aspect()
    np.testing.assert_allclose(box / box[0], 1.0, rtol=1e-9)
    # the YZ circle (radius 100 mm) fits, with the X axis just as long
    assert 200.0 <= ranges[0] <= 230.0


def test_error_shows_the_thesis_band_threshold_and_operator_start(drawn):
    ax = drawn[1]["error"].axes[0]
    labels = _labels(ax)
    band = [p for p in ax.patches if "error band" in str(p.get_label())]
    assert len(band) == 1  # thesis-6.4 reports 3–11 mm
    y = band[0].get_path().vertices[:, 1]
    trans = band[0].get_transform()
    ys = ax.transData.inverted().transform(trans.transform(np.c_[np.zeros_like(y), y]))[:, 1]
    np.testing.assert_allclose([ys.min(), ys.max()], [3.0, 11.0], atol=1e-6)
    lines = {str(ln.get_label()): ln for ln in ax.get_lines()}
    thr = next(ln for k, ln in lines.items() if k.startswith("on-path threshold"))
    np.testing.assert_allclose(thr.get_ydata(), 11.0)
    assert thr.get_linestyle() == "--" and thr.get_zorder() < lines["error"].get_zorder()
    start = next(ln for k, ln in lines.items() if k.startswith("operator starts"))
    np.testing.assert_allclose(start.get_xdata(), 4.0)
    assert any("3–11 mm" in s for s in labels)
    assert any(s.startswith("on-path threshold 11 mm") for s in labels)
    assert any(s.startswith("operator starts") for s in labels)


def test_error_without_a_band_uses_the_5_mm_threshold(run_64, tmp_path, monkeypatch):
    _, result = run_64
    log = dataclasses.replace(result.log, meta={**result.log.meta, "thesis": {}})
    _, kept = _draw(
        monkeypatch, figures.run_figures, dataclasses.replace(result, log=log), tmp_path
    )
    ax = kept["error"].axes[0]
    assert not [p for p in ax.patches if "error band" in str(p.get_label())]
    assert any(s.startswith("on-path threshold 5 mm") for s in _labels(ax))


def test_reference_lines_are_behind_dashed_and_named(drawn):
    ax = drawn[1]["iac"].axes[0]
    lines = {str(ln.get_label()): ln for ln in ax.get_lines()}
    ref = next(ln for k, ln in lines.items() if k.startswith("i_ac = −1"))
    assert ref.get_linestyle() == "--"
    assert ref.get_zorder() < min(lines["commanded"].get_zorder(), lines["measured"].get_zorder())
    assert ref.get_linewidth() < lines["commanded"].get_linewidth()
    assert any(s.startswith("i_ac = −1") for s in _labels(ax))


def test_consistency_is_on_a_log_scale_with_the_rounding_level(drawn):
    axes = drawn[1]["consistency"].axes
    assert len(axes) == 2
    for ax in axes:
        assert ax.get_yscale() == "log"
        assert any(s.startswith("rounding level") for s in _labels(ax))
        cmd = next(ln for ln in ax.get_lines() if ln.get_label() == "commanded")
        y = np.asarray(cmd.get_ydata())
        # the commanded steering is consistent to rounding: it reads as ~1e-16, a line
        # above the floor, not a band reaching down to it
        assert y.min() >= figures._FLOOR and np.mean(y == figures._FLOOR) < 0.01
        assert 1e-17 < np.median(y) < 1e-14 and y.max() < 1e-13
        assert np.ptp(np.log10(y[y.size // 2 :])) < 2.0
    sigma_c = [ln for ln in axes[1].get_lines() if str(ln.get_label()).startswith("σ_c")]
    assert len(sigma_c) == 1 and sigma_c[0].get_zorder() == 1


def test_plane_axes_name_their_directions_in_B(drawn):
    ax = drawn[1]["plane"].axes[0]
    # thesis-6.4's circle lies in the YZ plane (normal X)
    assert ax.get_xlabel() == "u = (0.00, 1.00, 0.00) in {B} (mm)"
    assert ax.get_ylabel() == "v = (0.00, 0.00, 1.00) in {B} (mm)"


def test_plane_basis_is_orthonormal_and_spans_a_tilted_plane():
    s = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    n = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
    a = np.cross(n, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    pts = 50 * np.outer(np.cos(s), a) + 50 * np.outer(np.sin(s), b) + [200.0, 0.0, 400.0]
    c, u, v = figures._plane_basis(pts)
    np.testing.assert_allclose(c, [200.0, 0.0, 400.0], atol=1e-9)
    np.testing.assert_allclose([u @ u, v @ v, u @ v, u @ n, v @ n], [1, 1, 0, 0, 0], atol=1e-9)


def test_envelope_keeps_peaks_and_floors_zeros():
    t = np.arange(8000) * 1e-3
    y = np.zeros(8000)
    y[4321] = -3e-3  # a single-sample spike survives, whatever the window
    te, ye, span = figures._envelope(t, y)
    assert te.size <= figures._ENVELOPE_POINTS and span == pytest.approx(0.01)
    assert ye.max() == pytest.approx(3e-3) and ye.min() == figures._FLOOR


def test_a_lock_up_is_shaded_in_the_force_figure(tmp_path, monkeypatch):
    sc = load_scenario("dynamic-circle", {"run.duration_s": 2.6})
    result = simulate(sc.simulation, meta=sc.meta)
    sigma = result.log["sigma_min_estimate"]
    assert np.any(sigma > 0.01)  # the run locks up near 2.2 s
    files, kept = _draw(monkeypatch, figures.run_figures, result, tmp_path)
    assert "force" in files
    ax = kept["force"].axes[0]
    shaded = [c for c in ax.collections if str(c.get_label()).startswith("wheels inconsistent")]
    assert len(shaded) == 1 and shaded[0].get_zorder() < 1
    assert any("σ_c = 0.01" in s for s in _labels(ax))


def test_drift_figure_is_on_a_log_scale(run_64, tmp_path, monkeypatch):
    _, result = run_64
    path, kept = _draw(monkeypatch, figures.drift_figure, result, result, tmp_path, write=True)
    assert path == tmp_path / "drift.png" and path.stat().st_size > 10_000
    axes = kept["drift"].axes
    assert axes[0].get_yscale() == "log"
    assert any(s.startswith("rounding level") for s in _labels(axes[0]))
    assert any(s.startswith("i_ac = −1") for s in _labels(axes[1]))
