"""docs/results.md from the FAUST_r supervised xyz DiffusionNet paragraph to the end of the page
(the supervised DiffusionNet and DGCNN rows, the generalisation section, Table 1's xyz
DiffusionNet rows and the rows with the explicit properness term): every number the prose quotes
is recomputed from the committed files (``experiments/results``, the git history where the page
quotes an overwritten result, the rotation probe's output for the bounding-box extents)."""

import contextlib
import importlib
import io
import re
import statistics

import pytest

pytest.importorskip("torch")

from results_page import SYM, flat_page, fn, load, means, medians, train_hours, training_log  # noqa: E402
from test_experiments_run import _mean, _pose8_split, _result_in_history, _share, runpy_mod  # noqa: E402

report = importlib.import_module("report")  # experiments/report.py (test_experiments_run puts experiments/ on sys.path)

POSE7 = ("tr_reg_087", "tr_reg_097")


def _gen(row, dataset):
    """The committed result of ``run.py eval ROW --on DATASET``, on all the set's pairs."""
    res = load(f"{row}_on_{dataset}")
    assert res["meta"]["row"] == row and res["meta"]["dataset"] == dataset
    assert len(res["pairs"]) == res["meta"]["n_pairs_total"]
    return res


def _n(pairs, test):
    return sum(map(test, pairs))


def _with(pairs, shapes):
    """The pairs with one of ``shapes`` and the others."""
    hit = [p for p in pairs if {p["shape1"], p["shape2"]} & set(shapes)]
    return hit, [p for p in pairs if p not in hit]


def _failing_shape(pairs, key):
    """``(shape, n)``: the one shape that all pairs above 20 with ``key`` share, each of whose
    pairs is above 20 (the page's "the 19 pairs of `mesh055`")."""
    bad = [p for p in pairs if p[key] > 20]
    (shape,) = set.intersection(*({p["shape1"], p["shape2"]} for p in bad))
    assert bad == [p for p in pairs if shape in (p["shape1"], p["shape2"])]
    return shape, len(bad)


def _loss_falls_to_the_end(row):
    windows = [w["mean_loss"] for w in report.loss_windows(row)]
    return windows[-1] == min(windows)


def _step_seconds(row, after=0):
    """Seconds per iteration between the logged steps of a row's committed training log."""
    rows = [(int(r["step"]), float(r["seconds"])) for r in training_log(row)]
    return [(s1 - s0) / (t1 - t0) for (t0, s0), (t1, s1) in zip(rows, rows[1:]) if t1 > after]


def test_results_md_faust_sup_dfn_paragraph_is_the_rows_results():
    """"FAUST_r supervised (xyz DiffusionNet, all 190 pairs)": the properness and vanilla rows at
    their planned 3000 iterations, on one core each (their hours, the pauses as long gaps of their
    logs), their means, medians and shares against the paper's, the vanilla row's failures on the
    pose-8 shapes, the NN / FM ratio, and both losses still falling at 3000
    (faust_sup_dfn_{feature,vanilla}.json and .metrics.csv; the stop values are the git history's,
    checked by test_results_md_overwritten_results_are_the_git_history)."""
    flat = flat_page()
    f, v = load("faust_sup_dfn_feature"), load("faust_sup_dfn_vanilla")
    for res, properness in ((f, "feature"), (v, "none")):
        cfg = res["meta"]["config"]
        assert res["meta"]["step"] == cfg["iterations"] == 3000 and len(res["pairs"]) == 190
        assert cfg["loss"] == "supervised" and cfg["properness"] == properness and cfg["threads"] == 1
        step = _step_seconds(res["meta"]["row"])
        assert max(step) > 10 * statistics.median(step)  # the paused minutes, "the long gaps in the `seconds` column"
    assert f"one core each, {train_hours(v):.1f} h and {train_hours(f):.1f} h of wall time" in flat
    fp, vp = f["pairs"], v["pairs"]
    pf, pv = f["meta"]["paper_fm_nn"], v["meta"]["paper_fm_nn"]
    assert _n(fp, lambda p: p["fm_error"] > 20) == 0
    assert (f"The properness model reads FM {f['mean']['fm_error']:.2f} / NN {f['mean']['nn_error']:.2f} (median "
            f"{medians(f['pairs'])}; {_share(fp, lambda p: p['fm_error'] < 5)} of the pairs under 5 with FM, none above 20) "
            f"against the paper's {pf[0]} / {pf[1]}; the vanilla model FM {v['mean']['fm_error']:.2f} / NN "
            f"{v['mean']['nn_error']:.2f} (median {medians(v['pairs'])}; {_share(vp, lambda p: p['fm_error'] > 20)} of its "
            f"pairs above 20) against {pv[0]} / {pv[1]}") in flat
    assert round(5 * _n(vp, lambda p: p["fm_error"] > 20) / len(vp)) == 1  # "fails on a fifth of the pairs"
    assert pf[0] == pv[0] and f"are close ({pf[0]} both)" in flat
    worst = report.worst_shapes(vp)
    about = {round(_mean([p for p in vp if s in (p["shape1"], p["shape2"])], "fm_error")) for s in worst}
    assert set(worst) == set(runpy_mod.FAUST_POSE8_TEST) and len(about) == 1
    assert f"concentrate on `{worst[0]}` and `{worst[1]}` (mean FM about {about.pop()})" in flat
    assert _loss_falls_to_the_end("faust_sup_dfn_feature") and _loss_falls_to_the_end("faust_sup_dfn_vanilla")
    assert "Both losses were still falling at 3000" in flat
    fm, nn = f["mean"]["fm_error"], f["mean"]["nn_error"]
    assert pf[1] <= pf[0] and nn > fm  # "the opposite of the paper's claim"
    assert (f"The NN column of the properness model is {nn / fm:.1f}x its FM column, the opposite of the paper's "
            f"claim (NN {pf[1]} <= FM {pf[0]})") in flat
    assert f"far better than the vanilla features' {v['mean']['nn_error']:.2f}" in flat


def test_results_md_faust_sup_dgcnn_paragraph_is_the_rows_results():
    """"FAUST_r supervised, modified DGCNN": the modified row (hours, threads, step time, means and
    medians against the paper's, the share above 20, the pose-8 split, the NN / FM ratio and share,
    the swap-forgiven means, its loss still falling) and the vanilla row beside it (the same, and the
    modifications' effect against the paper's), from faust_sup_dgcnn_{ours,vanilla}.json, the
    report's pose-8 split and faust_sup_dgcnn_ours.metrics.csv (the step-2500 values are in
    test_results_md_history_quotes_without_a_named_commit_are_the_git_history)."""
    flat = flat_page()
    o, v = load("faust_sup_dgcnn_ours"), load("faust_sup_dgcnn_vanilla")
    for res, properness in ((o, "feature"), (v, "none")):
        cfg = res["meta"]["config"]
        assert res["meta"]["step"] == 3000 and len(res["pairs"]) == 190 and cfg["extractor"] == "dgcnn"
        assert cfg["loss"] == "supervised" and cfg["properness"] == properness and cfg["smooth"] == (properness != "none")
        assert cfg["input"] == "xyz" and cfg["threads"] == 2
    assert 1.5 <= statistics.median(_step_seconds("faust_sup_dgcnn_ours", after=400)) <= 2
    assert f"3000 iterations in one session ({train_hours(o):.1f} h: the first 400 on one core" in flat
    om, vm, op, vp = o["mean"], v["mean"], o["pairs"], v["pairs"]
    po, pv = o["meta"]["paper_fm_nn"], v["meta"]["paper_fm_nn"]
    assert (f"**FM {om['fm_error']:.2f} / NN {om['nn_error']:.2f}** (median {medians(o['pairs'])}) against the paper's "
            f"{po[0]} / {po[1]}") in flat
    assert f"{_share(op, lambda p: p['fm_error'] > 20)} of the pairs are above 20 with FM" in flat
    (o8, orest), (v8, vrest) = _pose8_split(op), _pose8_split(vp)
    assert f"pairs read {means(o8)} against {means(orest)} for the other {len(orest)} (the pose-8 table)" in flat
    below = _share(op, lambda p: p["nn_error"] <= p["fm_error"])
    assert (f"But the NN column is {om['nn_error'] / om['fm_error']:.1f}x the FM column, and NN is at or below FM on "
            f"{below} of the pairs") in flat
    fdfn = load("faust_sup_dfn_feature")["mean"]
    assert fdfn["nn_error"] > 1.1 * fdfn["fm_error"] and om["nn_error"] > 1.1 * om["fm_error"]  # the target missed
    assert f"as for the supervised DiffusionNet row above ({fn(fdfn)})" in flat
    assert (f"takes the NN column from {om['nn_error']:.2f} to {om['nn_error_sym']:.2f} and the FM column from "
            f"{om['fm_error']:.2f} to {om['fm_error_sym']:.2f}") in flat
    assert _loss_falls_to_the_end("faust_sup_dgcnn_ours")
    assert "The loss was still falling at 3000 (the log: `experiments/results/faust_sup_dgcnn_ours.metrics.csv`)" in flat
    assert f"sessions ({train_hours(v):.1f} h alone with two threads; parked at 2500 and resumed)" in flat
    assert (f"**FM {vm['fm_error']:.2f} / NN {vm['nn_error']:.2f}** (median {medians(v['pairs'])}) against the paper's "
            f"{pv[0]} / {pv[1]}") in flat
    med_o, med_v = (statistics.median(p["fm_error"] for p in r["pairs"]) for r in (o, v))
    assert med_v < med_o
    assert (f"Its FM column is close to the modified row's ({om['fm_error']:.2f}; its median is lower, {med_v:.2f} "
            f"against {med_o:.2f})") in flat
    assert _n(vp, lambda p: p["nn_error"] <= p["fm_error"]) == 0
    assert f"its NN column is {vm['nn_error'] / vm['fm_error']:.1f}x its FM, with NN at or below FM on no pair" in flat
    assert round(vm["nn_error"] / om["nn_error"]) == 2  # "roughly halve the NN error"
    assert (f"as in the paper ({pv[0]} / {pv[1]} -> {po[0]} / {po[1]}), the modifications leave the fmap about where it "
            f"was and roughly halve the NN error ({vm['nn_error']:.2f} -> {om['nn_error']:.2f}); they do not close the "
            f"gap ({om['nn_error'] / om['fm_error']:.1f}x)") in flat
    assert (f"({means(v8)} against {means(vrest)} for the other {len(vrest)}, the pose-8 table; the modified row reads "
            f"{means(o8)} and {means(orest)})") in flat


def test_results_md_generalisation_wks_feature_paragraph_is_the_results():
    """The opening "Generalisation." paragraph: the WKS feature-properness model on TOSCA_r's humans
    and SCAPE (NN kept, the SCAPE mean far above its median), the model with the explicit term on
    both (the FM following the NN, no TOSCA_r pair above 20, SCAPE's failures the 19 pairs of
    mesh055 for both models) and the two compared
    (faust_unsup_dfn_wks_feature{,_pw1}_on_{TOSCA_r,SCAPE}.json)."""
    flat = flat_page()
    wt, ws = _gen("faust_unsup_dfn_wks_feature", "TOSCA_r"), _gen("faust_unsup_dfn_wks_feature", "SCAPE")
    pt, ps = _gen("faust_unsup_dfn_wks_feature_pw1", "TOSCA_r"), _gen("faust_unsup_dfn_wks_feature_pw1", "SCAPE")
    w_med_nn = statistics.median(p["nn_error"] for p in ws["pairs"])
    assert ws["mean"]["nn_error"] > 2 * w_med_nn  # "mean far above median"
    assert (f"TOSCA_r human pairs NN {wt['mean']['nn_error']:.2f} (FM {wt['mean']['fm_error']:.2f}), SCAPE's original "
            f"meshes NN {ws['mean']['nn_error']:.2f} with a median of {w_med_nn:.2f} (FM {ws['mean']['fm_error']:.2f})"
            ) in flat
    assert pt["meta"]["eval_threads"] == 1 and pt["meta"]["step"] == 3000
    assert _n(pt["pairs"], lambda p: max(p["fm_error"], p["nn_error"]) > 20) == 0
    assert (f"TOSCA_r FM {pt['mean']['fm_error']:.2f} / NN {pt['mean']['nn_error']:.2f} (median {medians(pt['pairs'])}; no pair "
            f"above 20), SCAPE {fn(ps['mean'])} (median {medians(ps['pairs'])})") in flat
    shape, n = _failing_shape(ps["pairs"], "fm_error")
    assert _failing_shape(ps["pairs"], "nn_error") == (shape, n) == _failing_shape(ws["pairs"], "nn_error")
    assert f"Its SCAPE failures are the {n} pairs of `{shape}`, the same shape as the model without the term" in flat
    assert pt["mean"]["fm_error"] < wt["mean"]["fm_error"] and ps["mean"]["fm_error"] < ws["mean"]["fm_error"]
    assert (f"the NN is worse on TOSCA_r ({pt['mean']['nn_error']:.2f} against {wt['mean']['nn_error']:.2f}) and "
            f"slightly worse on SCAPE's mean ({ps['mean']['nn_error']:.2f} against {ws['mean']['nn_error']:.2f})") in flat


def test_results_md_generalisation_wks_vanilla_paragraph_is_the_results():
    """The vanilla WKS model's generalisation (its 3000-iteration model, seconds a pair, means and
    medians, TOSCA_r's swap-forgiven NN) against the feature-properness model's (NN under 5, pairs
    above 20, mesh055's NN, and the means without each model's two worst shapes as the
    generalisation distribution table gives them), from
    faust_unsup_dfn_wks_{vanilla,feature}_on_{TOSCA_r,SCAPE}.json."""
    flat = flat_page()
    vt, vs = _gen("faust_unsup_dfn_wks_vanilla", "TOSCA_r"), _gen("faust_unsup_dfn_wks_vanilla", "SCAPE")
    wt, ws = _gen("faust_unsup_dfn_wks_feature", "TOSCA_r"), _gen("faust_unsup_dfn_wks_feature", "SCAPE")
    assert vt["meta"]["step"] == vs["meta"]["step"] == 3000
    assert vt["meta"]["eval_threads"] == vs["meta"]["eval_threads"] == 2
    assert (f"--on TOSCA_r --threads 2`, and `--on SCAPE`, {vt['mean']['seconds']:.1f} and {vs['mean']['seconds']:.1f} "
            "s a pair alone)") in flat
    assert (f"TOSCA_r FM {vt['mean']['fm_error']:.2f} / NN {vt['mean']['nn_error']:.2f} (median {medians(vt['pairs'])}; "
            f"{vt['mean']['nn_error_sym']:.2f} for NN with a left-right swap forgiven), SCAPE {fn(vs['mean'])} (median "
            f"{medians(vs['pairs'])})") in flat

    def count(res, key, test):
        return _n(res["pairs"], lambda p: test(p[key]))

    assert count(vt, "nn_error", lambda e: e < 5) == 0
    assert (f"better on TOSCA_r ({wt['mean']['nn_error']:.2f}; NN under 5 on {count(wt, 'nn_error', lambda e: e < 5)} "
            f"of {len(wt['pairs'])} pairs against none)") in flat
    med = {r: statistics.median(p["nn_error"] for p in res["pairs"]) for r, res in (("w", ws), ("v", vs))}
    assert (f"(median {med['w']:.2f} against {med['v']:.2f}, NN under 5 on {count(ws, 'nn_error', lambda e: e < 5)} of "
            f"{len(ws['pairs'])} pairs against {count(vs, 'nn_error', lambda e: e < 5)})") in flat
    assert count(vs, "nn_error", lambda e: e > 20) == 0
    assert (f"its SCAPE mean ({ws['mean']['nn_error']:.2f} against {vs['mean']['nn_error']:.2f}) is held up by "
            f"{count(ws, 'nn_error', lambda e: e > 20)} pairs above 20, where the vanilla model has none") in flat
    assert (f"on SCAPE its FM is worse ({ws['mean']['fm_error']:.2f} against {vs['mean']['fm_error']:.2f}, "
            f"{count(ws, 'fm_error', lambda e: e > 20)} pairs above 20 against {count(vs, 'fm_error', lambda e: e > 20)})"
            ) in flat
    shape, n = _failing_shape(ws["pairs"], "nn_error")
    hit, _ = _with(ws["pairs"], [shape])
    assert (f"Those {n} pairs are the {n} pairs of one shape, `{shape}` (NN {_mean(hit, 'nn_error'):.2f} over its "
            "pairs)") in flat

    def without_worst(res):
        worst = report.worst_shapes(res["pairs"])
        return worst, means(_with(res["pairs"], worst)[1])

    (w1, w2), wrest = without_worst(ws)
    (v1, v2), vrest = without_worst(vs)
    assert (f"without the pairs of its two worst shapes ({w1} and {w2}) the modified model reads {wrest}, and the "
            f"vanilla one without its own two ({v1} and {v2}) {vrest}") in flat


def test_results_md_generalisation_wks_6k_decay_rows_are_the_results():
    """The two WKS rows continued with the decayed rate to 6000 iterations, on TOSCA_r and SCAPE:
    slightly worse than the 3000-iteration model with the term, mesh055's 19 SCAPE pairs and
    michael5's 7 TOSCA_r pairs above 20, while on FAUST_r the continued model with the term is
    better (faust_unsup_dfn_wks_{vanilla,feature_pw1}_6k_decay{,_on_TOSCA_r,_on_SCAPE}.json,
    faust_unsup_dfn_wks_feature_pw1_on_{TOSCA_r,SCAPE}.json)."""
    flat = flat_page()
    pt, ps = _gen("faust_unsup_dfn_wks_feature_pw1", "TOSCA_r"), _gen("faust_unsup_dfn_wks_feature_pw1", "SCAPE")
    dt, ds = _gen("faust_unsup_dfn_wks_vanilla_6k_decay", "TOSCA_r"), _gen("faust_unsup_dfn_wks_vanilla_6k_decay", "SCAPE")
    qt, qs = (_gen("faust_unsup_dfn_wks_feature_pw1_6k_decay", "TOSCA_r"),
              _gen("faust_unsup_dfn_wks_feature_pw1_6k_decay", "SCAPE"))
    for res in (dt, ds, qt, qs):
        assert res["meta"]["step"] == 6000
    for worse, base in ((dt, pt), (ds, ps), (qt, pt), (qs, ps)):  # "slightly worse", "a little worse"
        assert all(worse["mean"][k] > base["mean"][k] for k in ("fm_error", "nn_error"))
    assert (f"TOSCA_r FM {dt['mean']['fm_error']:.2f} / NN {dt['mean']['nn_error']:.2f} (median {medians(dt['pairs'])}), SCAPE "
            f"{fn(ds['mean'])} (median {medians(ds['pairs'])}), against {fn(pt['mean'])} and {fn(ps['mean'])}") in flat
    shape, n = _failing_shape(ds["pairs"], "fm_error")
    assert _failing_shape(ds["pairs"], "nn_error") == (shape, n)
    bad = [p for p in dt["pairs"] if max(p["fm_error"], p["nn_error"]) > 20]
    (who,) = set.intersection(*({p["shape1"], p["shape2"]} for p in bad))
    fms = [p["fm_error"] for p in bad]
    assert (f"Its SCAPE failures are again the {n} pairs of `{shape}`, and its {len(bad)} TOSCA_r pairs above 20 are "
            f"pairs of `{who}` (FM {min(fms):.1f} to {max(fms):.1f})") in flat
    assert _n(qt["pairs"], lambda p: max(p["fm_error"], p["nn_error"]) > 20) == 0
    shape, n = _failing_shape(qs["pairs"], "fm_error")
    assert _failing_shape(qs["pairs"], "nn_error") == (shape, n)
    assert (f"reads TOSCA_r {fn(qt['mean'])} (median {medians(qt['pairs'])}, no pair above 20) and SCAPE {fn(qs['mean'])} "
            f"(median {medians(qs['pairs'])}, the {n} pairs of `{shape}` above 20 with both maps)") in flat
    faust, faust3000 = load("faust_unsup_dfn_wks_feature_pw1_6k_decay"), load("faust_unsup_dfn_wks_feature_pw1")
    assert faust["meta"]["step"] == 6000 and len(faust["pairs"]) == 190
    assert all(faust["mean"][k] < faust3000["mean"][k] for k in ("fm_error", "nn_error"))  # "fits FAUST_r better"
    assert (f"bring its FAUST_r errors to {fn(faust['mean'])} leave it a little worse away from FAUST_r than at 3000 "
            f"({fn(pt['mean'])} and {fn(ps['mean'])})") in flat


def test_results_md_generalisation_dgcnn_tosca_paragraphs_are_the_results():
    """The modified and vanilla DGCNN on TOSCA_r's humans: both fail (more than 90 % of the
    vanilla model's pairs above 20 with either map), NN at or below FM on most pairs only with
    feature properness, the swap-forgiven means still a failure
    (faust_unsup_dgcnn_{ours,vanilla}_on_TOSCA_r.json)."""
    flat = flat_page()
    o, v = _gen("faust_unsup_dgcnn_ours", "TOSCA_r"), _gen("faust_unsup_dgcnn_vanilla", "TOSCA_r")
    assert o["meta"]["step"] == v["meta"]["step"] == 3000
    assert (f"fails on TOSCA_r's humans: FM {o['mean']['fm_error']:.2f} / NN {o['mean']['nn_error']:.2f} over the "
            f"{len(o['pairs'])} pairs") in flat
    vp = v["pairs"]
    assert v["meta"]["eval_threads"] == 1
    assert all(_n(vp, lambda p: p[k] > 20) > 0.9 * len(vp) for k in ("fm_error", "nn_error"))
    assert (f"--threads 1`, {len(vp)} pairs, {v['mean']['seconds']:.1f} s a pair beside another evaluation): FM "
            f"{v['mean']['fm_error']:.2f} / NN {v['mean']['nn_error']:.2f} (median {medians(v['pairs'])}), with more than 90 % "
            "of the pairs above 20 with either map") in flat
    below = [_n(r["pairs"], lambda p: p["nn_error"] <= p["fm_error"]) for r in (o, v)]
    assert below[0] > len(o["pairs"]) / 2 > below[1]
    assert f"NN is at or below FM on most pairs ({below[0]} of {len(o['pairs'])}), without it on {below[1]}" in flat
    assert min(v["mean"]["fm_error_sym"], v["mean"]["nn_error_sym"]) > 20  # "not the failure"
    assert f"(forgiven point by point: {fn(v['mean'], SYM)}), not the failure" in flat


def test_results_md_generalisation_dgcnn_scape_paragraphs_are_the_results():
    """The DGCNN rows on SCAPE: the validated model on the first 20 pairs (its step, properness,
    seconds a pair and the projected hours for all 190), and both 3000-iteration rows on all 190
    (seconds a pair, means and medians, no pair under 5, at least 80 % above 20, NN at or below FM)
    against the WKS model on the same pairs (faust_unsup_dgcnn_ours_val_on_SCAPE_first20.json,
    faust_unsup_dgcnn_{vanilla,ours}_on_SCAPE.json, faust_unsup_dfn_wks_feature_on_SCAPE.json)."""
    flat = flat_page()
    val = load("faust_unsup_dgcnn_ours_val_on_SCAPE_first20")
    meta = val["meta"]
    assert meta["row"] == "faust_unsup_dgcnn_ours_val" and meta["dataset"] == "SCAPE" and meta["step"] == 2000
    assert meta["eval_threads"] == 1 and len(val["pairs"]) == meta["n_pairs"] == 20
    sec, total = val["mean"]["seconds"], meta["n_pairs_total"]
    assert (f"FM {val['mean']['fm_error']:.2f} / NN {val['mean']['nn_error']:.2f} on the **first {meta['n_pairs']} of "
            f"{total} pairs only** (properness {val['mean']['properness']:.1f};") in flat
    assert (f"a 12.5k-vertex pair took {sec:.0f} s beside two other jobs, so all {total} pairs would take about "
            f"{total * sec / 3600:.1f} h, not run") in flat
    v, o = _gen("faust_unsup_dgcnn_vanilla", "SCAPE"), _gen("faust_unsup_dgcnn_ours", "SCAPE")
    w = _gen("faust_unsup_dfn_wks_feature", "SCAPE")
    for res in (v, o):
        assert res["meta"]["step"] == 3000 and res["meta"]["eval_threads"] == 1
        assert _n(res["pairs"], lambda p: min(p["fm_error"], p["nn_error"]) < 5) == 0
        assert all(_n(res["pairs"], lambda p: p[k] > 20) >= 0.8 * len(res["pairs"]) for k in ("fm_error", "nn_error"))
    assert (f"(`python experiments/run.py eval ROW --on SCAPE --threads 1`, the two side by side, "
            f"{v['mean']['seconds']:.1f} and {o['mean']['seconds']:.1f} s a pair), fail as the validated one does on its "
            f"first 20: `faust_unsup_dgcnn_vanilla` reads FM {v['mean']['fm_error']:.2f} / NN {v['mean']['nn_error']:.2f} "
            f"(median {medians(v['pairs'])}) and `faust_unsup_dgcnn_ours` {fn(o['mean'])} (median {medians(o['pairs'])}), with "
            "no pair under 5 and at least 80 % of the pairs above 20 with either map") in flat
    below = [_n(r["pairs"], lambda p: p["nn_error"] <= p["fm_error"]) for r in (o, v)]
    assert below[0] > len(o["pairs"]) / 2 > below[1]
    assert (f"the modified model's NN is at or below its FM on most pairs ({below[0]} of {len(o['pairs'])}) and the "
            f"vanilla model's on few ({below[1]} of {len(v['pairs'])})") in flat
    keys = [{(p["shape1"], p["shape2"]) for p in r["pairs"]} for r in (v, o, w)]
    assert keys[0] == keys[1] == keys[2]  # "on the same pairs"
    assert f"the WKS model, whose input does not depend on orientation, reads {fn(w['mean'])} on the same pairs" in flat


def test_results_md_generalisation_xyz_diffusionnet_paragraphs_are_the_results():
    """The modified and vanilla xyz DiffusionNet rows on TOSCA_r and SCAPE: threads and seconds a
    pair, means and medians, pairs under 5 and shares above 20, NN at or below FM, and the
    swap-forgiven TOSCA_r means (a quarter to a third off the modified row's columns), from
    faust_unsup_dfn_{feature,vanilla}_on_{TOSCA_r,SCAPE}.json."""
    flat = flat_page()
    ft, fs = _gen("faust_unsup_dfn_feature", "TOSCA_r"), _gen("faust_unsup_dfn_feature", "SCAPE")
    vt, vs = _gen("faust_unsup_dfn_vanilla", "TOSCA_r"), _gen("faust_unsup_dfn_vanilla", "SCAPE")
    for res in (ft, fs, vt, vs):
        assert res["meta"]["step"] == 3000
    assert ft["meta"]["eval_threads"] == fs["meta"]["eval_threads"] == 1
    for res in (ft, fs):
        assert _n(res["pairs"], lambda p: p["fm_error"] < 5) == 0
        assert all(_n(res["pairs"], lambda p: p[k] > 20) > 0.88 * len(res["pairs"]) for k in ("fm_error", "nn_error"))
    assert (f"the two side by side, {ft['mean']['seconds']:.1f} and {fs['mean']['seconds']:.1f} s a pair) fails the same "
            f"way: TOSCA_r's humans FM {ft['mean']['fm_error']:.2f} / NN {ft['mean']['nn_error']:.2f} (median "
            f"{medians(ft['pairs'])}), SCAPE {fn(fs['mean'])} (median {medians(fs['pairs'])}), with no pair under 5 with FM "
            "and more than 88 % of the pairs above 20 with either map") in flat

    def below(res):
        return f"{_n(res['pairs'], lambda p: p['nn_error'] <= p['fm_error'])} of {len(res['pairs'])}"

    assert f"Its NN is at or below its FM on most pairs ({below(ft)}, {below(fs)}), as for the modified DGCNN" in flat
    off = [1 - ft["mean"][f"{k}_sym"] / ft["mean"][k] for k in ("fm_error", "nn_error")]
    assert all(0.25 <= x <= 1 / 3 for x in off)
    assert f"takes a quarter to a third off each column ({fn(ft['mean'], SYM)})" in flat
    assert (f"--on TOSCA_r --threads {vt['meta']['eval_threads']}`, {vt['mean']['seconds']:.1f} s a pair beside another "
            f"evaluation, and `--on SCAPE --threads {vs['meta']['eval_threads']}`, {vs['mean']['seconds']:.1f} s a pair "
            "alone)") in flat
    assert (vt["meta"]["eval_threads"], vs["meta"]["eval_threads"]) == (1, 2)
    assert (f"TOSCA_r's humans FM {vt['mean']['fm_error']:.2f} / NN {vt['mean']['nn_error']:.2f} (median "
            f"{medians(vt['pairs'])}), SCAPE {fn(vs['mean'])} (median {medians(vs['pairs'])})") in flat
    under = {_n(r["pairs"], lambda p: p["fm_error"] < 5) for r in (vt, vs)}
    assert len(under) == 1 and all(v["mean"]["fm_error"] < f["mean"]["fm_error"] for v, f in ((vt, ft), (vs, fs)))
    assert (f"Its FM fails less than the modified row's ({ft['mean']['fm_error']:.2f} and {fs['mean']['fm_error']:.2f}), "
            f"with {under.pop()} pairs under 5 on each dataset (none for the modified row)") in flat
    s = {(r, k): _share(res["pairs"], lambda p: p[k] > 20) for r, res in (("t", vt), ("s", vs)) for k in ("fm_error", "nn_error")}
    assert (f"({s['t', 'fm_error']} and {s['s', 'fm_error']} with FM, {s['t', 'nn_error']} and {s['s', 'nn_error']} "
            "with NN)") in flat
    assert (f"Its NN is at or below its FM on few pairs ({below(vt)}, {below(vs)}) against most for the modified row "
            f"({below(ft)}, {below(fs)})") in flat
    assert f"A left-right swap forgiven on TOSCA_r gives {fn(vt['mean'], SYM)}." in flat


def test_results_md_bounding_box_extents_are_the_rotation_probes_output(monkeypatch):
    """The bounding-box extents the generalisation and xyz DiffusionNet paragraphs quote are what
    ``rotation_probe.py --extents`` (median over FAUST_r, TOSCA_r's humans, SCAPE) and
    ``--shape-extents FAUST_r tr_reg_080 tr_reg_087 tr_reg_097 tr_reg_088`` print (no result
    file: computed from the shapes; skipped without the benchmark data)."""
    import rotation_probe as rp
    from conftest import data_path

    for dataset in ("FAUST_r", "TOSCA_r", "SCAPE"):
        data_path(dataset)
    monkeypatch.setattr(rp, "DATA", data_path())
    flat = flat_page()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rp.print_extents()
    med = {m[1]: (int(m[2]), " / ".join(m.group(3, 4, 5)), m[6], m[7]) for m in re.finditer(
        r"^(\w+) +(\d+) shapes +median extent x (\S+) +y (\S+) +z (\S+) +\(largest: (\w), smallest: (\w)\)",
        out.getvalue(), re.M)}
    assert med["FAUST_r"][2:] == ("y", "z") and med["TOSCA_r"][2:] == ("z", "y") and med["SCAPE"][2] == "x"
    assert (f"{med['FAUST_r'][1]} for FAUST_r's {med['FAUST_r'][0]} shapes and {med['TOSCA_r'][1]} for TOSCA_r's "
            f"{med['TOSCA_r'][0]} humans") in flat
    assert "TOSCA_r's humans are z-up (largest extent along z, thinnest along y) where FAUST_r's are y-up" in flat
    assert f"{med['SCAPE'][1]} over its {med['SCAPE'][0]} shapes" in flat
    with contextlib.redirect_stdout(io.StringIO()):
        ext = {n: " / ".join(f"{x:.2f}" for x in rel) for n, rel in rp.print_shape_extents(
            "FAUST_r", ["tr_reg_080", *POSE7, "tr_reg_088"])}
    assert (f"{ext['tr_reg_087']} and {ext['tr_reg_097']}, against {ext['tr_reg_080']} for tr_reg_080 and "
            f"{ext['tr_reg_088']} for the turned tr_reg_088") in flat
    assert f"swapped, {ext['tr_reg_088']} for tr_reg_088 above)" in flat


def test_results_md_table1_xyz_diffusionnet_modified_row_is_the_rows_results():
    """"The xyz DiffusionNet rows of Table 1", the modified row: its training, means and medians
    against the paper's (NN within 2 % of FM), the 1300-iteration result of the git history
    (before commit 002fdea) and what the last 1700 iterations changed, its bimodal errors, the
    pose-8 and pose-7 splits (plain and swap-forgiven), the pair of the two pose-7 shapes and the
    share of each column the swaps make (faust_unsup_dfn_feature.json)."""
    flat = flat_page()
    res = load("faust_unsup_dfn_feature")
    m, pairs, paper = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    assert res["meta"]["step"] == 3000 and len(pairs) == 190 and res["meta"]["config"]["threads"] == 2
    assert (f"to its planned 3000 iterations ({train_hours(res):.1f} h alone with two threads, about "
            f"{res['meta']['train_seconds'] / 3000:.1f} s an iteration;") in flat
    windows = {w["end"]: w["mean_loss"] for w in report.loss_windows("faust_unsup_dfn_feature")}
    last = [windows[e] for e in (2250, 2500, 2750, 3000)]
    assert all(w > max(last) for e, w in windows.items() if e < 2000)  # "levelled off by 2000"
    assert (f"the loss had levelled off by 2000 (250-step means {last[0]:.2f}, {last[1]:.2f}, {last[2]:.2f} and "
            f"{last[3]:.2f} over steps 2000-3000;") in flat
    assert abs(m["nn_error"] / m["fm_error"] - 1) < 0.02
    assert (f"It reads FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (median {medians(res['pairs'])}) against the paper's "
            f"{paper[0]} / {paper[1]}: NN is within 2 % of FM") in flat
    old = _result_in_history("002fdea^", "faust_unsup_dfn_feature")
    assert old["meta"]["step"] == 1300 and len(old["pairs"]) == 190
    om = old["mean"]
    assert (f"The same row trained to 1300 iterations in an earlier session read {fn(om)} (median {medians(old['pairs'])}; its "
            "result file is in the git history before commit 002fdea") in flat
    assert (f"the last 1700 iterations lowered FM by {round(100 * (1 - m['fm_error'] / om['fm_error']))} % and NN by "
            f"{round(100 * (1 - m['nn_error'] / om['nn_error']))} %") in flat
    shares = [_n(pairs, lambda p: t(p[k])) / len(pairs) for k in ("fm_error", "nn_error")
              for t in (lambda e: e < 5, lambda e: e > 20)]
    assert all(abs(s - 0.25) < 0.025 for s in shares)
    assert "a quarter of the pairs are under 5 with either map and a quarter above 20 (the distribution table)" in flat
    p8_old, _ = _pose8_split(old["pairs"])
    p8, _ = _pose8_split(pairs)
    assert (f"which failed at 1300 iterations ({means(p8_old)}) and read {means(p8)} at 3000 (the pose-8 table)"
            ) in flat
    assert set(report.worst_shapes(pairs)) == set(POSE7)
    hit, rest = _with(pairs, POSE7)
    assert (f"the {len(hit)} pairs with a pose-7 test shape (`{POSE7[0]}`, `{POSE7[1]}`): {means(hit)}, against "
            f"{means(rest)} on the other {len(rest)}") in flat
    (both,) = [p for p in pairs if {p["shape1"], p["shape2"]} == set(POSE7)]
    assert (f"the pose-7 pairs read {means(hit, SYM)} (the other pairs {means(rest, SYM)}), and the one pair "
            f"between the two pose-7 shapes reads {both['fm_error']:.1f} (its per-pair record)") in flat
    assert all(round(m[f"{k}_sym"] / m[k], 1) == 0.5 for k in ("fm_error", "nn_error"))  # "half of each column"
    assert f"the swaps are half of each column ({fn(m, SYM)} with them forgiven, the symmetry-aware table)" in flat


def test_results_md_table1_xyz_diffusionnet_vanilla_row_and_comparison_are_the_rows_results():
    """"The xyz DiffusionNet rows of Table 1", the vanilla row and the comparison of the two: its
    training (hours, seconds an iteration), means and medians against the paper's, the NN / FM
    ratio against the paper's, its pose-8 failures and the other pairs, the two rows against each
    other and the paper's, and the 120 pairs with neither pose-7 nor pose-8 shape, with the WKS
    row's trade-off (faust_unsup_dfn_{vanilla,feature,wks_feature}.json)."""
    flat = flat_page()
    v, f, w = load("faust_unsup_dfn_vanilla"), load("faust_unsup_dfn_feature"), load("faust_unsup_dfn_wks_feature")
    vm, fm, pairs = v["mean"], f["mean"], v["pairs"]
    pv, pf = v["meta"]["paper_fm_nn"], f["meta"]["paper_fm_nn"]
    assert v["meta"]["step"] == 3000 and len(pairs) == 190 and v["meta"]["config"]["threads"] == 2
    assert (f"({train_hours(v):.1f} h alone with two threads, about {v['meta']['train_seconds'] / v['meta']['step']:.1f} s an "
            "iteration; parked;") in flat
    assert (f"It reads FM {vm['fm_error']:.2f} / NN {vm['nn_error']:.2f} (median {medians(v['pairs'])}) against the paper's "
            f"{pv[0]} / {pv[1]}") in flat
    assert (f"(NN {vm['nn_error'] / vm['fm_error']:.2f}x FM, the paper's {pv[1] / pv[0]:.2f}x), and NN is at or below "
            f"FM on {_n(pairs, lambda p: p['nn_error'] <= p['fm_error'])} of 190 pairs") in flat
    p8, rest = _pose8_split(pairs)
    assert set(report.worst_shapes(pairs)) == set(runpy_mod.FAUST_POSE8_TEST)
    assert f"Its failures are the {len(p8)} pose-8 pairs ({means(p8)})" in flat
    assert f"On the other {len(rest)} pairs it reads {means(rest)} (the pose-8 table)" in flat
    assert fm["nn_error"] < vm["nn_error"] and fm["fm_error"] > vm["fm_error"]
    assert (f"The modified model's NN is {round(100 * (1 - fm['nn_error'] / vm['nn_error']))} % lower than the vanilla "
            f"one's ({fm['nn_error']:.2f} against {vm['nn_error']:.2f}) and equals its own FM, but its FM is "
            f"{round(100 * (fm['fm_error'] / vm['fm_error'] - 1))} % higher ({fm['fm_error']:.2f} against "
            f"{vm['fm_error']:.2f}), where the paper has both columns improve ({pv[0]} / {pv[1]} -> {pf[0]} / {pf[1]})"
            ) in flat
    shapes = (*POSE7, *runpy_mod.FAUST_POSE8_TEST)
    nv, nf = _with(pairs, shapes)[1], _with(f["pairs"], shapes)[1]
    assert len(nv) == len(nf)
    assert (f"On the {len(nv)} pairs with neither (`python experiments/report.py --split {' '.join(shapes)} --rows "
            "faust_unsup_dfn_vanilla faust_unsup_dfn_feature`, the \"other\" column), the vanilla model reads "
            f"{means(nv)} and the modified one {means(nf)}") in flat
    assert _mean(nf, "nn_error") < _mean(nv, "nn_error") and _mean(nf, "fm_error") > _mean(nv, "fm_error")
    assert f"(FM {w['mean']['fm_error']:.2f} against NN {w['mean']['nn_error']:.2f})" in flat


def test_results_md_history_quotes_with_a_named_commit_are_the_git_history():
    """Earlier results the page quotes from the git history are the result files at the commits it
    names: the supervised vanilla DGCNN at 2500 (commit ff45caf), the vanilla xyz DiffusionNet at
    1500 (before bd67038), the early xyz feature-properness model with raw features, FM 40.5 (before
    df16d6a), and the first run of the WKS row with the term, stopped at 500 (before 8bb6da4)."""
    flat = flat_page()
    old = _result_in_history("ff45caf", "faust_sup_dgcnn_vanilla")
    assert old["meta"]["step"] == 2500 and len(old["pairs"]) == 190
    p8_old, _ = _pose8_split(old["pairs"])
    assert (f"At step 2500 the vanilla row read {fn(old['mean'])}, with its pose-8 pairs failing ({means(p8_old)}; "
            "`experiments/results/faust_sup_dgcnn_vanilla.json` at commit ff45caf): the last 500 iterations mended the "
            "FM on those pairs, not the NN") in flat
    p8, _ = _pose8_split(load("faust_sup_dgcnn_vanilla")["pairs"])
    mended = {k: _mean(p8_old, k) - _mean(p8, k) for k in ("fm_error", "nn_error")}
    assert mended["fm_error"] > 4 * mended["nn_error"] > 0
    old = _result_in_history("bd67038^", "faust_unsup_dfn_vanilla")
    assert old["meta"]["step"] == 1500 and len(old["pairs"]) == 190
    assert (f"it had stopped at 1500 in an earlier session, FM {old['mean']['fm_error']:.2f} / NN "
            f"{old['mean']['nn_error']:.2f}, without a checkpoint; its result file is in the git history before commit "
            f"bd67038)") in flat
    old = _result_in_history("df16d6a^", "faust_unsup_dfn_feature")
    assert old["meta"]["step"] == 1300 and len(old["pairs"]) == 190
    assert (f"An early version of the modified row read FM {old['mean']['fm_error']:.1f} (its result file is in the "
            f"git history before commit df16d6a):") in flat
    old = _result_in_history("8bb6da4^", "faust_unsup_dfn_wks_feature_pw1")
    assert old["meta"]["step"] == 500 and len(old["pairs"]) == 60
    assert (f"An earlier run of this row was stopped at 500 iterations and read {old['mean']['fm_error']:.1f} / "
            f"{old['mean']['nn_error']:.1f} on the first 60 pairs (its result file, re-evaluated with unit features, "
            f"is in the git history before commit 8bb6da4)") in flat


def test_results_md_closest_row_paragraph_is_the_rows_results():
    """"The closest row" (faust_unsup_dfn_wks_feature_pw1): its training, bold means and medians,
    every pair under 5 and NN at or below FM, the distance to the paper's numbers, the row without
    the term (FM / NN, properness, completeness), the swap-forgiven means, and the properness term's
    share of the last loss window (faust_unsup_dfn_wks_feature{_pw1,}.json and the .metrics.csv)."""
    flat = flat_page()
    res, base = load("faust_unsup_dfn_wks_feature_pw1"), load("faust_unsup_dfn_wks_feature")
    m, b, pairs, paper = res["mean"], base["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    assert res["meta"]["step"] == 3000 and len(pairs) == 190 and res["meta"]["config"]["threads"] == 1
    assert (f"({train_hours(res):.1f} h on one core beside another run, parked), it reads **FM {m['fm_error']:.2f} / NN "
            f"{m['nn_error']:.2f}** (median {medians(res['pairs'])}) on all 190 pairs") in flat
    assert all(max(p["fm_error"], p["nn_error"]) < 5 and p["nn_error"] <= p["fm_error"] for p in pairs)
    assert "Every pair is under 5 with both columns, and NN is at or below FM on every pair" in flat
    assert m["fm_error"] <= paper[0] and m["nn_error"] > paper[1]  # "misses only the NN target"
    assert (f"That is {100 * (1 - m['fm_error'] / paper[0]):.1f} % below the paper's FM of {paper[0]} and "
            f"{100 * (m['nn_error'] / paper[1] - 1):.1f} % above its NN of {paper[1]}") in flat
    assert (f"Against the row without the term ({fn(b)}) FM falls by {round(100 * (1 - m['fm_error'] / b['fm_error']))} "
            f"% and NN by {round(100 * (1 - m['nn_error'] / b['nn_error']))} %") in flat
    assert (f"(properness {m['properness']:.2f} against {b['properness']:.2f}) and the features are more complete on the "
            f"30-dimensional basis ({m['completeness1']:.3f} against {b['completeness1']:.3f})") in flat
    assert f"(FM {b['fm_error'] / b['nn_error']:.1f}x NN, above)" in flat
    p8, rest8 = _pose8_split(pairs)
    assert all(_mean(p8, k) < _mean(rest8, k) for k in ("fm_error", "nn_error"))  # "no pose-8 weakness"
    assert (f"It has no pose-8 weakness (the {len(p8)} pairs with `tr_reg_088` or `tr_reg_098`: {means(p8)}, the "
            f"other {len(rest8)} {means(rest8)}) and no left-right swaps (swap forgiven {fn(m, SYM)})") in flat
    last = report.loss_windows("faust_unsup_dfn_wks_feature_pw1")[-1]
    assert last["end"] == 3000
    assert f"{last['mean_loss']:.1f} at 3000, of which {last['mean_proper']:.1f} is the properness term" in flat


def test_results_md_xyz_properness_term_paragraphs_are_the_rows_results():
    """"The term does not carry over to xyz input" (faust_unsup_dfn_feature_pw1) and the closing
    completeness paragraph: its training, means and medians against the row without the term, the
    properness and completeness of both, the swap-forgiven means, the pose-8 split (plain and
    swap-forgiven), its TOSCA_r and SCAPE results against the row without the term's, and the two
    xyz rows' completeness (faust_unsup_dfn_feature{_pw1,}{,_on_TOSCA_r,_on_SCAPE}.json,
    faust_unsup_dfn_vanilla.json)."""
    flat = flat_page()
    res, base = load("faust_unsup_dfn_feature_pw1"), load("faust_unsup_dfn_feature")
    m, b, pairs = res["mean"], base["mean"], res["pairs"]
    assert res["meta"]["step"] == 3000 and len(pairs) == 190 and res["meta"]["config"]["threads"] == 1
    assert f"faust_unsup_dfn_feature_pw1 --threads 1`; 3000 iterations, {train_hours(res):.1f} h on one core" in flat
    assert f"It reads FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (median {medians(res['pairs'])}), against {fn(b)}" in flat
    assert m["properness"] < b["properness"] and m["completeness1"] > b["completeness1"]
    assert (f"The fmap is more proper ({m['properness']:.2f} against {b['properness']:.2f}) and the features more "
            f"complete ({m['completeness1']:.3f} against {b['completeness1']:.3f})") in flat
    assert f"With a swap forgiven it reads {fn(m, SYM)}." in flat
    p8, rest = _pose8_split(pairs)
    b8, _ = _pose8_split(base["pairs"])
    assert (f"The {len(p8)} pose-8 pairs fail as in the vanilla xyz row ({means(p8)}, where the row without the term "
            f"read {means(b8)}). The {len(rest)} other pairs read {means(rest)}, and {means(rest, SYM)} with a "
            "swap forgiven (the pose-8 table)") in flat
    t, s = _gen("faust_unsup_dfn_feature_pw1", "TOSCA_r"), _gen("faust_unsup_dfn_feature_pw1", "SCAPE")
    bt, bs = _gen("faust_unsup_dfn_feature", "TOSCA_r"), _gen("faust_unsup_dfn_feature", "SCAPE")
    assert t["meta"]["step"] == s["meta"]["step"] == 3000
    assert (f"On TOSCA_r humans it reads {fn(t['mean'])} (`run.py eval faust_unsup_dfn_feature_pw1 --on TOSCA_r`; the "
            f"row without the term {fn(bt['mean'])})") in flat
    assert (f"On SCAPE (`--on SCAPE`) it reads {fn(s['mean'])} (median {medians(s['pairs'])}; "
            f"{_n(s['pairs'], lambda p: p['fm_error'] > 20)} of {len(s['pairs'])} pairs above 20 with FM), against "
            f"{fn(bs['mean'])} without the term") in flat
    v = load("faust_unsup_dfn_vanilla")["mean"]
    assert b["completeness1"] < v["completeness1"]
    assert (f"Completeness of the modified xyz row's features is lower than the vanilla row's ({b['completeness1']:.3f} "
            f"against {v['completeness1']:.3f})") in flat
