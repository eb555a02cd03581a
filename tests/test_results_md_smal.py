"""docs/results.md, the SMAL_r prose from "SMAL_r with the properness term" to the vanilla DGCNN
row: every number these paragraphs quote is recomputed from the committed files (result files,
probe files, training logs, and the git history where the page's number was overwritten) and
asserted in the page as it prints it, with the qualitative claims that the files can check."""

import csv
import json
import math
import statistics

import pytest

pytest.importorskip("torch")

from results_page import (  # noqa: E402
    flat_page,
    fn,
    load,
    means,
    medians,
    page_text,
    pair,
    parked_steps,
    train_hours,
    training_log,
)
from test_experiments_run import (  # noqa: E402
    REPO,
    _heading_groups,
    _hippo_groups,
    _mean,
    _result_in_history,
    _share,
    runpy_mod,
)

RESULTS = runpy_mod.RESULTS

import report  # noqa: E402  (from experiments/, which test_experiments_run puts on sys.path)

HIPPOS = ("hippo_alpha", "hippos")
WORDS = {2: "two", 6: "six", 7: "seven"}
PW1 = "smal_unsup_dfn_wks_feature_pw1"
TRAIN_HIPPOS = "+".join(runpy_mod.SMAL_TRAIN_HIPPOS)


def _pct(a, b):
    """How much ``a`` is above ``b``, in whole percent."""
    return round(100 * (a / b - 1))


def _summary(name):
    """A probe file's summary rows by their pair group."""
    return {s["pairs"]: s for s in load(name)["summary"]}


def _aligned(name):
    """A heading probe file's (``rotation_probe.py --align``) cells: ``(case, pairs)`` -> row, the
    case ``as`` (as given) or ``turned`` (turned back by the measured yaw, the oracle)."""
    d = load(name)
    return {(r["case"].split(" ")[0], r["pairs"]): r for r in d["rows"]}


def _seconds_per_iteration(row, start=0):
    """The mean training seconds an iteration in a row's committed log, from step ``start`` on."""
    at = {int(r["step"]): float(r["seconds"]) for r in training_log(row)}
    last = max(at)
    return (at[last] - at.get(start, 0.0)) / (last - start)


def _worst_quote(pairs):
    """The two worst shapes of a result (the distribution table's) and their mean FM errors."""
    per = report.shape_fm_errors(pairs)
    worst = report.worst_shapes(pairs)
    return worst, [f"{statistics.mean(per[s]):.1f}" for s in worst]


def _check_row(row, *, hours, threads, loss, extractor, steps=3000, n_pairs=136):
    """A SMAL_r row's committed result, checked against the training its paragraph states."""
    res = load(row)
    cfg = res["meta"]["config"]
    assert res["meta"]["step"] == steps == runpy_mod.config_for(row).iterations and len(res["pairs"]) == n_pairs
    assert cfg["loss"] == loss and cfg["extractor"] == extractor and cfg["threads"] == threads
    assert f"{train_hours(res):.1f} h" == f"{hours} h", row
    return res


def _bold(res):
    """A paragraph's bold line: ``**FM a / NN b** (median c / d) against the paper's p / q``."""
    paper = res["meta"]["paper_fm_nn"]
    return (f"**FM {res['mean']['fm_error']:.2f} / NN {res['mean']['nn_error']:.2f}** (median {medians(res['pairs'])}) "
            f"against the paper's {paper[0]} / {paper[1]}")


def test_results_md_smal_pw1_paragraph_is_the_rows_results():
    """"SMAL_r with the properness term": the WKS row plus the properness term of
    ``faust_unsup_dfn_wks_feature_pw1`` (its config differs in nothing else) against the row
    without it: means, properness, completeness, medians, the share under 5, the hippo pairs as
    the only failures and the 105 others all under 7, and the report command's split; from
    smal_unsup_dfn_wks_feature{,_pw1}.json and the shipped model's record."""
    flat = flat_page()
    res = _check_row(PW1, hours=1.9, threads=1, loss="unsupervised", extractor="diffusionnet")
    ref = load("smal_unsup_dfn_wks_feature")
    cfg, base = runpy_mod.config_for(PW1), runpy_mod.config_for("smal_unsup_dfn_wks_feature")
    assert cfg.replace(proper_weight=base.proper_weight, out_dir=base.out_dir) == base
    assert cfg.proper_weight == runpy_mod.config_for("faust_unsup_dfn_wks_feature_pw1").proper_weight
    assert (f"`{PW1}` (`python experiments/run.py all {PW1} --threads 1`; 3000 iterations, {train_hours(res):.1f} h on one core "
            "beside two or three other runs, parked) is the WKS row above plus the term of "
            "`faust_unsup_dfn_wks_feature_pw1`") in flat
    m, r = res["mean"], ref["mean"]
    assert 0 < r["fm_error"] - m["fm_error"] < 1  # "hardly better"
    assert (f"On all {len(res['pairs'])} pairs it reads FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}, hardly better "
            f"than the row without the term ({fn(r)})") in flat
    assert (f"(properness {m['properness']:.2f} against {r['properness']:.2f}) and the features are more complete "
            f"({m['completeness1']:.3f} against {r['completeness1']:.3f})") in flat
    under5 = [_share(x["pairs"], lambda p: p["fm_error"] < 5) for x in (res, ref)]
    assert (f"The medians fall to {medians(res['pairs'])} (against {medians(ref['pairs'])}), and {under5[0]} of the "
            f"pairs are under 5 with FM (against {under5[1]})") in flat
    _, one, both, rest = _hippo_groups(PW1)
    _, _, _, rest0 = _hippo_groups("smal_unsup_dfn_wks_feature")
    hit = one + [both]
    above = [p for p in res["pairs"] if p["fm_error"] > 20]
    assert all(p in hit for p in above)  # "the failures are the hippos alone"
    assert (f"the {len(above)} pairs above 20 are {len(above)} of the {len(hit)} pairs with `hippo_alpha` or `hippos` "
            f"({means(hit)} over those {len(hit)}), and the pair of the two hippos reads {both['fm_error']:.1f} / "
            f"{both['nn_error']:.1f}") in flat
    worst = max(p["fm_error"] for p in rest)
    assert worst < 7 and "**SMAL_r with the properness term: every pair without a hippo is under 7.**" in flat
    assert (f"The {len(rest)} pairs without a hippo read **{means(rest)}**, against {means(rest0)} without the term, "
            f"and none of them is above {math.ceil(10 * worst) / 10:.1f} with FM") in flat
    command = ("python experiments/report.py --split hippo_alpha hippos --rows smal_unsup_dfn_wks_feature "
               f"{PW1} --dataset SMAL_r")
    assert f"(`{command}`)" in flat
    table = report.shape_split_table(HIPPOS, "hippo", "SMAL_r", rows=["smal_unsup_dfn_wks_feature", PW1])
    assert f"| {means(rest)} |" in table and f"| {means(rest0)} |" in table
    paper = res["meta"]["paper_fm_nn"]
    assert f"Those {len(rest)} pairs are not the paper's protocol" in flat and f"beside its {paper[0]} / {paper[1]}" in flat
    record = json.loads((REPO / "geofmap_learn" / "pretrained_models" / "smal_unsup_diffusionnet_wks_feature_pw1.json")
                        .read_text())
    assert record["row"] == PW1 and record["fm_error"] == m["fm_error"]
    assert "This model is shipped as `pretrained:smal_unsup_diffusionnet_wks_feature_pw1`" in flat


def test_results_md_smal_shape_probe_count_and_fox_pairs_are_the_probe_files():
    """The shape-probe paragraph's "seven probes" are the files of its ``--table`` command, and the
    fox's 16 pairs are its file's pairs, two of them with a hippo (the other 14 are the "right
    pairs" whose ranges test_experiments_run checks); from the shape_probe_*.json files."""
    import re
    import shlex

    flat = flat_page()
    m = re.search(r"`(python experiments/shape_probe\.py --table [^`]+)`", page_text())
    n = len(shlex.split(m.group(1))[3:])
    assert f"from {WORDS[n]} probes, each writing the file named in its row" in flat
    assert f"The {WORDS[n]} probes:" in flat
    fox = load(f"shape_probe_{PW1}_test_fox")["pairs"]
    hip = [p for p in fox if {p["shape1"], p["shape2"]} & set(HIPPOS)]
    assert (f"(The fox's {len(fox)} include its {WORDS[len(hip)]} hippo pairs; its other {len(fox) - len(hip)}, from the "
            f"file's pairs") in flat


def test_results_md_smal_shape_probe_bullets_are_the_probe_files():
    """The bullets after the shape-probe table: the hippo maps keep only the vertical (``r up``, a
    fifth in the true quadrant, more than half on the wrong halves), the training hippos fail alike
    and map among themselves, the objective's loss and eq. 8 on hippo and fox pairs (the NN maps
    below the truth on every probed pair of two species, the truth lower on 2 of the 7 hippo-hippo
    pairs), and the row without the term reads the same; from the pw1 probe files of the test
    hippos, the training hippos and the fox, and the probe of smal_unsup_dfn_wks_feature."""
    flat = flat_page()
    names = {"test": f"shape_probe_{PW1}_test_hippo_alpha+hippos", "train": f"shape_probe_{PW1}_train_{TRAIN_HIPPOS}",
             "fox": f"shape_probe_{PW1}_test_fox"}
    s = {k: _summary(n) for k, n in names.items()}
    test, train = s["test"]["with one"], s["train"]["with one"]
    ups = sorted(x["fm_r_up"] for x in (test, train))
    assert f"The hippo maps keep up and down (`r up` {ups[0]:.2f} to {ups[1]:.2f})" in flat
    for x in (test, train):  # "a fifth of the points land in the true quadrant, less than chance, and more than half on
        assert round(1 / x["fm_q_same"]) == 5 and x["fm_q_same"] < 0.25  # the wrong half both ways"
        assert x["fm_wrong_long"] > 0.5 and x["fm_wrong_across"] > 0.5
    assert (f"The training hippos fail as the test hippos do ({fn(train)} over {train['n_pairs']} pairs), and the hippos "
            f"map among themselves well ({s['test']['between']['fm_error']:.2f} and "
            f"{s['train']['between']['fm_error']:.2f})") in flat
    fox = load(names["fox"])["pairs"]
    right = [p for p in fox if not {p["shape1"], p["shape2"]} & set(HIPPOS)]
    lo, hi = min(p["loss"] for p in right), max(p["loss"] for p in right)
    # "at the top of the range of right pairs or just above it": the test hippos' inside, the training ones' above
    assert lo < test["loss"] <= hi < train["loss"] < 1.1 * hi
    assert "the top of the range of right pairs or just above it" in flat
    assert (f"({test['loss']:.2f} on the test hippo pairs, {train['loss']:.2f} on the training ones, against {lo:.2f} to "
            f"{hi:.2f} on the fox's right pairs)") in flat
    assert (f"({fn(test, ('eq8_nn', 'eq8_truth')).replace(' / ', ' against ')} on the test pairs, "
            f"{fn(train, ('eq8_nn', 'eq8_truth')).replace(' / ', ' against ')} on the training pairs)") in flat
    pairs = [p for n in names.values() for p in load(n)["pairs"]]
    assert all(p["eq8_nn"] < p["eq8_truth"] for p in pairs if p["probed"] == 1)  # every pair of two species
    assert all(p["eq8_nn"] < p["eq8_truth"] for p in fox)
    assert (f"(all {len(fox)} of the fox's pairs; its right pairs {_mean(right, 'eq8_nn'):.2f} against "
            f"{_mean(right, 'eq8_truth'):.2f})") in flat
    within = [p for p in pairs if p["probed"] == 2]
    assert (f"({sum(p['eq8_truth'] < p['eq8_nn'] for p in within)} of the {len(within)} hippo-hippo pairs of the pw1 "
            "files)") in flat
    no_term = _summary("shape_probe_smal_unsup_dfn_wks_feature_test_hippo_alpha+hippos")
    one, two = no_term["with one"], no_term["between"]
    assert one["fm_error"] > 50 and one["fm_q_same"] < 0.3  # "reads the same"
    assert (f"(`smal_unsup_dfn_wks_feature`, the two rows above the last two: {fn(one)}, `same q` {one['fm_q_same']:.2f}, "
            f"`r up` {one['fm_r_up']:.2f}; the hippo pair {fn(two)}), so the term did not cause it") in flat


def test_results_md_smal_descriptor_probe_bullets_are_the_probe_files():
    """The descriptor-probe paragraph and bullets: the WKS's 128 energies, the six hippos a
    spectral class apart (no column overlapping the other 43 shapes', the quoted bounds), the truth
    ranks of hippo and other pairs, the 34 pairs with input as poor and their worst pair, and the
    shared grid's numbers; from the spectrum and pair files of descriptor_probe_{PW1}_*."""
    flat = flat_page()
    spec = load(f"descriptor_probe_{PW1}_spectrum_Hippo_for_Nat+hippo5+hippo_alpha+hippo_alpha_mouthopen2+hippo_walking"
                 "+hippos")
    assert {s["split"] for s in spec["spectra"]} == {"train", "test"}  # "training and test"
    hip, other = ([s for s in spec["spectra"] if s["probed"] is p] for p in (True, False))
    for k in ("lambda_1", "lambda_2", "ratio_21", "lambda_max", "log_span"):  # "no column overlaps"
        a, b = [x[k] for x in hip], [x[k] for x in other]
        assert max(a) < min(b) or max(b) < min(a), k
    assert min(x["ratio_21"] for x in hip) > max(x["ratio_21"] for x in other)  # "the gap ... is wider"
    assert max(x["log_span"] for x in hip) < min(x["log_span"] for x in other)  # "the span ... is shorter"
    assert (f"The {WORDS[len(hip)]} hippos are a spectral class of their own: no column overlaps the other {len(other)} "
            "shapes'") in flat
    l1, l2 = ([x[k] for x in hip] for k in ("lambda_1", "lambda_2"))
    assert (f"(`lambda_1` {min(l1):.2f} to {max(l1):.2f} against at most {max(x['lambda_1'] for x in other):.2f}; "
            f"`lambda_2` at least {min(l2):.2f} against at most {max(x['lambda_2'] for x in other):.2f})") in flat
    res = load(f"descriptor_probe_{PW1}_test_hippo_alpha+hippos")
    assert f"the WKS spreads its {res['n_energies']} energies on each shape" in flat
    s = {x["pairs"]: x for x in res["summary"]}
    one, others, poor = s["with one"], s["others"], s["others, input as poor"]
    assert (f"(truth rank {one['shape_rank']:.2f} % against {others['shape_rank']:.2f} %)") in flat
    worst = max((p for p in res["pairs"] if p["group"] == "others"), key=lambda p: p["shape_rank"])
    assert (f"the {poor['n_pairs']} other pairs whose input is as poor (rank") in flat
    assert (f"up to {worst['shape_rank']:.2f} % for `{worst['shape1']}` with `{worst['shape2']}`) are mapped at FM "
            f"{poor['model_fm_error']:.2f} / NN {poor['model_nn_error']:.2f}") in flat
    assert f"The {others['n_pairs']} other pairs read at most" in flat
    assert one["shared_rank"] > others["shared_rank"]  # "does not close the gap"
    assert (f"(the hippo pairs read {fn(one, ('shared_error', 'shared_rank'))} on it, against "
            f"{fn(one, ('shape_error', 'shape_rank'))} on their own grids)") in flat


def test_results_md_smal_tested_paragraphs_leftovers_are_the_files():
    """Numbers of tested paragraphs that their tests leave out: the hours of the row trained
    without the hippos, the heading row's parking step and the probe-against-split 64.59 / 64.60,
    the 49 shapes and the 63 / 73 split of the heading-aligned protocol; from the result files, the
    heading probe's file, the descriptor spectrum file and the parked log's git history."""
    flat = flat_page()
    nohippo = load(f"{PW1}_nohippo")
    assert f"with the same 3000 iterations, seed and test pairs ({train_hours(nohippo):.1f} h)." in flat
    steps = parked_steps("smal_heading_unsup_dgcnn_ours")
    assert len(steps) == 2 and steps[-1] == 3000
    hours = f"{train_hours(load('smal_heading_unsup_dgcnn_ours')):.1f} h"
    assert f"{hours} alone with two threads over two sessions, parked at {steps[0]} and resumed)" in flat
    probe = _aligned("smal_unsup_dgcnn_ours_aligned")["as", "facing apart"]["nn_error"]
    split = _mean(_heading_groups("smal_unsup_dgcnn_ours")[0], "nn_error")
    assert f"{probe:.2f}" != f"{split:.2f}"
    assert f"differ in the second decimal: {probe:.2f} in the probe's table above, {split:.2f} here" in flat
    spec = load(f"descriptor_probe_{PW1}_spectrum_Hippo_for_Nat+hippo5+hippo_alpha+hippo_alpha_mouthopen2+hippo_walking"
                 "+hippos")
    assert f"every two of the {len(spec['spectra'])} shapes face within 20 degrees of each other" in flat
    cells = _aligned("smal_unsup_dgcnn_ours_aligned")
    assert (f"the split of the test pairs into {cells['as', 'facing apart']['n_pairs']} facing apart and "
            f"{cells['as', 'facing alike']['n_pairs']} alike, use a rougher yaw") in flat


def test_results_md_smal_unsup_dgcnn_vanilla_paragraph_and_probe_table_are_the_files():
    """The unsupervised vanilla DGCNN paragraph (training, bold line, no pair under 5, the share
    above 20, the pairs without the worst two shapes, no NN gap, against the modified row) and the
    heading probe table after it, each cell from the probe files; from
    smal_unsup_dgcnn_{vanilla,ours}[_aligned].json, the log and its parking history."""
    flat = flat_page()
    row = "smal_unsup_dgcnn_vanilla"
    res = _check_row(row, hours=1.8, threads=2, loss="unsupervised", extractor="dgcnn")
    assert len(parked_steps(row)) == 2
    assert (f"3000 iterations ({train_hours(res):.1f} h over two sessions with two threads, partly beside other jobs; "
            f"{_seconds_per_iteration(row):.1f} s an iteration on average over the log), all {len(res['pairs'])} test "
            f"pairs: {_bold(res)}") in flat
    pairs, m = res["pairs"], res["mean"]
    assert not [p for p in pairs if p["fm_error"] < 5 or p["nn_error"] < 5]
    assert (f"no pair is under 5 with either map and {_share(pairs, lambda p: p['fm_error'] > 20)} are above 20 "
            "with FM") in flat
    worst = report.worst_shapes(pairs)
    rest = [p for p in pairs if p["shape1"] not in worst and p["shape2"] not in worst]
    assert f"Even the {len(rest)} pairs without the worst two test shapes read {means(rest)}" in flat
    assert m["nn_error"] <= 1.1 * m["fm_error"]  # "shows no NN gap"
    ours = load("smal_unsup_dgcnn_ours")
    med, med0 = (statistics.median(p["fm_error"] for p in r["pairs"]) for r in (ours, res))
    assert ours["mean"]["fm_error"] < m["fm_error"] and ours["mean"]["nn_error"] < m["nn_error"] and med < med0 / 2
    assert (f"The modified row below ({fn(ours['mean'])}) is better on the mean, and far better on the median "
            f"({med:.2f} against {med0:.2f})") in flat
    d = load(f"{row}_aligned")
    assert d["step"] == 3000 and f"(`{d['command']}`, file `experiments/results/{row}_aligned.json`;" in flat
    c = _aligned(f"{row}_aligned")
    assert (f"| row | as given: facing apart ({c['as', 'facing apart']['n_pairs']}) / alike "
            f"({c['as', 'facing alike']['n_pairs']}) | each shape turned back by its yaw (oracle), all "
            f"{c['turned', 'all']['n_pairs']} |") in flat
    for name in (row, "smal_unsup_dgcnn_ours"):
        c = _aligned(f"{name}_aligned")
        assert (f"| `{name}` | {fn(c['as', 'facing apart'])} and {fn(c['as', 'facing alike'])} | "
                f"{fn(c['turned', 'all'])} |") in flat, name


def test_results_md_smal_unsup_dgcnn_probe_table_comment_is_the_probe_files():
    """"(FM / NN in each cell.)": both rows fail on the pairs facing apart; turned back, the vanilla
    model's NN gap against the paper's, its NN at the paper's, the modifications' FM drop and closed
    gap, and both rows' factors to the paper; from the two _aligned.json files and the rows'
    paper numbers."""
    flat = flat_page()
    van, ours = _aligned("smal_unsup_dgcnn_vanilla_aligned"), _aligned("smal_unsup_dgcnn_ours_aligned")
    for c in (van, ours):  # "Both rows fail between shapes that face apart"
        assert c["as", "facing apart"]["fm_error"] > 2 * c["as", "facing alike"]["fm_error"]
    pv = load("smal_unsup_dgcnn_vanilla")["meta"]["paper_fm_nn"]
    po = load("smal_unsup_dgcnn_ours")["meta"]["paper_fm_nn"]
    tv, to = van["turned", "all"], ours["turned", "all"]
    assert abs(tv["nn_error"] - pv[1]) < 0.02 * pv[1]  # "is at the paper's"
    assert (f"(NN {_pct(tv['nn_error'], tv['fm_error'])} % above FM, where the paper's vanilla row has "
            f"{_pct(pv[1], pv[0])} %; the aligned vanilla NN, {tv['nn_error']:.2f}, is at the paper's {pv[1]})") in flat
    assert to["nn_error"] <= to["fm_error"]  # "close the gap (NN on FM)"
    assert f"the modifications lower FM by {round(100 * (1 - to['fm_error'] / tv['fm_error']))} % and close the gap" in flat
    factor = f"{to['fm_error'] / po[0]:.1f}"
    assert factor == f"{to['nn_error'] / po[1]:.1f}"
    assert (f"the direction of the paper's claim ({pv[0]} / {pv[1]} -> {po[0]} / {po[1]}), the modified row at {factor}x "
            f"its numbers and the vanilla FM at {tv['fm_error'] / pv[0]:.1f}x") in flat


def test_results_md_smal_unsup_dgcnn_ours_paragraphs_are_the_rows_results():
    """The modified unsupervised DGCNN paragraphs ("SMAL_r unsupervised, modified DGCNN", "What
    separates them is the heading", its table and "Aligned, the model reads"): training, bold line,
    NN on FM, the two groups of the 17 test shapes by their yaws, the probe's cells, the rough
    90-degree split at MaleLion800, the supervised control without a heading effect, and the rows it
    is set against; from smal_unsup_dgcnn_ours[_aligned].json, smal_sup_dfn_vanilla_aligned.json, the
    log and its parking history, and the results it compares with."""
    import rotation_probe

    flat = flat_page()
    row = "smal_unsup_dgcnn_ours"
    res = _check_row(row, hours=2.2, threads=2, loss="unsupervised", extractor="dgcnn")
    first, last = parked_steps(row)
    assert last == 3000
    assert (f"xyz input, {last} iterations ({train_hours(res):.1f} h over two sessions: {first} on one core beside other jobs, "
            f"then {last - first} alone with two "
            f"threads at about {_seconds_per_iteration(row, first):.1f} s an iteration), all {len(res['pairs'])} test "
            f"pairs: {_bold(res)}") in flat
    m, paper = res["mean"], res["meta"]["paper_fm_nn"]
    assert f"NN is within {100 * (m['nn_error'] / m['fm_error'] - 1):.1f} % of FM" in flat
    miss = [m["fm_error"] / paper[0], m["nn_error"] / paper[1]]
    assert f"both columns miss its numbers by a factor of {miss[0]:.1f} (FM) and {miss[1]:.1f} (NN)." in flat
    d, c = load(f"{row}_aligned"), _aligned(f"{row}_aligned")
    apart, alike = c["as", "facing apart"], c["as", "facing alike"]
    shapes = {s for p in res["pairs"] for s in (p["shape1"], p["shape2"])}
    assert shapes == set(d["yaws_deg"]) and round(apart["fm_error"], -1) == 60  # "fail between them, at about 60"
    assert (f"The pairs split the {len(shapes)} test shapes into two groups, which match well inside each group and fail "
            f"between them, at about {round(apart['fm_error'], -1):.0f}.") in flat
    assert (f"the {alike['n_pairs']} pairs whose shapes face alike read {fn(alike)}, and the {apart['n_pairs']} pairs "
            f"facing apart read {fn(apart)}") in flat
    yaws = d["yaws_deg"]
    dogs = sorted((s for s in yaws if yaws[s] < -90), key=str.lower)
    short = {"Brown-And-White-Akita-Dog_alph": "Akita", "stalking_wolf_cub_by_nieme": "stalking_wolf_cub"}
    assert f"The groups are the dogs, foxes and wolves ({', '.join(short.get(s, s) for s in dogs)})" in flat
    dog, rest = [yaws[s] for s in dogs], [yaws[s] for s in yaws if s not in dogs]
    assert (f"the dogs, foxes and wolves lie between {max(dog):.0f} and {min(dog):.0f} degrees and the other animals "
            f"between {min(rest):.0f} and {max(rest):+.0f}") in flat
    assert f"(`{d['command']}`, which writes `experiments/results/{row}_aligned.json`)" in flat
    assert (f"| case | all {c['as', 'all']['n_pairs']} pairs: FM / NN | {apart['n_pairs']} pairs facing > 90 deg apart | "
            f"{alike['n_pairs']} pairs facing alike |") in flat
    for case, label in (("as", "as given"), ("turned", "each shape turned back by its yaw (oracle)")):
        assert (f"| {label} | {fn(c[case, 'all'])} | {fn(c[case, 'facing apart'])} | "
                f"{fn(c[case, 'facing alike'])} |") in flat, case
    t = c["turned", "all"]
    factor = f"{t['fm_error'] / paper[0]:.1f}"
    assert factor == f"{t['nn_error'] / paper[1]:.1f}" and t["nn_error"] <= t["fm_error"]  # "with NN on FM"
    assert (f"Aligned, the model reads {fn(t)}, with NN on FM: {factor}x the paper's {paper[0]} / {paper[1]} in both "
            f"columns, where the model as given is {miss[0]:.1f}x (FM) and {miss[1]:.1f}x (NN) off.") in flat
    lion = [p for p in d["pairs"] if "MaleLion800" in (p["shape1"], p["shape2"])
            and {p["shape1"], p["shape2"]} & set(dogs)]
    assert any(not p["facing_apart"] for p in lion) and all(p["fm_error_given"] > 20 for p in lion)  # "also fails"
    gap = min(rotation_probe.angle_gap(yaws["MaleLion800"], yaws[s]) for s in dogs)
    assert (f"`MaleLion800` at {yaws['MaleLion800']:.0f} degrees also fails against the dogs, {gap:.0f} degrees "
            "away") in flat
    assert runpy_mod.config_for(row).rotate == "y" == runpy_mod.config_for("smal_sup_dfn_vanilla").rotate
    s = _aligned("smal_sup_dfn_vanilla_aligned")
    sa, sl, st, sg = s["as", "facing apart"], s["as", "facing alike"], s["turned", "all"], s["as", "all"]
    assert abs(sa["fm_error"] - sl["fm_error"]) < 0.05 * sg["fm_error"]  # "no heading effect on its fmap"
    assert abs(st["fm_error"] - sg["fm_error"]) < 0.05 * sg["fm_error"]
    assert (f"`{load('smal_sup_dfn_vanilla_aligned')['command']}`), trained with the same augmentation") in flat
    assert (f"Its FM reads {sa['fm_error']:.2f} on the pairs facing apart and {sl['fm_error']:.2f} on those facing alike, "
            f"and {st['fm_error']:.2f} once aligned, against {sg['fm_error']:.2f} as given. (Its NN column, "
            f"{sa['nn_error']:.2f} / {sl['nn_error']:.2f}, is the vanilla gap; aligned it reads {st['nn_error']:.2f}.)") in flat
    pose8 = _summary("faust_unsup_dgcnn_ours_objective")["facing apart"]["n_pairs"] / 190
    assert 0.4 < apart["n_pairs"] / len(res["pairs"]) < 0.5 and 0.15 < pose8 < 0.25  # "nearly half ... a fifth"
    heading = load("smal_heading_unsup_dgcnn_ours")
    far, near = (_mean(g, "fm_error") for g in _heading_groups("smal_heading_unsup_dgcnn_ours"))
    assert abs(far - near) < 0.2 * heading["mean"]["fm_error"]  # "with no split between the pairs"
    assert f"the modified row reads {fn(heading['mean'])}, with no split between the pairs" in flat
    assert f"(the WKS row above, {fn(load('smal_unsup_dfn_wks_feature')['mean'])})" in flat


def test_results_md_smal_unsup_objective_probe_is_the_probe_files():
    """"What the unsupervised loss sees": the objective probe's table (eq. 8 and commutativity of
    the hard NN fmaps as given / turned back / of the truth, SMAL_r's pairs facing apart and
    FAUST_r's pose-8 pairs) and the paragraph on it, with the soft-map columns, the shares of pairs,
    the supervised control and the commute row's weight; from the *_objective.json files of
    smal_unsup_dgcnn_ours, faust_unsup_dgcnn_ours and smal_sup_dfn_vanilla."""
    flat = flat_page()
    files = {"smal": "smal_unsup_dgcnn_ours_objective", "faust": "faust_unsup_dgcnn_ours_objective",
             "sup": "smal_sup_dfn_vanilla_objective"}
    for key, name in files.items():
        d = load(name)
        row = d["row"]
        assert d["step"] == load(row)["meta"]["step"] == 3000, name
        assert d["command"] in flat or d["command"].replace("python experiments/rotation_probe.py ", "") in flat, name
    assert "file `experiments/results/smal_unsup_dgcnn_ours_objective.json`" in flat
    smal, faust = _summary(files["smal"])["facing apart"], _summary(files["faust"])
    fa, fl = faust["facing apart"], faust["facing alike"]

    def cells(x, part):
        return " / ".join(f"{x[f'{part}_{c}']:.2f}" for c in ("given_nn", "turned_nn", "truth"))

    assert (f"| `smal_unsup_dgcnn_ours`, {smal['n_pairs']} SMAL_r pairs facing apart | {cells(smal, 'eq8')} | "
            f"{cells(smal, 'commute')} |") in flat
    assert (f"| `faust_unsup_dgcnn_ours`, {fa['n_pairs']} FAUST_r pose-8 pairs | {cells(fa, 'eq8')} | "
            f"{cells(fa, 'commute')} |") in flat
    pose8 = set(runpy_mod.FAUST_POSE8_TEST)
    apart = [p for p in load(files["faust"])["pairs"] if p["facing_apart"]]
    assert apart == [p for p in load(files["faust"])["pairs"] if len({p["shape1"], p["shape2"]} & pose8) == 1]
    a, b = runpy_mod.FAUST_POSE8_TEST
    assert (f"FAUST_r's {len(apart)} pairs of `{a}` or `{b}` with the other test shapes, all facing apart") in flat
    assert f"Means over the {smal['n_pairs']} SMAL_r pairs facing apart, where the model fails" in flat
    # the soft maps "too give the failed maps the lowest eq. 8 and the highest commutativity of the three cases"
    assert smal["eq8_given"] < min(smal["eq8_turned"], smal["eq8_truth"])
    assert smal["commute_given"] > max(smal["commute_turned"], smal["commute_truth"])
    for x in (fa, fl):  # FAUST_r: "eq. 8 gives the truth the lowest value ... on the failing pairs and on the others"
        assert x["eq8_truth"] < min(x["eq8_given_nn"], x["eq8_turned_nn"])
    assert (f"eq. 8 gives the truth the lowest value, by a factor of {fa['eq8_given_nn'] / fa['eq8_truth']:.1f} on the "
            f"failing pairs and {fl['eq8_given_nn'] / fl['eq8_truth']:.1f} on the others") in flat
    assert (f"({fl['eq8_truth']:.2f} against the model's {fl['eq8_given_nn']:.2f} on the {fl['n_pairs']} pairs facing "
            "alike)") in flat
    assert smal["eq8_truth"] > max(smal["eq8_given_nn"], smal["eq8_turned_nn"])
    k = runpy_mod.config_for("smal_unsup_dgcnn_ours").k
    assert (f"On SMAL_r the truth gets the highest eq. 8 ({smal['eq8_truth']:.2f}), above the failed maps "
            f"({smal['eq8_given_nn']:.2f}) and the aligned ones ({smal['eq8_turned_nn']:.2f}): between two species the "
            f"true map is far from area-preserving in the {k}-function basis") in flat
    eq8_gap = smal["eq8_turned_nn"] - smal["eq8_given_nn"]
    assert 0 < eq8_gap < 1 and f"the means differ by under {math.ceil(eq8_gap)}, and" in flat
    assert (f"the failed map scores below the aligned one on {100 * smal['eq8_given_nn_below_turned_nn']:.0f} % of these "
            "pairs (`eq8_given_nn_below_turned_nn` in the file's summary), a coin flip") in flat
    sup = _summary(files["sup"])["facing apart"]
    assert load(files["sup"])["maps_read"] == "fmap layer" and sup["eq8_given"] > sup["eq8_truth"]
    assert (f"eq. 8 of its fmaps is above the truth's ({sup['eq8_given']:.2f} against {sup['eq8_truth']:.2f} on the pairs "
            "facing apart)") in flat
    assert smal["commute_given_nn"] > smal["commute_turned_nn"] > smal["commute_truth"]
    x = smal["commute_given_nn_below_turned_nn"]
    assert (f"(failed {smal['commute_given_nn']:.2f}, aligned {smal['commute_turned_nn']:.2f}, truth "
            f"{smal['commute_truth']:.2f}), and it rates the failed map above the aligned one on {round(100 * (1 - x))} % "
            f"of these pairs (`commute_given_nn_below_turned_nn` {x:.3f})") in flat
    y = fa["commute_given_nn_below_turned_nn"]
    assert fa["commute_given_nn"] < fa["commute_turned_nn"]
    assert (f"On FAUST_r's {fa['n_pairs']} pairs facing apart (a pose-8 shape against an upright one) it does not: it "
            f"rates the failed maps ({fa['commute_given_nn']:.2f}) below the aligned ones ({fa['commute_turned_nn']:.2f}), "
            f"and below them on {round(100 * y)} % of those pairs (`commute_given_nn_below_turned_nn` {y:.3f} in "
            "`faust_unsup_dgcnn_ours_objective.json`)") in flat
    weight = runpy_mod.config_for("smal_unsup_dgcnn_ours_commute").commute_weight
    hard, soft = (smal[f"commute_given{s}"] - smal[f"commute_turned{s}"] for s in ("_nn", ""))
    assert f"{hard:.1f}" == f"{soft:.1f}" and hard * weight > eq8_gap  # "with hard or soft maps", "outweighs"
    assert (f"Its weight {weight:g} is a first guess, set so that the gap between failed and aligned maps (about "
            f"{hard:.1f} here, with hard or soft maps, times {weight:g}) outweighs eq. 8's difference (under 1)") in flat


def test_results_md_smal_unsup_commute_row_is_the_rows_results():
    """"The commutativity row": training, bold line against the row without the term (worse
    medians), the heading probe table at 1500 and 3000 for both rows (each cell from its probe
    file), the sentences on it, and the final objective probe; from
    smal_unsup_dgcnn_ours[_commute][_step1500]_aligned.json, the two *_objective.json files, the
    result files and the parking history."""
    flat = flat_page()
    row, base = "smal_unsup_dgcnn_ours_commute", "smal_unsup_dgcnn_ours"
    res = _check_row(row, hours=2.4, threads=2, loss="unsupervised", extractor="dgcnn")
    assert len(parked_steps(row)) == 2
    cfg, bcfg = runpy_mod.config_for(row), runpy_mod.config_for(base)
    assert cfg.replace(commute_weight=bcfg.commute_weight, out_dir=bcfg.out_dir) == bcfg  # "the same seed and sampler"
    ref = load(base)
    med, med0 = ([statistics.median(p[k] for p in r["pairs"]) for k in ("fm_error", "nn_error")] for r in (res, ref))
    assert med[0] > med0[0] and med[1] > med0[1]  # "worse on the medians"
    assert (f"went on to its 3000 iterations ({train_hours(res):.1f} h over two sessions with two threads, partly beside another "
            f"job) and reads **FM {res['mean']['fm_error']:.2f} / NN {res['mean']['nn_error']:.2f}** on all "
            f"{len(res['pairs'])} pairs (median {pair(*med)}; Table 3), against {fn(ref['mean'])} (median "
            f"{pair(*med0)}) without the term") in flat
    assert "The heading probe at step 1500 and at the end" in flat
    probe = {}
    for name in (base, row):
        for step in (1500, 3000):
            file = f"{name}_step{step}_aligned" if step < 3000 else f"{name}_aligned"
            d = load(file)
            assert d["step"] == step and d["command"] == (f"python experiments/rotation_probe.py {name} --align cow2"
                                                          + (f" --snapshot {step}" if step < 3000 else ""))
            c = probe[name, step] = _aligned(file)
            assert (f"| `{name}`, {step} | {fn(c['as', 'all'])} | {fn(c['as', 'facing apart'])} | "
                    f"{fn(c['as', 'facing alike'])} | {fn(c['turned', 'all'])} |") in flat, (name, step)
    c = probe[row, 3000]
    assert (f"| row, step | as given: all {c['as', 'all']['n_pairs']} | facing apart ({c['as', 'facing apart']['n_pairs']}) "
            f"| facing alike ({c['as', 'facing alike']['n_pairs']}) | turned back by yaw (oracle), all "
            f"{c['turned', 'all']['n_pairs']} |") in flat
    fm = {(n, s, case, g): c[case, g]["fm_error"] for (n, s), c in probe.items() for case, g in c}
    b15, c15 = fm[base, 1500, "as", "facing alike"], fm[row, 1500, "as", "facing alike"]
    b30, c30 = fm[base, 3000, "as", "facing alike"], fm[row, 3000, "as", "facing alike"]
    assert c15 < b15 and c30 > b30  # "helped ... at step 1500", "by step 3000 that advantage is gone"
    assert (f"At step 1500 the term helped where the headings agree (facing alike {b15:.2f} -> {c15:.2f}), but by step "
            f"3000 that advantage is gone ({c30:.2f} against {b30:.2f}), and the heading failure never went: the pairs "
            f"facing apart read {fm[row, 3000, 'as', 'facing apart']:.2f} against "
            f"{fm[base, 3000, 'as', 'facing apart']:.2f}") in flat
    ct, bt = fm[row, 3000, "turned", "all"], fm[base, 3000, "turned", "all"]
    ca = fm[row, 3000, "turned", "facing alike"]
    assert round(ct / bt) == 2 and ca > c30  # "twice as wrong", "worse than the same pairs as given"
    assert (f"Once aligned the commute model is even twice as wrong as the base row ({ct:.2f} against {bt:.2f}; its "
            f"aligned pairs facing alike read {ca:.2f}, worse than the same pairs as given, {c30:.2f})") in flat
    o, o0 = _summary(f"{row}_objective")["facing apart"], _summary(f"{base}_objective")["facing apart"]
    assert load(f"{row}_objective")["command"] in flat
    assert o["commute_given_nn"] < o0["commute_given_nn"]  # "the training did lower the term on the failed maps"
    assert (f"on the {o['n_pairs']} pairs facing apart the hard NN maps' commutativity reads {o['commute_given_nn']:.2f} "
            f"as given, {o['commute_turned_nn']:.2f} turned back and {o['commute_truth']:.2f} for the truth "
            f"({o0['commute_given_nn']:.2f} / {o0['commute_turned_nn']:.2f} / {o0['commute_truth']:.2f} without the "
            "term)") in flat
    x, x0 = o["commute_given_nn_below_turned_nn"], o0["commute_given_nn_below_turned_nn"]
    assert 1 - x < 1 - x0  # "less well"
    assert (f"it rates the failed map above the aligned one on {100 * (1 - x):.0f} % of these pairs "
            f"(`commute_given_nn_below_turned_nn` {x:.3f}), where without the term it did on "
            f"{round(100 * (1 - x0))} %") in flat
    assert f"So with weight {runpy_mod.config_for(row).commute_weight:g} the term is not enough" in flat
    hours = res["meta"]["train_seconds"] / 3600
    assert f"(each try is a {round(hours)}-hour run here)" in flat


def test_results_md_smal_sup_dfn_vanilla_paragraph_is_the_rows_results():
    """"SMAL_r supervised (xyz DiffusionNet)": the vanilla row's snapshot at 2000 (means, medians,
    shares above 20, within 10 % of the paper's FM at two thirds of the budget), the axiomatic
    baseline it is set against, the xyz DiffusionNet rows of Table 3, and the row at 3000 against
    the paper; from smal_sup_dfn_vanilla[_step2000].json, benchmarks/results/baseline/SMAL_r.csv and
    Table 3's results."""
    flat = flat_page()
    row = "smal_sup_dfn_vanilla"
    snap = load(f"{row}_step2000")
    res = _check_row(row, hours=1.7, threads=1, loss="supervised", extractor="diffusionnet")
    assert snap["meta"]["step"] == 2000 and 3 * snap["meta"]["step"] == 2 * res["meta"]["step"]  # "two thirds"
    p, paper = snap["pairs"], snap["meta"]["paper_fm_nn"]
    s, m = snap["mean"], res["mean"]
    assert s["fm_error"] < 1.1 * paper[0] and "the FM column is within 10 % of the paper at two thirds of the budget" in flat
    assert f"The vanilla row's snapshot at {snap['meta']['step']} of its {res['meta']['step']} iterations" in flat
    assert (f"(`python experiments/run.py eval {row} --snapshot 2000`, result file "
            f"`experiments/results/{row}_step2000.json`, all {len(p)} pairs) reads FM {s['fm_error']:.2f} / NN "
            f"{s['nn_error']:.2f} (median {medians(p)}; {_share(p, lambda x: x['fm_error'] > 20)} of the pairs above 20 "
            f"with FM, {_share(p, lambda x: x['nn_error'] > 20)} with NN) against the paper's {paper[0]} / {paper[1]}") in flat
    with open(REPO / "benchmarks" / "results" / "baseline" / "SMAL_r.csv", newline="") as fh:
        base = [float(r["geofmap_zoomout_x100"]) for r in csv.DictReader(fh)]
    assert len(base) == len(p)  # "on the same pairs"
    assert f"far below the axiomatic WKS + ZoomOut baseline ({statistics.mean(base):.1f})" in flat
    (table3,) = [names for title, names in report.TABLES if title.startswith("Table 3")]
    unsup = [load(n) for n, _ in report.entries(table3) if (RESULTS / f"{n}.json").is_file()
             and runpy_mod.config_for(n).loss == "unsupervised"]
    xyz = [r["mean"]["fm_error"] for r in unsup
           if r["meta"]["config"]["extractor"] == "diffusionnet" and r["meta"]["config"]["input"] == "xyz"]
    assert len(xyz) == 2 and f"; {min(xyz):.0f}-{max(xyz):.0f} for the xyz DiffusionNet rows)" in flat
    fms = [r["mean"]["fm_error"] for r in unsup]
    assert f"the unsupervised rows of Table 3 ({min(fms):.0f}-{max(fms):.0f};" in flat
    assert s["fm_error"] < min(r["mean"]["fm_error"] for r in unsup)  # "far below ... the unsupervised rows"
    assert s["nn_error"] / s["fm_error"] > paper[1] / paper[0]  # "more strongly than the paper's"
    assert f"only needs their projection on {res['meta']['config']['k']} eigenfunctions" in flat
    at = {int(r["step"]): float(r["seconds"]) for r in training_log(row)}
    blocks = [(at[e] - at[e - 100]) / 100 for e in range(2100, 3001, 100)]
    assert f"({min(blocks):.1f}-{max(blocks):.1f} s an iteration on one core beside another job)" in flat
    assert m["fm_error"] < paper[0] and m["nn_error"] > 2 * paper[1]
    assert (f"At {res['meta']['step']} iterations (Table 3) the vanilla row reads FM {m['fm_error']:.2f} / NN "
            f"{m['nn_error']:.2f} on all {len(res['pairs'])} pairs: its "
            f"FM column is below the paper's {paper[0]}, its NN column far above the paper's {paper[1]}") in flat


def test_results_md_smal_sup_dfn_feature_paragraph_is_the_rows_results():
    """"The properness row smal_sup_dfn_feature": resumed from 700, its means and medians against
    the paper's and against the vanilla row (NN down by a third, FM up, the shares above 20), the
    ratios to the paper, the log's terms pulling apart, and the worst shapes; from
    smal_sup_dfn_{feature,vanilla}.json, smal_sup_dfn_feature.metrics.csv and its parking history."""
    flat = flat_page()
    row = "smal_sup_dfn_feature"
    res = _check_row(row, hours=2.2, threads=1, loss="supervised", extractor="diffusionnet")
    cfg = runpy_mod.config_for(row)
    assert cfg.properness == "feature" and cfg.effective_proper_weight == 1  # "(eq. 7, weight 1, feature-based)"
    assert f"`{row}` (eq. 7, weight {cfg.effective_proper_weight:g}, feature-based)" in flat
    steps = parked_steps(row)
    assert steps[-1] == 3000 and f"went on from its parked {steps[-2]} to 3000 iterations in a later session" in flat
    assert f"parked again at {steps[-1]})" in flat
    p, paper, m = res["pairs"], res["meta"]["paper_fm_nn"], res["mean"]
    assert (f"On the same {len(p)} pairs it reads FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (median {medians(p)}) "
            f"against the paper's {paper[0]} / {paper[1]}") in flat
    van = load("smal_sup_dfn_vanilla")
    v, vp = van["mean"], van["pairs"]
    assert abs(1 - m["nn_error"] / v["nn_error"] - 1 / 3) < 0.05  # "improves by a third"
    assert (f"the NN column improves by a third ({v['nn_error']:.2f} -> {m['nn_error']:.2f}; "
            f"{_share(p, lambda x: x['nn_error'] > 20)} of the pairs above 20 against "
            f"{_share(vp, lambda x: x['nn_error'] > 20)})") in flat
    assert not [x for x in vp if x["fm_error"] > 20] and m["fm_error"] > v["fm_error"]  # "against none", "worse"
    assert (f"the FM column gets worse ({v['fm_error']:.2f} -> {m['fm_error']:.2f}; "
            f"{_share(p, lambda x: x['fm_error'] > 20)} of the pairs above 20 against none)") in flat
    assert (f"NN is still {m['nn_error'] / m['fm_error']:.1f}x FM (the paper: {paper[1] / paper[0]:.1f}x), and both "
            f"columns miss the paper's numbers, FM by {_pct(m['fm_error'], paper[0])} % and NN by a factor "
            f"{m['nn_error'] / paper[1]:.1f}") in flat
    assert f"The log (`experiments/results/{row}.metrics.csv`) shows the two terms of eq. 7 pulling apart" in flat
    windows = {}
    for r in training_log(row):
        end = -(-int(r["step"]) // 250) * 250
        windows.setdefault(end, []).append((float(r["loss"]), float(r["fmap_loss"]), float(r["proper_loss"])))
    window_means = {e: [statistics.fmean(c) for c in zip(*w)] for e, w in windows.items()}
    for i in (0, 1):  # "the fmap term and the total were still falling at 3000": the last window the run's lowest
        assert window_means[3000][i] == min(x[i] for x in window_means.values())
    assert window_means[3000][2] > window_means[1500][2]  # "the properness term rose over the second half of the run"
    assert max(window_means) == 3000 and "the fmap term and the total were still falling at 3000 while" in flat
    worst, mfm = _worst_quote(p)
    assert sorted(worst) == sorted(HIPPOS) and f"The worst pairs are again the hippos (mean FM {mfm[0]} and {mfm[1]})." in flat


def test_results_md_smal_sup_dgcnn_ours_paragraph_is_the_rows_results():
    """"SMAL_r supervised, modified DGCNN": one session's training, bold line, no pair above 20,
    NN above FM (not within the target's 10 %) and at or below it on 35 pairs, the misses of the
    paper, the heading split against the unsupervised modified row's, below the heading-aligned
    rows, against the supervised xyz DiffusionNet rows and the paper's DGCNN claim, and the worst
    shapes; from smal_sup_dgcnn_{ours,vanilla}.json and the results it compares with."""
    flat = flat_page()
    row = "smal_sup_dgcnn_ours"
    res = _check_row(row, hours=1.4, threads=2, loss="supervised", extractor="dgcnn")
    assert parked_steps(row) == [3000]  # "in one session"
    cfg = res["meta"]["config"]
    assert cfg["properness"] == "feature" and cfg["smooth"] and cfg["rotate"] == "y"
    weight = runpy_mod.config_for(row).effective_proper_weight
    assert f"feature-based properness (eq. 7, weight {weight:g}) and smoothing" in flat
    assert (f"3000 iterations in one session ({train_hours(res):.1f} h alone with two threads, "
            f"{_seconds_per_iteration(row):.1f} s an iteration), all {len(res['pairs'])} pairs: {_bold(res)}") in flat
    p, m, paper = res["pairs"], res["mean"], res["meta"]["paper_fm_nn"]
    assert not [x for x in p if x["fm_error"] > 20 or x["nn_error"] > 20]
    assert "and no pair is above 20 with either map (the distribution table)" in flat
    # "the lowest of the 3000-iteration rows of the paper's SMAL_r protocol here" (no heading turn, every shape
    # trained on unsupervised or every one supervised), and a continued row goes lower
    rows = [load(n) for n in runpy_mod.ROWS if n.startswith("smal_") and (RESULTS / f"{n}.json").is_file()]
    paper_protocol = [r for r in rows if r["meta"]["step"] == 3000 and not r["meta"]["config"].get("align_to")
                      and not r["meta"]["config"].get("exclude_shapes") and not r["meta"]["config"].get("supervised_shapes")]
    assert min(paper_protocol, key=lambda r: r["mean"]["nn_error"])["meta"]["row"] == row
    assert load("smal_sup_deltaconv_ours_6k")["mean"]["nn_error"] < res["mean"]["nn_error"]
    assert ("the lowest of the 3000-iteration rows of the paper's SMAL_r protocol here (the modified DeltaConv "
            "continued to 6000 iterations goes lower, below)") in flat
    below = sum(x["nn_error"] <= x["fm_error"] for x in p)
    assert m["nn_error"] > report.NN_WITHIN * m["fm_error"]  # "not within it"
    assert f'close to the target "NN within {round(100 * (report.NN_WITHIN - 1))} % of FM", not within it' in flat
    assert (f"NN is {_pct(m['nn_error'], m['fm_error'])} % above FM and at or below it on "
            f"{_share(p, lambda x: x['nn_error'] <= x['fm_error'])} of the pairs ({below} of {len(p)})") in flat
    assert (f"Both columns miss the paper, FM by {_pct(m['fm_error'], paper[0])} % and NN by "
            f"{_pct(m['nn_error'], paper[1])} %") in flat
    far, alike = _heading_groups(row)
    far0, alike0 = _heading_groups("smal_unsup_dgcnn_ours")
    assert (f"the pairs facing more than 90 degrees apart read {means(far)} and those facing alike {means(alike)} (the "
            f"heading split table), where the unsupervised modified row read {means(far0)} and {means(alike0)}") in flat
    heading = [load(f"smal_heading_unsup_dgcnn_{k}")["mean"] for k in ("ours", "vanilla")]
    assert all(m["fm_error"] < h["fm_error"] and m["nn_error"] < h["nn_error"] for h in heading)
    assert f"It is also below the heading-aligned oracle rows ({fn(heading[0])} for the modified unsupervised one)" in flat
    dv, df = load("smal_sup_dfn_vanilla")["mean"], load("smal_sup_dfn_feature")["mean"]
    assert m["nn_error"] < min(dv["nn_error"], df["nn_error"]) and dv["fm_error"] < m["fm_error"] < df["fm_error"]
    assert (f"the DGCNN's NN column is far lower ({m['nn_error']:.2f} against {dv['nn_error']:.2f} vanilla and "
            f"{df['nn_error']:.2f} with properness), while its FM is between theirs ({dv['fm_error']:.2f} and "
            f"{df['fm_error']:.2f})") in flat
    pv = load("smal_sup_dgcnn_vanilla")["meta"]["paper_fm_nn"]
    assert f"the paper's claim for DGCNN on SMAL_r ({pv[0]} / {pv[1]} -> {paper[0]} / {paper[1]})" in flat
    worst, mfm = _worst_quote(p)
    assert worst[1] == "hippos"
    assert f"The worst shapes are `{worst[0]}` (mean FM {mfm[0]}) and the hippos ({mfm[1]})." in flat
    assert f"The log is `experiments/results/{row}.metrics.csv`." in flat and (RESULTS / f"{row}.metrics.csv").is_file()


def test_results_md_smal_sup_dgcnn_vanilla_paragraph_is_the_rows_results():
    """"The vanilla DGCNN row (smal_sup_dgcnn_vanilla ...)": parked at 2000 and resumed, bold line,
    the NN gap against the paper's, the share above 20, the FM against the paper's, the change to
    the modified row, the 2000-iteration result of the git history and the heading split; from
    smal_sup_dgcnn_{vanilla,ours}.json, the parking history and the vanilla result parked at commit
    9547af2, which the page names."""
    flat = flat_page()
    row = "smal_sup_dgcnn_vanilla"
    res = _check_row(row, hours=1.0, threads=2, loss="supervised", extractor="dgcnn")
    cfg = res["meta"]["config"]
    assert cfg["properness"] == "none" and not cfg["smooth"]
    first, last = parked_steps(row)
    assert (f"reached its {last} iterations over two sessions (parked at {first}, resumed; {train_hours(res):.1f} h in all, "
            f"alone with two threads, {_seconds_per_iteration(row):.1f} s an iteration): {_bold(res)}") in flat
    p, m, paper = res["pairs"], res["mean"], res["meta"]["paper_fm_nn"]
    assert not [x for x in p if x["nn_error"] <= x["fm_error"]]  # "at or below it on no pair"
    assert (f"NN is {m['nn_error'] / m['fm_error']:.1f}x FM and at or below it on no pair; "
            f"{_share(p, lambda x: x['nn_error'] > 20)} of the pairs are above 20 with NN") in flat
    assert m["nn_error"] / m["fm_error"] > paper[1] / paper[0]  # "wider"
    assert (f"(the paper's NN is {paper[1] / paper[0]:.1f}x its FM), and its FM is "
            f"{round(100 * (1 - m['fm_error'] / paper[0]))} % below the paper's vanilla number") in flat
    ours = load("smal_sup_dgcnn_ours")
    o, po = ours["mean"], ours["meta"]["paper_fm_nn"]
    assert abs(o["fm_error"] - m["fm_error"]) < 0.05 * m["fm_error"]  # "the fmap is about the same"
    assert (f"Against the modified row ({fn(o)}) the fmap is about the same (the paper has {paper[0]} -> {po[0]}), while "
            f"the NN error falls by a factor of {m['nn_error'] / o['nn_error']:.1f} and the gap between NN and FM nearly "
            f"closes (the paper: {paper[1]} -> {po[1]})") in flat
    old = _result_in_history("9547af2", row)
    assert old["meta"]["step"] == first and len(old["pairs"]) == len(p)
    om = old["mean"]
    assert 1 - m["fm_error"] / om["fm_error"] > 2 * (1 - m["nn_error"] / om["nn_error"]) > 0  # "far more than the NN"
    assert (f"At {first} iterations the row read {fn(om)} (`experiments/results/{row}.json` at commit 9547af2): "
            f"the last {last - first} iterations mended the fmap far more "
            "than the NN map") in flat
    far, alike = _heading_groups(row)
    assert _mean(far, "fm_error") < 1.5 * _mean(alike, "fm_error")  # "no heading failure either"
    assert f"Its heading split ({means(far)} facing apart, {means(alike)} alike) shows no heading failure either." in flat
