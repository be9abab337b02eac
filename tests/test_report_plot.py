"""The report's plot (issue 28): one colour per estimator, one line style per
sampler, peers in grey, the lower envelope and the winner, the legends
inside the figure; the auto and adaptive curves in colours of their own,
outside the envelope, the adaptive renders' targets drawn.  Reports are
built by hand in the runner's shape: no rendering."""

import math

import numpy as np
import pytest
from matplotlib.text import Text

from clrender.report import output

# The shadowed grid scene's estimators (docs/report.md): passes in 20 s and
# final relMSE with the Sobol sampler.
GRID = [("area", 106, 5.36e-4), ("area_solidAngle", 57, 7.45e-4), ("controlVariates", 91, 4.88e-4),
        ("controlVariates_solidAngle", 52, 8.32e-4), ("controlVariates_auto", 91, 2.39e-3),
        ("controlVariates_auto_solidAngle", 53, 2.83e-3), ("ratio", 91, 4.82e-4),
        ("ratio_solidAngle", 53, 7.60e-4)]


def _checks(last):
    """Passes 1 .. 10, then about 10 % apart, ending at `last` (the runner's)."""
    passes = list(range(1, min(last, 10) + 1))
    while passes[-1] < last:
        passes.append(min(last, max(passes[-1] + 1, math.ceil(1.1 * passes[-1]))))
    return passes


def _entry(name, passes, relmse, sampler, light, budget, rng, slope=-1.0):
    per_pass = budget / passes
    records = []
    for n in _checks(passes):
        t = n * per_pass
        wobble = math.exp(rng.normal(0.0, 0.08))
        rel = relmse * (t / budget) ** slope * wobble
        records.append({"passes": n, "seconds": t, "relmse": rel, "rmse": 1.1 * math.sqrt(rel),
                        "p99": 3.4 * math.sqrt(rel) * wobble})
    method = name.split("_")[0]
    last = records[-1]
    return {"name": name, "description": name,
            "overrides": {"renderer.method": method, "renderer.sampler": sampler,
                          "renderer.lightSampling": light},
            "records": records,
            "final": {k: last[k] for k in output.COLUMNS},
            "efficiency": 1.0 / (last["relmse"] * last["seconds"])}


def _auto_entry(name, sampler, budget, rng, chosen="ratio, visSamples 4", pilot=0.6):
    """An auto curve: better than every GRID estimator, its records' times
    starting after its pilot."""
    entry = _entry(name, 95, 2.0e-4, sampler, "area", budget - pilot, rng)
    for rec in entry["records"]:
        rec["seconds"] += pilot
    entry["final"]["seconds"] += pilot
    entry.update(kind="auto", chosen=chosen, label=f"{name} ({chosen})", pilot_seconds=pilot,
                 efficiency=1.0 / (entry["final"]["relmse"] * entry["final"]["seconds"]))
    return entry


def _adaptive_entry(name, sampler, rng, targets=(4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)):
    """An adaptive curve: one render per target, landing within 1.5x of it."""
    records = []
    for target in targets:
        rel = target * math.exp(rng.normal(0.0, 0.2))
        records.append({"passes": round(0.05 / target), "seconds": 0.004 / target, "relmse": rel,
                        "rmse": 1.1 * math.sqrt(rel), "p99": 3.4 * math.sqrt(rel), "target": target,
                        "chosen": "ratio, visSamples 4"})
    last = records[-1]
    return {"name": name, "kind": "adaptive", "description": name, "chosen": "method auto",
            "label": f"{name} (auto: ratio, visSamples 4)",
            "overrides": {"renderer.method": "auto", "renderer.sampler": sampler,
                          "renderer.lightSampling": "area", "renderer.adaptive": True},
            "records": records, "final": {k: last[k] for k in output.COLUMNS},
            "efficiency": 1.0 / (last["relmse"] * last["seconds"])}


def make_report(estimators=GRID, samplers=("sobol", "independent"), peers=True, budget=20.0, seed=3,
                automatic=False):
    """A report of len(estimators) x len(samplers) entries (the first
    sampler keeps the plain name, as estimators.plan_for names them), with
    Mitsuba-like peer curves; `automatic`: an auto and an adaptive curve per
    sampler after them, as the runner lists them."""
    rng = np.random.default_rng(seed)
    entries = []
    for name, passes, relmse in estimators:
        for i, sampler in enumerate(samplers):
            light = "solidAngle" if "_solidAngle" in name else "area"
            worse = 1.0 + 0.35 * i                      # independent: a little worse
            slope = -1.15 if sampler == "sobol" else -1.0
            entries.append(_entry(name if i == 0 else f"{name}_{sampler}", passes, relmse * worse,
                                  sampler, light, budget, rng, slope))
    if automatic:
        suffixes = ["" if i == 0 else f"_{sampler}" for i, sampler in enumerate(samplers)]
        entries += [_auto_entry("auto" + x, sampler, budget, rng) for x, sampler in zip(suffixes, samplers)]
        entries += [_adaptive_entry("adaptive" + x, sampler, rng) for x, sampler in zip(suffixes, samplers)]
    report = {"scene": "shared/tinyrender/a4/grid/tinyrender/grid_area.toml", "budget_seconds": budget,
              "reference": {"kind": "long render", "noise_floor_relmse": 5.1e-5},
              "target_relmse": entries[0]["records"][-1]["relmse"], "baseline": "area",
              "estimators": entries, "peers": {}}
    if peers:
        for k, sampler in enumerate(("independent", "stratified", "multijitter", "ldsampler",
                                     "orthogonal")):
            report["peers"][f"mitsuba {sampler}"] = [
                (0.05 * spp * (1 + 0.1 * k), 0.06 / spp ** (1.0 + 0.04 * k)) for spp in (1, 4, 16, 64, 256)]
    return report


def _curves(fig, gid):
    return [line for ax in fig.axes for line in ax.get_lines() if line.get_gid() == gid]


def _assert_readable(report):
    fig = output.plot_figure(report)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    names = [e["name"] for e in report["estimators"]]
    peers = list(report["peers"])
    relmse_ax = fig.axes[0]

    # One curve per estimator in every panel, one per peer in the relMSE panel.
    for ax in fig.axes:
        drawn = [line.get_label() for line in ax.get_lines() if line.get_gid() == "estimator"]
        assert drawn == names
    assert [line.get_label() for line in relmse_ax.get_lines() if line.get_gid() == "peer"] == peers

    # No two curves of a panel share colour and line style.
    curves = [line for line in relmse_ax.get_lines() if line.get_gid() in ("estimator", "peer")]
    looks = [(line.get_color(), line.get_linestyle()) for line in curves]
    assert len(set(looks)) == len(looks)

    # One colour per estimator (the name without its sampler), one line
    # style per sampler, Sobol solid and independent dashed; peers grey,
    # and no estimator grey.
    by_name = {line.get_label(): line for line in curves}
    colour_of, style_of = {}, {}
    for e in report["estimators"]:
        base, sampler, _ = output.curve_parts(e)
        line = by_name[e["name"]]
        assert colour_of.setdefault(base, line.get_color()) == line.get_color()
        assert style_of.setdefault(sampler, line.get_linestyle()) == line.get_linestyle()
        r, g, b = line.get_color()[1:3], line.get_color()[3:5], line.get_color()[5:7]
        assert not (r == g == b), e["name"]
    assert len(set(colour_of.values())) == len(colour_of)
    assert style_of.get("sobol", "-") == "-" and style_of.get("independent", "--") == "--"
    for name in peers:
        c = by_name[name].get_color()
        assert c[1:3] == c[3:5] == c[5:7], name

    # The lower envelope of the fixed estimators, drawn faintly beneath the
    # curves where all of them were measured: under (or on) every fixed
    # curve, on one of them at each time.
    (band,) = [line for line in relmse_ax.get_lines() if line.get_gid() == "envelope"]
    assert band.get_alpha() < 0.6 and band.get_zorder() < min(line.get_zorder() for line in curves)
    bt, bv = band.get_data()
    starts, ends = [], []
    gap = np.full(len(bt), np.inf)
    fixed = {e["name"] for e in report["estimators"] if e.get("kind", "fixed") == "fixed"}
    for line in curves:
        if line.get_gid() != "estimator" or line.get_label() not in fixed:
            continue
        t, v = line.get_data()
        starts.append(t[0])
        ends.append(t[-1])
        inside = (t >= bt[0]) & (t <= bt[-1])
        assert np.all(np.interp(np.log(t[inside]), np.log(bt), np.log(bv)) <= np.log(v[inside]) + 1e-9)
        gap = np.minimum(gap, np.abs(np.interp(np.log(bt), np.log(t), np.log(v)) - np.log(bv)))
    assert bt[0] == pytest.approx(max(starts)) and bt[-1] == pytest.approx(min(ends))
    assert np.all(gap < 1e-9)

    # The winner (the table's: highest efficiency) is named in the title.
    best = max(report["estimators"], key=lambda e: e["efficiency"])
    assert output.winner(report) is best
    title = fig.get_suptitle()
    assert f"winner at the end of the runs ({report['budget_seconds']:g} s budget each): {best['name']} (" in title

    # The legends: estimators, samplers, peers, guides; each inside the
    # figure and clear of every panel (tick labels included).
    titles = [leg.get_title().get_text() for leg in fig.legends]
    assert titles == (["estimator (colour)", "sampler (line)"] + (["peer (grey)"] if peers else [])
                      + ["guide"])
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert set(peers) <= set(labels)
    # Each estimator by its name; auto and adaptive with what they chose.
    assert all(name in labels or any(t.startswith(f"{name} (") for t in labels) for name in colour_of)
    figbox = fig.bbox
    for leg in fig.legends:
        box = leg.get_window_extent(renderer)
        assert figbox.x0 <= box.x0 and box.x1 <= figbox.x1 and figbox.y0 <= box.y0 and box.y1 <= figbox.y1
        for ax in fig.axes:
            assert not box.overlaps(ax.get_tightbbox(renderer)), leg.get_title().get_text()
    boxes = [leg.get_window_extent(renderer) for leg in fig.legends]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    (title_text,) = [t for t in fig.findobj(Text) if t.get_text() == title]
    title_box = title_text.get_window_extent(renderer)
    assert figbox.x0 <= title_box.x0 and title_box.x1 <= figbox.x1 and title_box.y1 <= figbox.y1
    return fig


def test_sixteen_estimators_and_peers_read_apart():
    report = make_report()
    assert len(report["estimators"]) == 16
    _assert_readable(report)


def test_new_names_take_new_colours():
    """Adaptive and `auto` variants (names the scheme has not seen) and a
    third sampler: 13 estimators x 3 samplers, no peers."""
    more = GRID + [("area_adaptive", 100, 5.0e-4), ("area_solidAngle_adaptive", 55, 7.0e-4),
                   ("controlVariates_adaptive", 90, 4.7e-4), ("ratio_auto", 90, 4.6e-4),
                   ("ratio_auto_solidAngle", 52, 7.2e-4)]
    report = make_report(more, samplers=("sobol", "independent", "halton"), peers=False)
    assert len(report["estimators"]) == 39
    fig = _assert_readable(report)
    assert "peer (grey)" not in [leg.get_title().get_text() for leg in fig.legends]


def test_long_names_wrap_the_legends_into_rows():
    """24 long names: the legends take more rows of the strip, the figure
    grows, nothing leaves it."""
    long = [(f"controlVariates_auto_solidAngle_adaptive_variant{i}", 50 + i, 1e-3) for i in range(24)]
    fig = _assert_readable(make_report(long))
    assert fig.get_figheight() > output._PANEL_SIZE[1] + 2.0


def test_save_plot_writes_a_png(tmp_path):
    path = tmp_path / "plot.tmp"                 # io.atomic's temporary name: no suffix
    output.save_plot(path, make_report(peers=False))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_auto_and_adaptive_curves_stand_apart():
    """The curves a user gets without a search: their own colours (no fixed
    estimator's), heavier than the fixed ones (auto) or with large markers
    at its renders (adaptive), left out of the fixed estimators' envelope
    (auto is below every fixed curve here, and the band does not follow
    it), each adaptive render's target ticked at its time, their choices
    in the legend."""
    report = make_report(automatic=True)
    fig = _assert_readable(report)
    relmse_ax = fig.axes[0]
    lines = {line.get_label(): line for line in relmse_ax.get_lines() if line.get_gid() == "estimator"}
    fixed = [e["name"] for e in report["estimators"] if "kind" not in e]
    for name, kind in (("auto", "auto"), ("auto_independent", "auto"), ("adaptive", "adaptive"),
                       ("adaptive_independent", "adaptive")):
        assert lines[name].get_color() == output.AUTOMATIC_COLOURS[kind]
    assert not {lines[n].get_color() for n in fixed} & set(output.AUTOMATIC_COLOURS.values())
    assert lines["auto"].get_linewidth() > max(lines[n].get_linewidth() for n in fixed)
    assert lines["adaptive"].get_markersize() > lines["area"].get_markersize()

    # The band stays on the fixed curves where auto is below them all (its
    # second half).
    (band,) = [line for line in relmse_ax.get_lines() if line.get_gid() == "envelope"]
    bt, bv = band.get_data()
    at, av = lines["auto"].get_data()
    inside = (bt >= at[len(at) // 2]) & (bt <= at[-1])
    assert inside.sum() > 10
    assert np.all(np.interp(np.log(bt[inside]), np.log(at), np.log(av)) < np.log(bv[inside]))

    # Adaptive: its points in target order, a tick at each target.
    adaptive = next(e for e in report["estimators"] if e["name"] == "adaptive")
    records = sorted(adaptive["records"], key=lambda r: -r["target"])
    t, v = lines["adaptive"].get_data()
    assert list(t) == [r["seconds"] for r in records] and list(v) == [r["relmse"] for r in records]
    ticks = [line for line in relmse_ax.get_lines() if line.get_gid() == "adaptive target"]
    assert len(ticks) == 2
    tt, tv = ticks[0].get_data()
    assert sorted(zip(tt, tv)) == sorted((r["seconds"], r["target"]) for r in records)

    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert "auto (ratio, visSamples 4)" in labels and "adaptive (method auto)" in labels
    assert "adaptive: each render's target relMSE" in labels
    assert "best fixed estimator at each time" in labels
