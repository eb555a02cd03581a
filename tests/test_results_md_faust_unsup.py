"""docs/results.md, the FAUST_r unsupervised discussion (figures, the DGCNN rows, their ablation,
the adjoint and rotation probes, the WKS rows): every number a paragraph quotes is recomputed
from the committed files (``experiments/results``, ``experiments/checkpoints``, the git history
where the page names a commit) and the phrase that quotes it is asserted in the page."""

import csv
import importlib
import statistics

import numpy as np
import pytest

pytest.importorskip("torch")

from results_page import (  # noqa: E402
    KEYS,
    SYM,
    flat_page,
    fn,
    has,
    last_park,
    load,
    means,
    medians,
    page_text,
    train_hours,
    training_log,
)
from test_experiments_run import REPO, _mean, _pose8_split, _result_in_history, _share, runpy_mod  # noqa: E402

report = importlib.import_module("report")  # experiments/report.py: on sys.path once test_experiments_run is imported


def _m(name):
    return load(name)["mean"]


def _fmnn(m):
    return f"FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}"


def _paper(name):
    return "{} / {}".format(*runpy_mod.ROWS[name][3])


def _windows(name, window=250):
    return {w["end"]: w for w in report.loss_windows(name, window)}


def _curves(name):
    c = load(name)["curves"]
    return np.array(c["thresholds"]), np.array(c["fm"]), np.array(c["nn"])


def test_results_md_curves_dgcnn_paragraph_is_the_rows_curves_and_pose8_groups():
    """The first curves paragraph: the figure's default rows, their steps (the validated row at
    its best.pt), the validated model's FM and NN curves on top of each other, rising above the
    3000-step model's (which flattens near 80 %) past about 0.05, the two models' means, and their
    swap-forgiven means off pose 8 and plain means on pose 8. Backed by the four rows' result files
    (``curves``, ``mean``, ``pairs``) and ``figures.DEFAULT_CURVES``."""
    import figures

    rows = figures.DEFAULT_CURVES
    has("whose default rows are these four: " + ", ".join(f"`{r}`" for r in rows) + ")")
    val, ours = load("faust_unsup_dgcnn_ours_val"), load("faust_unsup_dgcnn_ours")
    assert len(rows) == 4 and rows[-1] == "faust_unsup_dgcnn_ours_val"
    assert all(load(r)["meta"]["step"] == 3000 and len(load(r)["pairs"]) == 190 for r in rows[:3])
    assert val["meta"]["selection"]["checkpoint"] == "best.pt" and len(val["pairs"]) == 190
    has(f"the validated row is its `best.pt` (step {val['meta']['step']})")
    assert all(load(r)["meta"]["batchnorm"] == "per-shape statistics" for r in rows
               if load(r)["meta"]["config"]["extractor"] == "dgcnn")
    t, vf, vn = _curves("faust_unsup_dgcnn_ours_val")
    _, of, on = _curves("faust_unsup_dgcnn_ours")
    assert np.abs(vf - vn).max() < 0.01  # "on top of each other over the whole range"
    early, late = t <= 0.05, t > 0.055
    assert np.abs(vf - of)[early].max() < 0.05 and np.abs(vn - on)[early].max() < 0.05
    assert (vf[late] > of[late]).all() and (vn[late] > on[late]).all()
    assert round(100 * of[-1], -1) == round(100 * on[-1], -1) == 80 and vf[-1] > 0.9  # "flatten near 80 %"
    has(f"({fn(val['mean'])} against {fn(ours['mean'])}) comes from fewer points matched far away")
    (p8v, restv), (p8o, resto) = _pose8_split(val["pairs"]), _pose8_split(ours["pairs"])
    has(f"on the {len(resto)} other pairs, once left-right swaps are forgiven, the two models read alike "
        f"({means(restv, SYM)} against {means(resto, SYM)})",
        f"the pose-8 pairs fail less ({means(p8v)} against {means(p8o)})")


def test_results_md_curves_sup_paragraph_is_the_rows_curves():
    """The supervised curves paragraph: with properness the NN curve is on the FM curve up to
    about 0.05 and flattens near 93 %, its mean 8.86 against FM 4.08 from a tail of about 7 % of the
    points; the vanilla NN curve is below its FM curve everywhere. Backed by the ``curves`` and
    ``mean`` of faust_sup_dfn_feature.json and faust_sup_dfn_vanilla.json."""
    feat = load("faust_sup_dfn_feature")
    assert feat["meta"]["step"] == load("faust_sup_dfn_vanilla")["meta"]["step"] == 3000 and len(feat["pairs"]) == 190
    t, ff, fnn = _curves("faust_sup_dfn_feature")
    assert np.abs(ff - fnn)[t <= 0.05].max() < 0.01 and (ff - fnn)[t >= 0.1].min() > 0.05
    top = round(100 * fnn[-1])
    assert abs(fnn[-1] - fnn[t >= 0.15]).max() < 0.01  # flat at the end
    has(f"flattens near {top} % of the points: the NN column's larger mean "
        f"({feat['mean']['nn_error']:.2f} against {feat['mean']['fm_error']:.2f}) comes from a tail of about "
        f"{100 - top} % of the points matched far away")
    _, vf, vn = _curves("faust_sup_dfn_vanilla")
    assert (vn[t > 0] < vf[t > 0]).all()
    has("The vanilla model's NN curve is below its FM curve everywhere.")


def test_results_md_dgcnn_3000_paragraph_is_the_rows_results():
    """"DGCNN, 3000 iterations, all 190 pairs.": the hours and parked steps of both runs, their
    means and medians against the paper's, NN <= FM on 72 % of the modified pairs, the vanilla NN
    gap against the paper's, 29 % of pairs above 20 (most with the two pose-8 test shapes, their
    mean FM about 46) and the 153 other pairs. Backed by faust_unsup_dgcnn_{vanilla,ours}.json and
    the committed versions of their parked logs."""
    van, ours = load("faust_unsup_dgcnn_vanilla"), load("faust_unsup_dgcnn_ours")
    v, o, pairs = van["mean"], ours["mean"], ours["pairs"]
    assert van["meta"]["step"] == ours["meta"]["step"] == 3000 and len(pairs) == len(van["pairs"]) == 190
    assert all(r["meta"]["batchnorm"] == "per-shape statistics" and r["meta"]["config"]["threads"] == 1
               for r in (van, ours))
    has(f"(vanilla {train_hours(van):.1f} h, modified {train_hours(ours):.1f} h "
        "of wall time, over two sessions: parked at ")
    has(f"Vanilla DGCNN: FM {v['fm_error']:.2f} / NN {v['nn_error']:.2f} (median {medians(van['pairs'])}; paper "
        f"{_paper('faust_unsup_dgcnn_vanilla')})",
        f"smoothing: FM {o['fm_error']:.2f} / NN {o['nn_error']:.2f} (median {medians(pairs)}; paper "
        f"{_paper('faust_unsup_dgcnn_ours')})")
    assert o["fm_error"] < v["fm_error"] and o["nn_error"] < v["nn_error"] <= o["nn_error"] + 10
    assert o["nn_error"] <= o["fm_error"] and v["nn_error"] > v["fm_error"]
    pfm, pnn = van["meta"]["paper_fm_nn"]
    has(f"(NN <= FM on {_share(pairs, lambda p: p['nn_error'] <= p['fm_error'])} of the pairs)",
        f"(NN {v['nn_error'] - v['fm_error']:.1f} above FM; the paper's gap is {pnn - pfm:.1f})")
    above = [p for p in pairs if p["fm_error"] > 20]
    has(f"{_share(pairs, lambda p: p['fm_error'] > 20)} of the modified model's pairs are above 20")
    pose8, rest = _pose8_split(pairs)
    assert sorted(report.worst_shapes(pairs)) == sorted(runpy_mod.FAUST_POSE8_TEST)
    assert 2 * sum(p in pose8 for p in above) > len(above)  # "most of them"
    per_shape = report.shape_fm_errors(pairs)
    assert all(abs(statistics.mean(per_shape[s]) - 46) < 1 for s in runpy_mod.FAUST_POSE8_TEST)
    has("(`tr_reg_088`, `tr_reg_098`, mean FM about 46; the "
        f"{len(rest)} pairs without them read {means(rest)}, the distribution table's last column")
    has(f"parked at {last_park('faust_unsup_dgcnn_vanilla')} and {last_park('faust_unsup_dgcnn_ours')} and resumed)")


def test_results_md_dgcnn_more_training_paragraph_is_the_snapshots_and_history():
    """"More training made the modified model worse.", its first half: the first 60 pairs at the
    1000-iteration snapshot and at 3000 (falling loss meanwhile), the 1900-iteration model of the
    earlier run (git history before cbda2b4), Table S1's reversal at 3000 and its direction at 1000
    and for the 1900 model, and the 190-pair snapshot at 1000. Backed by
    faust_unsup_dgcnn_ours_step1000{,_first60}.json, faust_unsup_dgcnn_{ours,vanilla}.json,
    faust_unsup_dgcnn_vanilla_step1000.json, faust_unsup_dgcnn_ours.metrics.csv and the history."""
    first60, ours = load("faust_unsup_dgcnn_ours_step1000_first60"), load("faust_unsup_dgcnn_ours")
    head = ours["pairs"][:60]
    assert first60["meta"]["step"] == 1000 and len(first60["pairs"]) == 60
    assert [(p["shape1"], p["shape2"]) for p in first60["pairs"]] == [(p["shape1"], p["shape2"]) for p in head]
    has(f"the same run read {_fmnn(first60['mean'])} at its 1000-iteration snapshot",
        f"and {means(head)} at 3000 (the 190-pair result restricted to those pairs")
    w = _windows("faust_unsup_dgcnn_ours")
    assert w[3000]["mean_loss"] < w[2000]["mean_loss"] < w[1000]["mean_loss"]  # "kept falling"
    o, v = ours["mean"], _m("faust_unsup_dgcnn_vanilla")
    assert o["properness"] > v["properness"] and o["basis_alignment"] > v["basis_alignment"]
    has(f"*less* proper ({o['properness']:.2f}) and less aligned with the basis ({o['basis_alignment']:.1f}) than "
        f"the vanilla model's ({v['properness']:.2f}, {v['basis_alignment']:.1f}), where the 1900-iteration model")
    o1, v1 = _m("faust_unsup_dgcnn_ours_step1000"), _m("faust_unsup_dgcnn_vanilla_step1000")
    assert o1["properness"] < v1["properness"] and o1["basis_alignment"] < v1["basis_alignment"]  # "it does at 1000"
    assert load("faust_unsup_dgcnn_ours_step1000")["meta"]["step"] == 1000
    has(f"the same run reads {_fmnn(o1)} (properness {o1['properness']:.2f}, basis alignment "
        f"{o1['basis_alignment']:.1f}, completeness {o1['completeness1']:.3f};",
        f"`experiments/results/faust_unsup_dgcnn_ours_step1000.json`), against {fn(o)} at 3000.")
    old = _result_in_history("cbda2b4^", "faust_unsup_dgcnn_ours")  # the 1900-iteration model, from here on
    assert old["meta"]["step"] == 1900 and len(old["pairs"]) == 60
    assert [(p["shape1"], p["shape2"]) for p in old["pairs"]] == [(p["shape1"], p["shape2"]) for p in head]
    has(f"reads {fn(old['mean'])} on those 60 pairs",
        f"where the 1900-iteration model read {old['mean']['properness']:.2f} and "
        f"{old['mean']['basis_alignment']:.1f} on its 60 pairs")
    assert all(old["mean"][k] < min(first60["mean"][k], _mean(head, k)) for k in KEYS)  # "better on the 60 pairs"
    v60 = load("faust_unsup_dgcnn_vanilla_step1000")["pairs"][:60]
    assert old["mean"]["properness"] < _mean(v60, "properness")
    has(f"(properness {old['mean']['properness']:.2f} against {_mean(v60, 'properness'):.2f}, alignment "
        f"{old['mean']['basis_alignment']:.1f} against {_mean(v60, 'basis_alignment'):.1f}, 60 pairs)")


def test_results_md_dgcnn_val_paragraph_is_the_validation_log_and_result():
    """"More training made the modified model worse.", its second half: the validated row's
    split (70 training shapes, 20 validation pairs every 250 iterations), its hours and park, its
    validation series (best at 2000, worst after the first check at the end), and its best.pt test
    result with medians, shares under 5, swap-forgiven errors, diagnostics, NN against FM, the
    paper's ratio and its pose-8 groups. Backed by
    experiments/checkpoints/faust_unsup_dgcnn_ours_val.validation.csv and faust_unsup_dgcnn_ours_val.json."""
    res = load("faust_unsup_dgcnn_ours_val")
    meta, m, pairs, cfg = res["meta"], res["mean"], res["pairs"], res["meta"]["config"]
    sel = meta["selection"]
    has(f"validates on {cfg['val_pairs']} pairs of `070`-`079` every {cfg['val_every']} iterations",
        f"{sel['trained_to']} iterations, {sel['train_seconds_total'] / 3600:.1f} h over two sessions, parked at ",
        f"It trained on {80 - cfg['val_shapes']} shapes, not 80.")
    with open(REPO / "experiments" / "checkpoints" / "faust_unsup_dgcnn_ours_val.validation.csv", newline="") as fh:
        log = list(csv.DictReader(fh))
    steps, fms = [int(r["step"]) for r in log], [float(r["val_fm"]) for r in log]
    best = int(log[-1]["best_step"])
    assert steps == list(range(cfg["val_every"], sel["trained_to"] + 1, cfg["val_every"]))
    assert best == meta["step"] == 2000 and fms[steps.index(best)] == min(fms)
    assert sel["val_fm"] == pytest.approx(min(fms), abs=1e-4) and max(fms[1:]) == fms[-1]
    has("test error was, and after the first check it too is at its worst at the end.")
    parts = [f"**{f:.2f} / {float(r['val_nn']):.2f} ({s})**" if s == best else f"{f:.2f}" + (
        f" ({s})" if s in (1000, steps[-1]) else "") for s, f, r in zip(steps, fms, log)]
    has("(`experiments/checkpoints/faust_unsup_dgcnn_ours_val.validation.csv`): " + ", ".join(parts) + ".")
    has(f"`best.pt` is step {best}, and on the 190 test pairs it reads **FM {m['fm_error']:.2f} / NN "
        f"{m['nn_error']:.2f}** (median {medians(pairs)}; {_share(pairs, lambda p: p['fm_error'] < 5)} / "
        f"{_share(pairs, lambda p: p['nn_error'] < 5)} of the pairs under 5; {fn(m, SYM)} with swaps forgiven; "
        f"properness {m['properness']:.2f}, basis alignment {m['basis_alignment']:.1f}, completeness "
        f"{m['completeness1']:.3f}), against {fn(_m('faust_unsup_dgcnn_ours'))} for Table 1's 3000-iteration "
        f"model and {fn(_m('faust_unsup_dgcnn_ours_step1000'))} for its 1000-iteration snapshot.")
    assert m["nn_error"] < m["fm_error"] < min(_m("faust_unsup_dgcnn_ours")["fm_error"],
                                               _m("faust_unsup_dgcnn_ours_step1000")["fm_error"])
    pfm, pnn = meta["paper_fm_nn"]
    pose8, rest = _pose8_split(pairs)
    has(f"NN is within 10 % of FM ({100 * (1 - m['nn_error'] / m['fm_error']):.1f} % below it)",
        f"The paper's {pfm} / {pnn} is still {m['fm_error'] / pfm:.1f}x / {m['nn_error'] / pnn:.1f}x away",
        f"the {len(pose8)} pose-8 pairs read {means(pose8)}, the other {len(rest)} pairs {means(rest)} (the pose-8 table)")
    has(f"over two sessions, parked at {last_park('faust_unsup_dgcnn_ours_val')} and resumed)")


#: The ablation table's cells, in the page's order: (row, result tag, properness and smoothing cells).
ABLATION = [("faust_unsup_dgcnn_vanilla", "_step1000", "none | no"), ("abl_dgcnn_adjoint", "", "adjoint | no"),
            ("abl_dgcnn_adjoint_euclidean", "", "adjoint, euclidean soft map (below) | no"),
            ("abl_dgcnn_adjoint_pw1", "", "adjoint, + `\\|\\|C - C_proper\\|\\|^2` term (below) | no"),
            ("abl_dgcnn_feature", "", "feature | no"), ("abl_dgcnn_smooth", "", "none | yes"),
            ("abl_dgcnn_adjoint_smooth", "", "adjoint | yes"), ("faust_unsup_dgcnn_ours", "_step1000", "feature | yes")]


def test_results_md_dgcnn_ablation_intro_is_the_cells_training():
    """The ablation's first paragraph: "none" and "feature + smooth" are the step-1000 snapshots of
    Table 1's runs, the other four were trained to 1000 iterations on one core each in 1.3-1.5 h,
    and the validated run's best validation was at step 2000. Backed by the cells' result files."""
    snaps = [load(f"{r}{t}") for r, t, _ in ABLATION if t]
    assert all(s["meta"]["step"] == 1000 and s["meta"]["row"] in runpy_mod.ROWS for s in snaps)
    trained = ["abl_dgcnn_feature", "abl_dgcnn_smooth", "abl_dgcnn_adjoint", "abl_dgcnn_adjoint_smooth"]
    assert all(load(r)["meta"]["step"] == 1000 and load(r)["meta"]["config"]["threads"] == 1 for r in trained)
    hours = [train_hours(load(r)) for r in trained]
    has(f"one core each ({min(hours):.1f}-{max(hours):.1f} h each; `python experiments/run.py all abl_dgcnn_feature",
        f"the validated run's best validation was at step {load('faust_unsup_dgcnn_ours_val')['meta']['step']})")


def test_results_md_dgcnn_ablation_table_is_the_cells_results():
    """The hand-pasted ablation table is, line by line, the cells' result files (FM, NN, their
    difference as printed, the medians; the best cell in bold) and the paper's numbers of run.ROWS;
    each cell's training config is the properness and smoothing its line names."""
    lines = ["| properness | smoothing | FM | NN | NN - FM | median FM / NN | paper FM / NN |",
             "|---|---|---|---|---|---|---|"]
    for row, tag, cells in ABLATION:
        res = load(f"{row}{tag}")
        m, cfg = res["mean"], res["meta"]["config"]
        assert res["meta"]["step"] == 1000 and len(res["pairs"]) == 190
        assert cells.split(",")[0].split(" |")[0] == cfg["properness"] and cells.endswith("yes") == cfg["smooth"]
        fm, nn = (f"{m[k]:.2f}" for k in KEYS)
        if tag == "_step1000" and cfg["smooth"]:
            fm, nn = f"**{fm}**", f"**{nn}**"
        diff = round(m["nn_error"], 2) - round(m["fm_error"], 2)
        lines.append(f"| {cells} | {fm} | {nn} | {diff:+.2f} | {medians(res['pairs'])} | {_paper(row)} |")
    assert "\n".join(lines) + "\n" in page_text()
    best = min(ABLATION, key=lambda c: _m(f"{c[0]}{c[1]}")["fm_error"])
    assert best == ABLATION[-1] and min(ABLATION, key=lambda c: _m(f"{c[0]}{c[1]}")["nn_error"]) == best


def test_results_md_dgcnn_ablation_paragraph_is_the_cells_differences():
    """"Feature-based properness alone and smoothing alone each narrow the NN gap": the gaps, each
    cell's change against none, the combination's medians, the paper's NN and FM ranges, and the
    feature-only cell's completeness and properness against the others. Backed by the cells'
    result files and run.ROWS."""
    none, feat, smooth = _m("faust_unsup_dgcnn_vanilla_step1000"), _m("abl_dgcnn_feature"), _m("abl_dgcnn_smooth")
    both = _m("faust_unsup_dgcnn_ours_step1000")
    (gap,) = {round(c["nn_error"] - c["fm_error"], 1) for c in (feat, smooth)}
    has(f"(from {none['nn_error'] - none['fm_error']:+.2f} to about {gap:+.1f};")
    pv, ps = runpy_mod.ROWS["faust_unsup_dgcnn_vanilla"][3], runpy_mod.ROWS["abl_dgcnn_smooth"][3]
    has(f"where smoothing alone takes NN from {pv[1]} to {ps[1]};")

    def change(c):
        return f"FM {c['fm_error'] - none['fm_error']:+.1f}, NN {c['nn_error'] - none['nn_error']:+.1f}"

    has(f"(properness: {change(feat)}; smoothing: {change(smooth)})",
        f"({change(both)}, medians {medians(load('faust_unsup_dgcnn_ours_step1000')['pairs'])} against "
        f"{medians(load('faust_unsup_dgcnn_vanilla_step1000')['pairs'])}) and NN is below FM")
    assert both["nn_error"] < both["fm_error"]
    papers = [runpy_mod.ROWS[r][3] for r, _, _ in ABLATION]
    assert min(p[1] for p in papers) == runpy_mod.ROWS["faust_unsup_dgcnn_ours"][3][1]
    has(f"also has the best NN column ({runpy_mod.ROWS['faust_unsup_dgcnn_ours'][3][1]}), while its FM column "
        f"barely moves across the rows ({min(p[0] for p in papers)}-{max(p[0] for p in papers)})")
    six = {r + t: _m(r + t) for r, t, _ in ABLATION if "euclidean" not in r and "pw1" not in r}
    assert len(six) == 6 and min(six, key=lambda n: six[n]["completeness1"]) == "abl_dgcnn_feature"
    others = [six[n] for n in six if "adjoint" not in n and n != "abl_dgcnn_feature"]
    comp = [c["completeness1"] for c in others]
    prop = [c["properness"] for c in others]
    assert max(prop) < feat["properness"]
    has(f"complete features of the six ({feat['completeness1']:.3f}; {min(comp):.2f}-{max(comp):.2f} for the other "
        f"non-adjoint cells, {six['abl_dgcnn_adjoint']['completeness1']:.3f} for adjoint alone)",
        f"the non-adjoint cells ({feat['properness']:.2f} against {min(prop):.1f}-{max(prop):.1f})")


def test_results_md_dgcnn_adjoint_paragraph_is_the_cells_results():
    """"The adjoint variant did not help": the paper's adjoint cells, the adjoint cell against
    none and the adjoint + smooth cell against smooth (worse on both columns), its NN - FM, and the
    properness, alignment and completeness of the adjoint cells against none. Backed by
    abl_dgcnn_adjoint{,_smooth}.json, abl_dgcnn_smooth.json, faust_unsup_dgcnn_vanilla_step1000.json."""
    adj, adjs = _m("abl_dgcnn_adjoint"), _m("abl_dgcnn_adjoint_smooth")
    none, smooth = _m("faust_unsup_dgcnn_vanilla_step1000"), _m("abl_dgcnn_smooth")
    has(f"unlike in the paper ({_paper('abl_dgcnn_adjoint')} and {_paper('abl_dgcnn_adjoint_smooth')})",
        f"({fn(adj)} against {fn(none)}; only the sign of its NN - FM difference changes, "
        f"{adj['nn_error'] - adj['fm_error']:.2f}), and with smoothing ({fn(adjs)}) it is worse than smoothing "
        f"alone ({fn(smooth)})")
    assert all(adj[k] > none[k] and adjs[k] > smooth[k] for k in KEYS)
    assert (none["nn_error"] - none["fm_error"]) * (adj["nn_error"] - adj["fm_error"]) < 0
    six = [_m(r + t) for r, t, _ in ABLATION if "euclidean" not in r and "pw1" not in r]
    assert max(c["properness"] for c in six) == adj["properness"]
    has(f"(properness {adj['properness']:.2f}, basis alignment {adj['basis_alignment']:.1f}, against "
        f"{none['properness']:.2f} and {none['basis_alignment']:.1f} without properness); with smoothing, "
        f"{adjs['properness']:.2f} and {adjs['basis_alignment']:.1f}, and the features lie entirely in the fmap "
        f"basis (completeness {adjs['completeness1']:.3f})")
    assert adjs["completeness1"] > 0.9995


def test_results_md_adjoint_probe_table_is_the_probe_file():
    """"One suspect is eq. 6 itself." and its table: the probe of the adjoint cell at step 1000,
    tau 0.07, on the first 10 test pairs, with the ground-truth and the learned fmap (hard-map
    errors, shares reached, distances to the proper fmap). Backed by
    experiments/results/adjoint_probe_abl_dgcnn_adjoint.json (its means recomputed from its rows)."""
    probe = load("adjoint_probe_abl_dgcnn_adjoint")
    assert probe["row"] == "abl_dgcnn_adjoint" and probe["step"] == load("abl_dgcnn_adjoint")["meta"]["step"]
    first = [(p["shape1"], p["shape2"]) for p in load("abl_dgcnn_adjoint")["pairs"][:10]]
    for fmap in ("truth", "learned"):
        rows = [r for r in probe["rows"] if r["fmap"] == fmap]
        assert [(r["shape1"], r["shape2"]) for r in rows] == first
        for k, v in probe["mean"][fmap].items():
            assert v == pytest.approx(_mean(rows, k))
    has(f"both on the first {len(first)} test pairs", f"--pairs {len(first)} --threads 1`")
    lines = ["| fmap | hard-map error, scalar product / nearest | share of shape 1 reached | "
             f"`\\|\\|C - C_proper\\|\\|^2`, tau {probe['temperature']} |", "|---|---|---|---|"]
    for label, fmap in (("ground truth (k = 30)", "truth"), (f"`abl_dgcnn_adjoint`, step {probe['step']}", "learned")):
        m = probe["mean"][fmap]
        lines.append(f"| {label} | {fn(m, ('error_dot', 'error_euclidean'))} | {100 * m['reach_dot']:.0f} % / "
                     f"{100 * m['reach_euclidean']:.0f} % | {fn(m, ('properness_dot', 'properness_euclidean'))} |")
    assert "\n".join(lines) + "\n" in page_text()
    assert runpy_mod.COMMON["k"] == 30


def test_results_md_adjoint_fixes_paragraph_is_the_probe_and_rows_results():
    """"On the ground truth, the scalar-product soft map is twice as wrong": the probe's ranges and
    ratios on the ground truth, and the two fixes (euclidean soft map, the explicit term) against the
    adjoint and none cells: means, medians, diagnostics, swap-forgiven errors, hours, FM gain, and
    Table S1 at 1000. Backed by adjoint_probe_abl_dgcnn_adjoint.json, abl_dgcnn_adjoint{,_euclidean,
    _pw1}.json, faust_unsup_dgcnn_{vanilla,ours}_step1000.json and report.TABLE_S1."""
    probe = load("adjoint_probe_abl_dgcnn_adjoint")
    truth = [r for r in probe["rows"] if r["fmap"] == "truth"]
    dot, near = [r["error_dot"] for r in truth], [r["error_euclidean"] for r in truth]
    assert min(dot) > max(near)
    has(f"(on all ten pairs: {min(dot):.1f}-{max(dot):.1f} against {min(near):.1f}-{max(near):.1f})")
    t, lrn = probe["mean"]["truth"], probe["mean"]["learned"]
    assert round(t["error_dot"] / t["error_euclidean"]) == 2 and round(t["reach_euclidean"] / t["reach_dot"]) == 2
    has(f"and its proper fmap lies {round(t['properness_dot'] / t['properness_euclidean'])} times further from the truth")
    assert abs(lrn["error_dot"] / lrn["error_euclidean"] - 1) < 0.05  # "equally bad"
    adj, none = _m("abl_dgcnn_adjoint"), _m("faust_unsup_dgcnn_vanilla_step1000")
    euc = load("abl_dgcnn_adjoint_euclidean")
    e = euc["mean"]
    assert euc["meta"]["config"]["similarity"] == "euclidean" and euc["meta"]["step"] == 1000 and len(euc["pairs"]) == 190
    has(f"reads FM **{e['fm_error']:.2f}** / NN **{e['nn_error']:.2f}** (medians {medians(euc['pairs'])}), against "
        f"{fn(adj)} with the scalar product and {fn(none)} without properness",
        f"(properness {e['properness']:.2f} against {adj['properness']:.2f}, basis alignment "
        f"{e['basis_alignment']:.1f} against {adj['basis_alignment']:.1f}) and its features more complete "
        f"({e['completeness1']:.3f} against {adj['completeness1']:.3f})",
        f"forgiving swaps leaves most of the error ({fn(e, SYM)})")
    assert adj["properness"] > 2 * e["properness"] and all(e[k] > none[k] and e[k + "_sym"] > e[k] / 2 for k in KEYS)
    pw1 = load("abl_dgcnn_adjoint_pw1")
    p = pw1["mean"]
    assert pw1["meta"]["config"]["proper_weight"] == 1 and pw1["meta"]["config"]["similarity"] == "dot"
    has(f"(`proper_weight: 1`; {pw1['meta']['step']} iterations, {train_hours(load('abl_dgcnn_adjoint_pw1')):.1f} h,",
        f"190 pairs): FM **{p['fm_error']:.2f}** / NN **{p['nn_error']:.2f}** (medians {medians(pw1['pairs'])}; "
        f"{fn(p, SYM)} with swaps forgiven)",
        f"(properness {p['properness']:.2f} against {adj['properness']:.2f}; basis alignment "
        f"{p['basis_alignment']:.1f} against {adj['basis_alignment']:.1f})",
        f"and FM gains {adj['fm_error'] - p['fm_error']:.1f}.",
        f"still worse than with no properness at all ({fn(none)})")
    assert round(adj["properness"] / p["properness"]) == 3 and p["properness"] < e["properness"]
    assert all(p[k] > none[k] for k in KEYS) and len(pw1["pairs"]) == 190
    o1 = _m("faust_unsup_dgcnn_ours_step1000")
    s1 = {key: (before, after) for _, key, before, after in report.TABLE_S1}
    has(f"(second Table S1 above: properness {none['properness']:.2f} -> {o1['properness']:.2f}, basis alignment "
        f"{none['basis_alignment']:.1f} -> {o1['basis_alignment']:.1f}; completeness "
        f"{100 * none['completeness1']:.0f} % -> {100 * o1['completeness1']:.0f} %, where the paper has "
        f"{100 * s1['completeness1'][0]:.0f} % -> {100 * s1['completeness1'][1]:.0f} %)")


def _rotation(name):
    """A rotation probe's file (``rotation_probe.py ROW``) and its rows by case: ``0``..``180`` for
    the control pairs turned by that angle, ``given`` and ``back`` for the pose-8 pairs."""
    probe = load(f"{name}_rotation")
    rows = probe["rows"]
    keys = [str(a) for a in probe["angles_deg"]] + ["given", "back"]
    assert [r["case"] for r in rows] == [f"control, shape 2 turned by {a} deg" for a in probe["angles_deg"]] + [
        "pose 8, as given", "pose 8, turned back by its measured yaw (oracle)"]
    return probe, dict(zip(keys, rows))


def test_results_md_rotation_probe_intro_is_the_probe_file():
    """"Where the modified DGCNN's error comes from": the pose-8 test shapes' yaws (77-105 degrees
    from tr_reg_000) against the control shapes' (within 15 degrees), the 15 control pairs and the
    12 pose-8 pairs. Backed by experiments/results/faust_unsup_dgcnn_ours_rotation.json."""
    probe, rows = _rotation("faust_unsup_dgcnn_ours")
    yaws = probe["yaws_deg"]
    assert probe["pose8_shapes"] == list(runpy_mod.FAUST_POSE8_TEST) and probe["step"] == 3000
    # the page's range is printed by ``rotation_probe.py --yaws`` (every shape); the probe file's yaws must lie in it
    import re

    lo, hi, within = map(int, re.search(r"faces (\d+)-(\d+) degrees away from every other shape about the vertical "
                                        r"axis, all of which are within (\d+) degrees of `tr_reg_000`", flat_page()).groups())
    assert all(lo <= yaws[s] <= hi for s in probe["pose8_shapes"])
    assert all(abs(yaws[s]) <= within for s in probe["control_shapes"])
    n = len(probe["control_shapes"])
    assert {r["n_pairs"] for k, r in rows.items() if k[0].isdigit()} == {n * (n - 1) // 2}
    assert {rows["given"]["n_pairs"], rows["back"]["n_pairs"]} == {n * len(probe["pose8_shapes"])}
    has(f"turns shape 2 of the {n * (n - 1) // 2} pairs among `tr_reg_080`-`085`",
        f"evaluates the {n * len(probe['pose8_shapes'])} pairs of those six with `088` / `098`")


def test_results_md_rotation_probe_table_is_the_probe_file():
    """The hand-pasted rotation-probe table is, line by line, the rows of
    faust_unsup_dgcnn_ours_rotation.json (pairs, FM, NN and their swap-forgiven errors)."""
    probe, rows = _rotation("faust_unsup_dgcnn_ours")
    labels = {"0": "control, shape 2 turned by 0 deg", "given": "pose 8, as given",
              "back": "pose 8, turned back by its yaw (oracle)"}
    lines = ["| case | pairs | FM | NN | FM sym | NN sym |", "|---|---|---|---|---|---|"]
    for k, r in rows.items():
        lines.append(f"| {labels.get(k, f'control, turned by {k} deg')} | {r['n_pairs']} | {fn(r)} | {fn(r, SYM)} |"
                     .replace(" / ", " | "))
    assert "\n".join(lines) + "\n" in page_text()


def test_results_md_rotation_probe_paragraph_is_the_probe_files():
    """"On shapes that face the same way": the modified model's control pairs against the paper,
    its error growing with the angle, the 180-degree and pose-8 cases plain and swap-forgiven, the
    pose-8 share of the 190-pair gap, and the vanilla model's probe against it (2-4 times worse on
    the same-facing pairs, its NN 1.5 times its FM). Backed by faust_unsup_dgcnn_{ours,vanilla}_rotation.json,
    faust_unsup_dgcnn_ours.json and run.ROWS."""
    _, o = _rotation("faust_unsup_dgcnn_ours")
    vprobe, v = _rotation("faust_unsup_dgcnn_vanilla")
    pfm, pnn = runpy_mod.ROWS["faust_unsup_dgcnn_ours"][3]
    has(f"at the paper's level ({fn(o['0'])} against {pfm} / {pnn}; {o['0']['n_pairs']} pairs, not the protocol's "
        f"190), with NN below FM")
    assert o["0"]["nn_error"] < o["0"]["fm_error"]
    fms = [o[k]["fm_error"] for k in ("0", "30", "60", "90", "180")]
    assert fms == sorted(fms)  # "the error grows with the angle"
    has(f"({o['180']['fm_error']:.1f} plain, {o['180']['fm_error_sym']:.1f} forgiving swaps)",
        f"({o['given']['fm_error']:.1f} plain, {o['given']['fm_error_sym']:.1f} forgiving swaps)",
        f"halves the error ({o['back']['fm_error']:.1f}), and what remains is again mostly swaps "
        f"({o['back']['fm_error_sym']:.1f})")
    assert round(o["given"]["fm_error"] / o["back"]["fm_error"]) == 2
    res = load("faust_unsup_dgcnn_ours")
    pose8, rest = _pose8_split(res["pairs"])
    full, off = res["mean"]["fm_error"], _mean(rest, "fm_error")
    assert (full - off) / (full - pfm) > 0.5 and round(len(res["pairs"]) / len(pose8)) == 5
    has(f"between our FM {full:.2f} and the paper's {pfm} ({full:.2f} -> {off:.2f} without the {len(pose8)} pose-8 "
        f"pairs, a fifth of the 190)",
        f"the other {len(rest)} pairs ({means(rest)}) are still above the six same-facing control shapes ({fn(o['0'])})")
    assert vprobe["step"] == 3000
    has(f"the vanilla model reads {fn(v['0'])} (modified: {fn(o['0'])}), {fn(v['30'])} at 30 degrees, "
        f"{fn(v['60'])} at 60, {fn(v['90'])} at 90 and {fn(v['180'])} at 180 (forgiving swaps "
        f"{fn(v['180'], SYM, 1)}); pose 8, {fn(v['given'])} as given (modified: {fn(o['given'])}) and "
        f"{fn(v['back'])} turned back (modified: {fn(o['back'])})")
    assert all(2 <= v[a][k] / o[a][k] <= 4 for a in ("0", "30", "60", "90") for k in KEYS)  # "2-4 times better"
    assert round(v["0"]["nn_error"] / v["0"]["fm_error"], 1) == 1.5


def test_results_md_dgcnn_ours_pw1_paragraph_is_the_rows_results():
    """"The modified DGCNN with the properness term": the row's training (1000 iterations, the
    term, 0.9 h), its means and medians against the step-1000 snapshot, its properness and
    completeness, and both pose-8 groups (the term lowers FM and raises NN on the 153). Backed by
    abl_dgcnn_ours_pw1.json and faust_unsup_dgcnn_ours_step1000.json."""
    res, base = load("abl_dgcnn_ours_pw1"), load("faust_unsup_dgcnn_ours_step1000")
    m, b, cfg = res["mean"], base["mean"], res["meta"]["config"]
    assert res["meta"]["step"] == 1000 and cfg["proper_weight"] == 1 and cfg["smooth"] and len(res["pairs"]) == 190
    has(f"--threads 1`, {train_hours(load('abl_dgcnn_ours_pw1')):.1f} h on one core, 190 pairs): {_fmnn(m)} against {fn(b)} "
        f"without the term (medians {medians(res['pairs'])} against {medians(base['pairs'])})",
        f"(properness {m['properness']:.2f} against {b['properness']:.2f}) and the features more complete "
        f"({m['completeness1']:.3f} against {b['completeness1']:.3f})")
    (p8, rest), (p8b, restb) = _pose8_split(res["pairs"]), _pose8_split(base["pairs"])
    has(f"the {len(p8)} pose-8 pairs fail as before ({means(p8)} against {means(p8b)}; the pose-8 table), and on the "
        f"{len(rest)} others the term lowers FM and raises NN ({means(rest)} against {means(restb)})")
    assert _mean(rest, "fm_error") < _mean(restb, "fm_error") and _mean(rest, "nn_error") > _mean(restb, "nn_error")


def test_results_md_dgcnn_norot_paragraph_is_the_rows_results():
    """"Without rotation augmentation": the row's means and medians against the step-1000
    snapshot, the shares of pairs under 5 with FM, both pose-8 groups before and after, its
    swap-forgiven means and those of its pose-8 pairs. Backed by abl_dgcnn_ours_norot.json and
    faust_unsup_dgcnn_ours_step1000.json."""
    res, base = load("abl_dgcnn_ours_norot"), load("faust_unsup_dgcnn_ours_step1000")
    m, b = res["mean"], base["mean"]
    assert res["meta"]["step"] == 1000 and res["meta"]["config"]["rotate"] == "none" and len(res["pairs"]) == 190

    def under5(r):
        return _share(r["pairs"], lambda p: p["fm_error"] < 5)

    has(f"190 pairs): {_fmnn(m)} against {fn(b)} with rotations (medians {medians(res['pairs'])} against "
        f"{medians(base['pairs'])}; {under5(res)} of the pairs under 5 against {under5(base)})")
    (p8, rest), (p8b, restb) = _pose8_split(res["pairs"]), _pose8_split(base["pairs"])
    has(f"the {len(rest)} pairs without pose 8 go from {means(restb)} to **{means(rest)}** (the paper: "
        f"{_paper('faust_unsup_dgcnn_ours')} over all pairs), the {len(p8)} pose-8 pairs from {means(p8b, d=1)} to "
        f"{means(p8, d=1)}.",
        f"Forgiving swaps (the symmetry-aware table), {fn(m, SYM)}.",
        f"({means(p8, SYM, 1)} forgiving them, against {means(p8, d=1)})")
    assert all(_mean(g, k) < _mean(gb, k) for g, gb in ((p8, p8b), (rest, restb)) for k in KEYS)  # "on both groups"


def test_results_md_norot_rotation_probe_paragraph_is_the_probe_files():
    """"The rotation probe of this model": the unaugmented model's control pairs at each angle
    and pose-8 cases against the augmented model's, and its swap-forgiven range from 60 degrees
    on. Backed by abl_dgcnn_ours_norot_rotation.json and faust_unsup_dgcnn_ours_rotation.json."""
    nprobe, n = _rotation("abl_dgcnn_ours_norot")
    oprobe, o = _rotation("faust_unsup_dgcnn_ours")
    sym = [n[a][k] for a in ("60", "90", "180") for k in SYM]
    has(f"({fn(n['0'])} at 0 degrees, against {fn(o['0'])}), but it falls apart beyond 30 degrees (30: "
        f"{fn(n['30'])}; 60: {fn(n['60'])}; 90: {fn(n['90'])}; 180: {fn(n['180'])}; forgiving swaps "
        f"{min(sym):.1f}-{max(sym):.1f} from 60 degrees on), where the augmented model degrades slowly "
        f"({o['60']['fm_error']:.2f} at 60, {o['90']['fm_error']:.2f} at 90)",
        f"Pose 8 as given: {fn(n['given'])} (augmented: {o['given']['fm_error']:.2f}); turned back by its yaw (the "
        f"oracle), {fn(n['back'])} (augmented: {o['back']['fm_error']:.2f})",
        f"The two probes are at different budgets ({nprobe['step']} and {oprobe['step']} iterations)")
    assert abs(n["0"]["fm_error"] - o["0"]["fm_error"]) < 0.2 and n["60"]["fm_error"] > 2 * o["60"]["fm_error"]


def test_results_md_left_right_swaps_paragraph_is_the_sym_errors_and_history():
    """"Left-right swaps over all 190 pairs": both DGCNN rows plain and swap-forgiven (two thirds
    and about a third of the error), the adjoint cells' swap-forgiven errors, and the
    re-evaluations against the earlier files at cbda2b4 (vanilla bit for bit, the modified means
    and diagnostics, single pairs up to 0.11, the first pair's FM / NN with one and two threads);
    the one-thread first-pair FM of the four probed checkpoints is their files'. Backed by
    faust_unsup_dgcnn_{ours,vanilla}.json, abl_dgcnn_{adjoint,adjoint_smooth,feature,smooth}.json
    and the history."""
    o, v = _m("faust_unsup_dgcnn_ours"), _m("faust_unsup_dgcnn_vanilla")
    has(f"takes the modified DGCNN from {fn(o)} to {fn(o, SYM)} (two thirds of its error) and the vanilla one from "
        f"{fn(v)} to {fn(v, SYM)} (about a third of its error)",
        f"(FM {o['fm_error_sym']:.2f} against {v['fm_error_sym']:.2f}, NN {o['nn_error_sym']:.2f} against "
        f"{v['nn_error_sym']:.2f}, with NN below FM)")
    assert all(round(3 * (1 - o[s] / o[k])) == 2 and round(3 * (1 - v[s] / v[k])) == 1 for k, s in zip(KEYS, SYM))
    assert round(v["fm_error_sym"] / o["fm_error_sym"]) == 2 and v["nn_error_sym"] > 2 * o["nn_error_sym"]
    assert o["nn_error_sym"] < o["fm_error_sym"]
    a, s = _m("abl_dgcnn_adjoint"), _m("abl_dgcnn_adjoint_smooth")
    has(f"keep most of their error when swaps are forgiven ({fn(a, SYM)} and {fn(s, SYM)})")
    assert all(c[k + "_sym"] > c[k] / 2 for c in (a, s) for k in KEYS)
    one = {r: load(r)["pairs"][0]["fm_error"] for r in ("faust_unsup_dgcnn_vanilla", "abl_dgcnn_feature",
                                                       "abl_dgcnn_adjoint", "abl_dgcnn_smooth")}
    has("vanilla {:.6f} / ".format(one["faust_unsup_dgcnn_vanilla"]), "feature-based {:.6f} / ".format(
        one["abl_dgcnn_feature"]), "adjoint {:.6f} / ".format(one["abl_dgcnn_adjoint"]),
        "smoothing only {:.6f} / ".format(one["abl_dgcnn_smooth"]))
    new = load("faust_unsup_dgcnn_ours")
    has(f"FM {new['pairs'][0]['fm_error']:.6f} / NN {new['pairs'][0]['nn_error']:.6f} with one, the value of the "
        "current file")
    old_v = _result_in_history("cbda2b4", "faust_unsup_dgcnn_vanilla")
    new_v = load("faust_unsup_dgcnn_vanilla")
    assert len(new_v["pairs"]) == len(old_v["pairs"]) == 190  # bit for bit, every value but the timing
    assert all(p[k] == q[k] for p, q in zip(new_v["pairs"], old_v["pairs"]) for k in q if k != "seconds")
    old = _result_in_history("cbda2b4", "faust_unsup_dgcnn_ours")
    assert all(abs(old["mean"][k] - o[k]) < 0.01 for k in KEYS)
    has(f"(properness {old['mean']['properness']:.2f} -> {o['properness']:.2f}, basis alignment "
        f"{old['mean']['basis_alignment']:.1f} -> {o['basis_alignment']:.1f}, the values above)")
    moved = max(abs(p[k] - q[k]) for p, q in zip(new["pairs"], old["pairs"]) for k in KEYS)
    has(f"and single pairs by up to {moved:.2f}: it ran on one thread")
    has(f"the value of the current file, and {old['pairs'][0]['fm_error']:.6f} / {old['pairs'][0]['nn_error']:.6f} "
        "with two, the value of the earlier file, `git show cbda2b4:experiments/results/faust_unsup_dgcnn_ours.json`")


def test_results_md_dgcnn_warm_start_table_is_the_continuations_files():
    """The warm-start continuation's table: the 1900 model with running averages and per shape
    (the file before cbda2b4, and the one before its re-record 7411327), the continuation's
    snapshots on the first 60 pairs (and all 190 at 3000), all evaluated with running averages;
    its training loss fell. Backed by faust_unsup_dgcnn_ours_step{2000,2500,3000}.json,
    faust_unsup_dgcnn_ours_step3000.metrics.csv and the history."""
    lines = []
    for step in (2000, 2500, 3000):
        res = load(f"faust_unsup_dgcnn_ours_step{step}")
        assert res["meta"]["step"] == step and "batchnorm" not in res["meta"]  # running averages
        head = res["pairs"][:60]
        fm, nn = (f"{_mean(head, k):.2f}" for k in KEYS)
        if len(res["pairs"]) > 60:
            fm += f" (all {len(res['pairs'])} pairs: {res['mean']['fm_error']:.2f})"
            nn += f" (all {len(res['pairs'])}: {res['mean']['nn_error']:.2f})"
        lines.append(f"| {step} | {fm} | {nn} | `faust_unsup_dgcnn_ours_step{step}.json` |")
    assert "\n".join(lines) + "\n" in page_text()
    w = [x["mean_loss"] for x in report.loss_windows("faust_unsup_dgcnn_ours_step3000")]
    assert w[-1] < w[0]  # "while its training loss kept falling"
    per_shape = _result_in_history("cbda2b4^", "faust_unsup_dgcnn_ours")
    running = _result_in_history("7411327^", "faust_unsup_dgcnn_ours")  # the page names no commit for this one
    assert running["meta"]["step"] == per_shape["meta"]["step"] == 1900 and "batchnorm" not in running["meta"]
    first = (f"| 1900 (before the restart) | {running['mean']['fm_error']:.2f} | {running['mean']['nn_error']:.2f} | "
             f"(the same weights per shape: {fn(per_shape['mean'])} on the first 60 pairs, the file "
             "`faust_unsup_dgcnn_ours.json` before commit cbda2b4) |")
    assert "\n".join([first] + lines) + "\n" in page_text()


def test_results_md_targets_paragraph_is_the_closest_rows_results():
    """"Targets.": the closest row (the decay row: FM and NN against the paper in %, NN / FM), its
    seeds' NN, its 3000-iteration model, the WKS feature row's NN, the vanilla decay row against
    the paper's vanilla and the SMAL_r xyz vanilla row's NN over FM. Backed by those rows' result
    files and run.ROWS."""
    def above(x, p):
        return f"{100 * abs(x / p - 1):.1f} %"

    d, pw1 = _m("faust_unsup_dfn_wks_feature_pw1_6k_decay"), _m("faust_unsup_dfn_wks_feature_pw1")
    pfm, pnn = runpy_mod.ROWS["faust_unsup_dfn_wks_feature_pw1_6k_decay"][3]
    assert d["fm_error"] < pfm < pw1["fm_error"] + 1 and d["nn_error"] > pnn and pw1["nn_error"] > pnn
    has(f"FM {d['fm_error']:.2f} is {above(d['fm_error'], pfm)} below the paper's {pfm}, NN {d['nn_error']:.2f} is "
        f"{above(d['nn_error'], pnn)} above its {pnn}, and NN is {d['nn_error'] / d['fm_error']:.2f}x FM",
        f"reads FM {pw1['fm_error']:.2f} ({above(pw1['fm_error'], pfm)} below the paper), NN {pw1['nn_error']:.2f} "
        f"({above(pw1['nn_error'], pnn)} above), NN {pw1['nn_error'] / pw1['fm_error']:.2f}x FM")
    seeds = [_m(f"faust_unsup_dfn_wks_feature_pw1_6k_decay_seed{s}")["nn_error"] for s in (1, 2)]
    assert min(seeds) > pnn
    has(f"miss the NN target too ({seeds[0]:.2f} and {seeds[1]:.2f}; the seeds paragraphs)")
    w = _m("faust_unsup_dfn_wks_feature")
    has(f"(NN {w['nn_error']:.2f}, {above(w['nn_error'], pnn)} above the paper's {pnn}, and "
        f"{w['nn_error'] / w['fm_error']:.2f}x its own FM)")
    vd, pv = _m("faust_unsup_dfn_wks_vanilla_6k_decay"), runpy_mod.ROWS["faust_unsup_dfn_wks_vanilla_6k_decay"][3]
    assert vd["fm_error"] < pv[0] and vd["nn_error"] < pv[1]
    has(f"({fn(vd)}, below the paper's vanilla on both columns;")
    sv = _m("smal_unsup_dfn_vanilla")
    has(f"only just (NN {100 * (sv['nn_error'] / sv['fm_error'] - 1):.1f} % above FM, in a failure of both)")


def test_results_md_wks_rows_paragraph_is_the_rows_results():
    """"The WKS rows carry the paper's claim.": the properness row's NN (median, shares), the
    vanilla row (hours, means, medians, pairs above 20, swap-forgiven, NN <= FM count, ratios to the
    paper), what properness lowers, the vanilla loss's 200-step means, and the properness row's FM
    (median, NN 2.5x better). Backed by faust_unsup_dfn_wks_{feature,vanilla}.json and
    faust_unsup_dfn_wks_vanilla.metrics.csv."""
    feat, van = load("faust_unsup_dfn_wks_feature"), load("faust_unsup_dfn_wks_vanilla")
    f, v, fp, vp = feat["mean"], van["mean"], feat["pairs"], van["pairs"]
    pnn = runpy_mod.ROWS["faust_unsup_dfn_wks_feature"][3][1]
    assert feat["meta"]["step"] == van["meta"]["step"] == 3000 and len(fp) == len(vp) == 190
    assert not any(p["nn_error"] > 20 for p in fp) and not any(p["nn_error"] > 20 for p in vp)
    has(f"the NN map reaches {f['nn_error']:.2f} on all 190 pairs (median "
        f"{statistics.median(p['nn_error'] for p in fp):.2f}; {_share(fp, lambda p: p['nn_error'] < 5)} of the pairs "
        f"under 5, none above 20), beside the paper's {pnn} ({100 * (f['nn_error'] / pnn - 1):.1f} % above it)",
        f"{train_hours(load('faust_unsup_dfn_wks_vanilla')):.2f} h alone, parked) reads FM {v['fm_error']:.2f} / NN "
        f"{v['nn_error']:.2f} (median {medians(vp)}; {sum(p['fm_error'] > 20 for p in vp)} pairs above 20 with FM, none "
        f"with NN), so properness lowers NN by {100 * (1 - f['nn_error'] / v['nn_error']):.0f} % and FM by "
        f"{100 * (1 - f['fm_error'] / v['fm_error']):.0f} %",
        f"point by point it reads {fn(v, SYM)}. Its NN map is right up to a swap ({v['nn_error_sym']:.2f}, as good as "
        f"the modified row's {f['nn_error']:.2f} without any forgiving)",
        f"(NN at or below FM on {sum(p['nn_error'] <= p['fm_error'] for p in vp)} of 190 pairs)")
    pv = runpy_mod.ROWS["faust_unsup_dfn_wks_vanilla"][3]
    assert abs(v["nn_error"] - pv[1]) < 0.5
    has(f"its NN is near the paper's vanilla {pv[1]}, its FM {v['fm_error'] / pv[0]:.1f}x the paper's {pv[0]}")
    w = _windows("faust_unsup_dfn_wks_vanilla", 200)
    assert w[2400]["mean_loss"] - w[3000]["mean_loss"] > 3 * (w[1600]["mean_loss"] - w[2400]["mean_loss"])
    has(f"(200-step means {w[1600]['mean_loss']:.1f} at 1600, {w[2400]['mean_loss']:.1f} at 2400, "
        f"{w[3000]['mean_loss']:.1f} at 3000; `experiments/results/faust_unsup_dfn_wks_vanilla.metrics.csv`)")
    has(f"The FM column of the properness model ({f['fm_error']:.2f}, median "
        f"{statistics.median(p['fm_error'] for p in fp):.2f}) misses the paper's",
        f"NN is {f['fm_error'] / f['nn_error']:.1f}x better than FM")


def test_results_md_wks_6k_paragraph_is_the_rows_results_and_logs():
    """"Longer training at the paper's constant rate makes both WKS rows worse.": hours of the new
    steps, the vanilla log's lowest value, collapse and plateau, the 6000-iteration results, the
    modified log's spike and recovery, its five mirrored shapes (the 75 pairs across the groups are
    the pairs above 20), the split of the fifteen, the generalisation results, and the step-4500
    snapshot. Backed by faust_unsup_dfn_wks_{vanilla,feature}{,_6k}.json and .metrics.csv, their
    _on_TOSCA_r / _on_SCAPE files and faust_unsup_dfn_wks_vanilla_6k_step4500.json."""
    base = {"faust_unsup_dfn_wks_vanilla_6k": "faust_unsup_dfn_wks_vanilla",
            "faust_unsup_dfn_wks_feature_6k": "faust_unsup_dfn_wks_feature"}
    assert all(load(r)["meta"]["warm_start_step"] == 3000 and load(r)["meta"]["step"] == 6000 for r in base)
    hv, hf = (train_hours(load(r), load(b)) for r, b in base.items())
    has(f"one core each beside the other ({hv:.2f} h and {hf:.2f} h for the 3000 new steps)")
    log = training_log("faust_unsup_dfn_wks_vanilla_6k")
    low = min(log, key=lambda r: r["loss"])
    nxt = log[log.index(low) + 1]
    late = [r["loss"] for r in log if r["step"] > 5000]
    assert round(statistics.mean(late), -1) == 70 and min(late) > 60  # "about 70, where it stayed to 6000"
    has(f"lowest logged value {low['loss']:.2f} at step {low['step']:.0f}) and then collapsed within ten steps "
        f"({nxt['loss']:.0f} at step {nxt['step']:.0f}) back to the plateau")
    v6, v3 = load("faust_unsup_dfn_wks_vanilla_6k"), _m("faust_unsup_dfn_wks_vanilla")
    has(f"reads FM {v6['mean']['fm_error']:.2f} / NN {v6['mean']['nn_error']:.2f} (swap forgiven "
        f"{fn(v6['mean'], SYM)}; {sum(p['fm_error'] > 20 for p in v6['pairs'])} of 190 pairs above 20 with FM), "
        f"against {fn(v3)} at 3000")
    flog = training_log("faust_unsup_dfn_wks_feature_6k")
    spike = max(flog, key=lambda r: r["loss"])
    fw = _windows("faust_unsup_dfn_wks_feature_6k")
    assert 5.5 < fw[4500]["mean_loss"] < 7  # "from about 6" (6.74 over steps 4250-4500)
    has(f"a spike at step {spike['step']:.0f} ({spike['loss']:.1f}, from about 6) and recovered "
        f"({fw[5500]['mean_loss']:.1f} over steps 5250-5500; {flog[-1]['loss']:.1f} the single value logged at step "
        f"{flog[-1]['step']:.0f}, {fw[6000]['mean_loss']:.2f} the mean over its last 250 steps)")
    f6 = load("faust_unsup_dfn_wks_feature_6k")
    five = {"tr_reg_081", "tr_reg_083", "tr_reg_086", "tr_reg_093", "tr_reg_096"}
    cross = [p for p in f6["pairs"] if len({p["shape1"], p["shape2"]} & five) == 1]
    among = [p for p in f6["pairs"] if not {p["shape1"], p["shape2"]} & five]
    assert all(any(p[k] > 20 for k in KEYS) == (p in cross) for p in f6["pairs"])
    assert all(p[k] > 20 for p in cross for k in KEYS)
    has(f"it reads {_fmnn(f6['mean'])} (median {medians(f6['pairs'])}; swap forgiven {fn(f6['mean'], SYM)}), and "
        f"the {len(cross)} pairs between the two groups are the {len(cross)} pairs above 20")
    f3 = [p for p in load("faust_unsup_dfn_wks_feature")["pairs"] if not {p["shape1"], p["shape2"]} & five]
    assert _mean(among, "fm_error") < _mean(f3, "fm_error") and _mean(among, "nn_error") > _mean(f3, "nn_error")
    has(f"On the {len(among)} pairs among the fifteen it reads {means(among)}, a better FM than the 3000-iteration "
        f"model's on the same pairs ({means(f3)}) and a worse NN")

    def on(row):
        return f"{fn(_m(f'{row}_on_TOSCA_r'))} and {fn(_m(f'{row}_on_SCAPE'))}"

    has(f"the modified row {on('faust_unsup_dfn_wks_feature_6k')} (at 3000: {on('faust_unsup_dfn_wks_feature')}), "
        f"the vanilla row {on('faust_unsup_dfn_wks_vanilla_6k')} (at 3000: {on('faust_unsup_dfn_wks_vanilla')})")
    snap = load("faust_unsup_dfn_wks_vanilla_6k_step4500")
    pv = runpy_mod.ROWS["faust_unsup_dfn_wks_vanilla"][3]
    assert snap["meta"]["step"] == 4500 and round(snap["mean"]["fm_error"], 1) == pv[0]
    has(f"reads {_fmnn(snap['mean'])} (median {medians(snap['pairs'])}; swap forgiven {fn(snap['mean'], SYM)}). "
        f"That is the paper's vanilla FM of {pv[0]}, with an NN far below its {pv[1]}")


def test_results_md_wks_vanilla_decay_paragraph_is_the_rows_results_and_log():
    """"With a decayed rate the vanilla WKS model keeps its low-loss state": the new steps' hours,
    the log's largest value and median gradient norm after 3250, the result (medians, shares under
    5, NN <= FM on every pair, swap-forgiven, pose-8 groups), against the paper's vanilla, the
    step-4500 snapshot, the paper's modified ratio, and the xyz vanilla row. Backed by
    faust_unsup_dfn_wks_vanilla_6k_decay.json / .metrics.csv and the rows it is set against."""
    row = "faust_unsup_dfn_wks_vanilla_6k_decay"
    res = load(row)
    m, pairs = res["mean"], res["pairs"]
    has(f"The 3000 new steps took {train_hours(load(row), load('faust_unsup_dfn_wks_vanilla')):.2f} h on one core")
    after = [r for r in training_log(row) if r["step"] > 3250]
    has(f"its largest logged value after step 3250 is {max(r['loss'] for r in after):.2f}, and its median gradient "
        f"norm there is {statistics.median(r['grad_norm'] for r in after):.0f}")
    assert all(p["nn_error"] < 5 for p in pairs) and all(p["nn_error"] <= p["fm_error"] for p in pairs)
    pose8, rest = _pose8_split(pairs)
    has(f"**FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}** (median {medians(pairs)}) on all 190 pairs. FM is under 5 "
        f"on {_share(pairs, lambda p: p['fm_error'] < 5)} of the pairs and NN on all of them",
        f"The swap-forgiven errors ({fn(m, SYM)}) show few left-right swaps, and the pose-8 pairs read like the "
        f"others ({means(pose8)} against {means(rest)})")
    pv, pm = runpy_mod.ROWS[row][3], runpy_mod.ROWS["faust_unsup_dfn_wks_feature"][3]
    has(f"That is {100 * (1 - m['fm_error'] / pv[0]):.1f} % below the paper's vanilla FM of {pv[0]} and "
        f"{100 * (1 - m['nn_error'] / pv[1]):.0f} % below its vanilla NN of {pv[1]}, close to the step-4500 snapshot "
        f"above ({fn(_m('faust_unsup_dfn_wks_vanilla_6k_step4500'))})",
        f"Its NN / FM is {m['nn_error'] / m['fm_error']:.2f}, the paper's ratio for its *modified* DiffusionNet "
        f"({pm[1]} / {pm[0]}), not its vanilla one ({pv[1]} / {pv[0]})",
        f"at the constant rate ({_fmnn(_m('faust_unsup_dfn_wks_vanilla'))}) is a failed FM")
    assert f"{m['nn_error'] / m['fm_error']:.2f}" == f"{pm[1] / pm[0]:.2f}"
    xyz = load("faust_unsup_dfn_vanilla")
    has(f"(`faust_unsup_dfn_vanilla`: {fn(xyz['mean'])}, median {medians(xyz['pairs'])})")


def test_results_md_wks_feature_decay_paragraph_is_the_rows_results_and_log():
    """"With the same schedule, the paper's loss still breaks down.": the new steps' hours, where
    the log broke (gradient norms from about 30 to over 1000 from 3570, the largest), its 250-step
    means from 3750 to 5000, the result with its six mirrored shapes and the split of the fourteen
    against the 3000-iteration model, and the generalisation results. Backed by
    faust_unsup_dfn_wks_feature_6k_decay.json / .metrics.csv / _on_TOSCA_r / _on_SCAPE and
    faust_unsup_dfn_wks_feature.json (and its _on_ files)."""
    row = "faust_unsup_dfn_wks_feature_6k_decay"
    log = training_log(row)
    broke = next(r["step"] for r in log if r["grad_norm"] > 100)
    big = next(r["step"] for r in log if r["grad_norm"] > 1000)
    assert round(statistics.median(r["grad_norm"] for r in log if r["step"] < broke), -1) == 30
    assert big - broke == 30 and sum(r["grad_norm"] > 1000 for r in log if r["step"] > big) > 10
    has(f"and then broke at step {broke:.0f}, earlier than at the constant rate "
        f"({max(training_log('faust_unsup_dfn_wks_feature_6k'), key=lambda r: r['loss'])['step']:.0f}): gradient norms from "
        f"about 30 to over 1000 ({big:.0f} onwards; up to {max(r['grad_norm'] for r in log):.0f})")
    mid = [x["mean_loss"] for e, x in _windows(row).items() if 3750 <= e <= 5000]
    has(f"the 250-step mean loss at {min(mid):.1f} to {max(mid):.1f} from 3750 to 5000")
    res = load(row)
    new_hours = train_hours(res, load("faust_unsup_dfn_wks_feature"))
    assert res["meta"]["warm_start_step"] == 3000
    has(f"{new_hours:.1f} h of wall time for the 3000 new steps")
    six = {"tr_reg_081", "tr_reg_083", "tr_reg_086", "tr_reg_091", "tr_reg_093", "tr_reg_096"}

    def among(pairs):
        return [p for p in pairs if not {p["shape1"], p["shape2"]} & six]

    rest, rest3 = among(res["pairs"]), among(load("faust_unsup_dfn_wks_feature")["pairs"])
    has(f"**FM {res['mean']['fm_error']:.2f} / NN {res['mean']['nn_error']:.2f}** (median {medians(res['pairs'])}; "
        f"swap forgiven {fn(res['mean'], SYM)}), six test shapes",
        f"whose {len(rest)} pairs among themselves read {means(rest)}, against {means(rest3)} at 3000")
    cross = [p for p in res["pairs"] if len({p["shape1"], p["shape2"]} & six) == 1]
    assert _mean(cross, "fm_error") > 3 * _mean(rest, "fm_error")  # mirrored against the others
    has(f"TOSCA_r {fn(_m(row + '_on_TOSCA_r'))}, SCAPE {fn(_m(row + '_on_SCAPE'))} (at 3000: "
        f"{fn(_m('faust_unsup_dfn_wks_feature_on_TOSCA_r'))} and {fn(_m('faust_unsup_dfn_wks_feature_on_SCAPE'))})")


def test_results_md_wks_pw1_decay_paragraph_is_the_rows_results_and_log():
    """"With the same schedule, the properness term reaches the paper's FM": the park step, the
    log's largest value after 3250 and gradient norms, the result (medians, against the paper, the
    NN miss, largest errors, NN <= FM on every pair, swap-forgiven, pose-8 groups), against its
    3000-iteration model and the vanilla decay row. Backed by
    faust_unsup_dfn_wks_feature_pw1_6k_decay.json / .metrics.csv, faust_unsup_dfn_wks_feature_pw1.json,
    faust_unsup_dfn_wks_vanilla_6k_decay.json and the parked log's history."""
    row = "faust_unsup_dfn_wks_feature_pw1_6k_decay"
    res, base, van = load(row), _m("faust_unsup_dfn_wks_feature_pw1"), _m("faust_unsup_dfn_wks_vanilla_6k_decay")
    m, pairs = res["mean"], res["pairs"]
    log = [r for r in training_log(row) if r["step"] > 3000]
    has(f"its largest logged value after step 3250 is {max(r['loss'] for r in log if r['step'] > 3250):.2f}, its "
        f"median gradient norm {statistics.median(r['grad_norm'] for r in log):.0f}, the largest "
        f"{max(r['grad_norm'] for r in log):.0f};")
    pfm, pnn = res["meta"]["paper_fm_nn"]
    has(f"It reads **FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}** (median {medians(pairs)}) on all 190 pairs: FM "
        f"{100 * (1 - m['fm_error'] / pfm):.1f} % below the paper's {pfm}, NN {100 * (m['nn_error'] / pnn - 1):.1f} % "
        f"above its {pnn} ({m['nn_error']:.3f}), and NN {m['nn_error'] / m['fm_error']:.2f}x FM. So it misses the NN "
        f"target by {m['nn_error'] - pnn:.3f}")
    assert m["nn_error"] > pnn and all(p["nn_error"] <= p["fm_error"] for p in pairs)
    top = [max(p[k] for p in pairs) for k in KEYS]
    pose8, rest = _pose8_split(pairs)
    assert max(top) < 5
    has(f"(largest FM {top[0]:.2f}, largest NN {top[1]:.2f})", f"the swap-forgiven errors are {fn(m, SYM)}",
        f"the pose-8 pairs read like the others ({means(pose8)} against {means(rest)})",
        f"Against its own 3000-iteration model ({fn(base)}) the longer run leaves FM where it was and lowers NN by "
        f"{base['nn_error'] - m['nn_error']:.2f}",
        f"{fn(van)}) it is {100 * (1 - m['fm_error'] / van['fm_error']):.0f} % lower on FM and "
        f"{100 * (1 - m['nn_error'] / van['nn_error']):.0f} % lower on NN")
    assert abs(base["fm_error"] - m["fm_error"]) < 0.02
    has(f"Its 3000 new steps ran over two sessions (parked at {last_park(row)})")


def test_results_md_seed_and_deltaconv_paragraphs_training_notes():
    """The training notes the seeds and DeltaConv paragraphs' own tests leave out: the seeds' hours
    (1.6 h each), the decay seeds' park step, the vanilla DeltaConv's park step and its fmap reading
    a fifth of the features (completeness), the modified DeltaConv's hours on two threads. Backed by
    the rows' result files and the committed versions of their parked logs."""
    seeds = [f"faust_unsup_dfn_wks_feature_pw1_seed{s}" for s in (1, 2)]
    assert len({f"{train_hours(load(r)):.1f}" for r in seeds}) == 1
    has(f"with seeds 1 and 2 (each seed sets the initial weights, the order of the training pairs and the "
        f"augmentation), {train_hours(load(seeds[0])):.1f} h each on one core beside the other")
    dc = "faust_unsup_deltaconv_vanilla"
    assert round(1 / _m(dc)["completeness1"]) == 5
    has("the fmap reads a fifth of them and NN all of them")
    ours = load("faust_unsup_deltaconv_ours")
    assert ours["meta"]["config"]["threads"] == 2
    has(f"--threads 2`; {train_hours(load('faust_unsup_deltaconv_ours')):.1f} h over two sessions, all but the first 100")
    parks = {last_park(f"faust_unsup_dfn_wks_feature_pw1_6k_decay_seed{s}") for s in (1, 2)}
    assert len(parks) == 1
    has(f"each on one core beside the other, over two sessions, parked at {parks.pop()})",
        f"1.4 h on one thread over two sessions, parked at {last_park(dc)} and resumed")


def test_results_md_pw1_9k_decay_paragraph_is_the_rows_results():
    """"Three thousand more iterations do not close it either.": the 9000-iteration continuation
    of the decay row (seed 0): its schedule, its new and total hours, its means and medians, the
    pairs it lowers against the 6000 model, NN against the paper, NN over FM and its per-pair
    share, its largest errors, completeness, the loss windows, and the seven models' lowest NN.
    Backed by the rows' result files and metrics."""
    row, base = "faust_unsup_dfn_wks_feature_pw1_9k_decay", "faust_unsup_dfn_wks_feature_pw1_6k_decay"
    res, first = load(row), load(base)
    m, f0, pairs, cfg = res["mean"], first["mean"], res["pairs"], res["meta"]["config"]
    assert res["meta"]["step"] == 9000 and res["meta"]["warm_start_step"] == 6000 == first["meta"]["step"]
    assert cfg["warm_start"] == f"{base}.pt" and len(pairs) == 190 and cfg["threads"] == 1 and cfg["seed"] == 0
    assert cfg["lr"] * cfg["lr_decay"] ** (6000 // cfg["lr_decay_every"]) == 1.25e-4
    assert cfg["lr"] * cfg["lr_decay"] ** (8000 // cfg["lr_decay_every"]) == 6.25e-5
    new = (res["meta"]["train_seconds"] - first["meta"]["train_seconds"]) / 3600
    assert [(p["shape1"], p["shape2"]) for p in pairs] == [(p["shape1"], p["shape2"]) for p in first["pairs"]]
    lower = [sum(p[k] < q[k] for p, q in zip(pairs, first["pairs"])) for k in ("fm_error", "nn_error")]
    pnn = runpy_mod.ROWS[row][3][1]
    assert f"{m['fm_error']:.2f}" == f"{f0['fm_error']:.2f}" and m["nn_error"] > f0["nn_error"] > pnn
    has(f"the 3000 new iterations took {new:.1f} h on one thread in one session, beside another job, and the "
        f"table's {train_hours(res):.1f} h counts the first 6000 too",
        f"**{_fmnn(m)}** (median {medians(pairs)}) on all 190 pairs: FM where it was (lower on {lower[0]} of the 190 "
        f"pairs) and NN up by {m['nn_error'] - f0['nn_error']:.2f} (lower on only {lower[1]}), "
        f"{100 * (m['nn_error'] / pnn - 1):.1f} % above the paper's {pnn}",
        f"NN is {m['nn_error'] / m['fm_error']:.2f}x FM and at or below FM on every pair (largest FM "
        f"{max(p['fm_error'] for p in pairs):.2f}, largest NN {max(p['nn_error'] for p in pairs):.2f})",
        f"completeness falls a little ({f0['completeness1']:.3f} -> {m['completeness1']:.3f})")
    assert all(p["nn_error"] <= p["fm_error"] for p in pairs)
    w, w0 = _windows(row), _windows(base)
    has(f"(250-step means {w[6250]['mean_loss']:.2f} over steps 6000-6250 and {w[9000]['mean_loss']:.2f} over the last "
        f"250, against {w0[6000]['mean_loss']:.2f} at the end of the 6000-iteration row)")
    assert w[9000]["mean_loss"] < w0[6000]["mean_loss"]
    recipe = [row, base, "faust_unsup_dfn_wks_feature_pw1"] + [
        f"faust_unsup_dfn_wks_feature_pw1{x}_seed{s}" for x in ("", "_6k_decay") for s in (1, 2)]
    nns = {r: _m(r)["nn_error"] for r in recipe}
    assert len(nns) == 7 and min(nns, key=nns.get) == base
    has(f"the decay row's {f0['nn_error']:.2f} at 6000 iterations stays the lowest NN of this recipe over its seven models",
        f"and 3000 more iterations of seed 0 raise its NN to {m['nn_error']:.2f} (`{row}`)")
