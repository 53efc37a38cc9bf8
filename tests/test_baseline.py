"""Rotation copy's measures beside the method's (``--report``/``--plot``) and the figure drawn from them."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, shared

from mocap_retarget.cli import commands as cli
from mocap_retarget.cli.jobs import run_retarget
from mocap_retarget.measures.plot import (
    CURVES,
    NEGLIGIBLE,
    RATIO_STAT,
    method_ratio,
    report_figure,
)
from mocap_retarget.measures.report import CLIP_KEYS, MEASURED_KEYS, SOLVE_KEYS

WALK = "cmu_02_01_walk.bvh"
RUNS = {"scales": ["--scale", "legs=1.3", "--scale", "arms=0.9"], "target": ["--target", "cmu_12_01_walk.bvh"]}


def _retarget(tmp_path, name: str, args: list[str], method: str) -> dict:
    args = [str(shared(a)) if a.endswith(".bvh") else a for a in args]
    out, rep = tmp_path / f"{name}_{method}.bvh", tmp_path / f"{name}_{method}.json"
    assert cli.main(["retarget", str(shared(WALK)), "-o", str(out), *args, "--method", method, "--report", str(rep),
                     "--quiet"]) == 0
    return json.loads(rep.read_text())


@pytest.fixture(scope="module", params=list(RUNS))
def reports(request, tmp_path_factory):
    """(the distance method's report, ``--method copy``'s report) of the same run."""
    tmp = tmp_path_factory.mktemp("baseline")
    args = RUNS[request.param]
    return _retarget(tmp, request.param, args, "distance"), _retarget(tmp, request.param, args, "copy")


def test_baseline_is_the_copy_runs_measures(reports):
    ours, copy = reports
    base = ours["baseline"]
    assert base["method"] == "copy" and "baseline" not in copy
    assert set(base["per_frame"]) == set(MEASURED_KEYS) and not set(SOLVE_KEYS) & set(base["per_frame"])
    assert len(MEASURED_KEYS) >= 6
    for key in MEASURED_KEYS:
        np.testing.assert_array_equal(base["per_frame"][key], copy["per_frame"][key], err_msg=key)
        assert base["summary"][key] == copy["summary"][key], key
    for key in ("contacts", "planted_fraction"):
        assert base["summary"][key] == copy["summary"][key]
    # the method differs from copy (the comparison is not of a clip with itself)
    assert ours["summary"]["distance_error"]["mean"] < copy["summary"]["distance_error"]["mean"]


def test_no_baseline_unless_a_report_or_plot_asks(tmp_path):
    src = str(shared(WALK))
    report = run_retarget(src, str(tmp_path / "a.bvh"), scales={"legs": "1.3"})  # the batch runner's call
    assert "baseline" not in report
    assert cli.main(["retarget", src, "-o", str(tmp_path / "b.bvh"), "--scale", "legs=1.3", "--plot",
                     str(tmp_path / "b.png"), "--quiet"]) == 0
    assert (tmp_path / "b.png").read_bytes()[:4] == b"\x89PNG"


def _curve_axes(report):
    return [c for c in CURVES if c[0] in report["per_frame"]]


def test_figure_has_the_ratio_panel_and_both_curves(reports):
    ours, _ = reports
    base = ours["baseline"]
    fig = report_figure(ours)
    curves = _curve_axes(ours)
    assert len(fig.axes) == 1 + len(curves)
    ratio_ax, *curve_axes = fig.axes
    # the first panel: method / copy of each measured metric's mean, from 1 to the ratio
    rows = [key for key, _, _ in CURVES if key in base["summary"]]
    labels = [t.get_text() for t in ratio_ax.get_yticklabels()]
    assert labels == [k.replace("_", " ") for k in rows]
    bars = ratio_ax.patches
    assert len(bars) == len(rows)
    for key, bar in zip(rows, bars):
        m, c = np.mean(ours["per_frame"][key]), np.mean(base["per_frame"][key])
        assert ours["summary"][key][RATIO_STAT] == pytest.approx(m)
        assert base["summary"][key][RATIO_STAT] == pytest.approx(c)
        end = bar.get_x() + bar.get_width()
        assert bar.get_x() == 1.0
        if min(m, c) >= NEGLIGIBLE:
            assert end == pytest.approx(np.clip(m / c, 1e-3, 1e3), rel=1e-9), key
        elif max(m, c) < NEGLIGIBLE:  # rounding on both sides: equal
            assert end == 1.0, key
        else:  # one side is 0: the edge of the panel
            assert end == pytest.approx(1e-3 if m < c else 1e3, rel=1e-9), key  # (1 + (x - 1) rounds)
    assert 1.0 in [line.get_xdata()[0] for line in ratio_ax.lines]  # the 1.0 mark
    # every curve: the method's, and copy's over it (dashed, lighter) where copy has one
    for (key, _, _), ax in zip(curves, curve_axes):
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        y = np.asarray(ours["per_frame"][key])
        assert len(ax.lines) == (2 if key in base["per_frame"] else 1), key
        assert ax.lines[0].get_linestyle() == "-"
        assert f"median {np.median(y):.3g}" in texts[0], (key, texts)
        if key in base["per_frame"]:
            b = np.asarray(base["per_frame"][key])
            line = ax.lines[1]
            assert line.get_linestyle() == "--" and line.get_alpha() < 1, key
            assert texts[1].startswith("rotation copy") and f"median {np.median(b):.3g}" in texts[1], (key, texts)
            np.testing.assert_array_equal(line.get_ydata(), np.maximum(b, line.get_ydata().min())
                                          if ax.get_yscale() == "log" else b)


def test_report_without_a_baseline_still_plots(reports, tmp_path):
    old = {k: v for k, v in reports[0].items() if k != "baseline"}
    fig = report_figure(old)
    curves = _curve_axes(old)
    assert len(fig.axes) == len(curves) and all(len(ax.lines) == 1 for ax in fig.axes)
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert cli.main(["plot", str(tmp_path / "old.json"), "-o", str(tmp_path / "old.png")]) == 0
    assert (tmp_path / "old.png").read_bytes()[:4] == b"\x89PNG"


def test_a_broken_baseline_is_one_line_error(reports, tmp_path, capsys):
    bad = {**reports[0], "baseline": {"method": "copy", "per_frame": [1, 2]}}
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    assert cli.main(["plot", str(tmp_path / "bad.json"), "-o", str(tmp_path / "bad.png")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.json" in err[0] and "baseline" in err[0]
    assert not (tmp_path / "bad.png").exists()


def test_clip_values_of_the_baseline(reports):
    ours, copy = reports
    for key in CLIP_KEYS:
        assert ours["baseline"]["summary"][key]["clip"] == copy["summary"][key]["clip"]


def test_plot_leaves_pyplot_alone(reports, tmp_path):
    """The figure is a matplotlib.figure.Figure on its own canvas: no pyplot, rcParams untouched."""
    (tmp_path / "r.json").write_text(json.dumps(reports[0]))
    code = ("import json, sys, matplotlib; rc = dict(dict.items(matplotlib.rcParams)); "
            "from mocap_retarget.measures.plot import plot_report; "
            f"plot_report(json.load(open({str(tmp_path / 'r.json')!r})), {str(tmp_path / 'p.png')!r}); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
            "assert dict(dict.items(matplotlib.rcParams)) == rc, 'rcParams changed'; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_method_ratio():
    assert method_ratio(0.02, 0.04) == 0.5 and method_ratio(0.06, 0.03) == 2.0
    assert method_ratio(2.3e-13, 0.0) == 1.0 and method_ratio(0.0, 0.0) == 1.0  # rounding: equal
    assert method_ratio(1e-3, 0.0) == np.inf and method_ratio(1e-12, 1e-3) == 0.0
