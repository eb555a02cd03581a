"""Tables of the paper's experiments from ``experiments/results/*.json`` (markdown).

    python experiments/report.py                            # print the tables
    python experiments/report.py --update docs/results.md   # replace the tables block of the page
    python experiments/report.py --split SHAPE... [--dataset D] [--rows ROW...]
                                  # the pairs with any of these shapes against the others
    python experiments/report.py --losses ROW... [--window 250]
                                  # the training loss of each row, in windows of its steps

A row without a results file is printed as "not run"; a row whose results cover fewer
pairs than its test set, or whose training stopped before its planned iterations, says so.
Numbers are read from the files ``experiments/run.py eval`` writes, never typed in.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import BATCHNORM_EXTRACTORS, FAUST_POSE8_TEST, RESULTS, ROWS, pairs_total  # noqa: E402


def seed_groups() -> dict:
    """``{row: {seed: name}}`` for every row with rows of other seeds (``ROW_seedN``, in the
    order of ``ROWS``); the row itself is seed 0's (``run.COMMON``)."""
    groups = {}
    for name in ROWS:
        base, sep, seed = name.rpartition("_seed")
        if sep and seed.isdigit() and base in ROWS:
            groups.setdefault(base, {0: base})[int(seed)] = name
    return groups


TABLES = [
    ("Table 1: FAUST_r unsupervised (train 000-079, test 080-099, 190 unordered pairs)",
     ["faust_unsup_dfn_vanilla", "faust_unsup_dfn_feature", "faust_unsup_dfn_feature_pw1",
      "faust_unsup_dfn_wks_vanilla",
      "faust_unsup_dfn_wks_feature", "faust_unsup_dfn_wks_feature_pw1", "faust_unsup_dfn_wks_vanilla_6k",
      "faust_unsup_dfn_wks_feature_6k", "faust_unsup_dfn_wks_vanilla_6k_decay",
      "faust_unsup_dfn_wks_feature_6k_decay", "faust_unsup_dfn_wks_feature_pw1_6k_decay",
      "faust_unsup_dfn_wks_feature_pw1_9k_decay", "faust_unsup_dgcnn_vanilla",
      "faust_unsup_dgcnn_ours", "faust_unsup_dgcnn_ours_val", "faust_unsup_deltaconv_vanilla",
      "faust_unsup_deltaconv_ours"]),
    ("Table 2: FAUST_r supervised",
     ["faust_sup_dfn_vanilla", "faust_sup_dfn_feature", "faust_sup_dgcnn_vanilla", "faust_sup_dgcnn_ours",
      "faust_sup_deltaconv_vanilla", "faust_sup_deltaconv_ours", "faust_sup_deltaconv_vanilla_6k",
      "faust_sup_deltaconv_ours_6k"]),
    ("Table 3: SMAL_r (train shapes_train, test shapes_test, unordered pairs)",
     ["smal_sup_dfn_vanilla", "smal_sup_dfn_feature", "smal_unsup_dfn_vanilla", "smal_unsup_dfn_feature",
      "smal_unsup_dfn_wks_vanilla", "smal_unsup_dfn_wks_feature", "smal_unsup_dfn_wks_feature_pw1",
      "smal_sup_dgcnn_vanilla", "smal_sup_dgcnn_ours", "smal_unsup_dgcnn_vanilla", "smal_unsup_dgcnn_ours",
      "smal_unsup_dgcnn_ours_commute",
      "smal_sup_deltaconv_vanilla", "smal_sup_deltaconv_ours", "smal_unsup_deltaconv_vanilla",
      "smal_unsup_deltaconv_ours", "smal_sup_deltaconv_vanilla_6k",
      "smal_sup_deltaconv_ours_6k", "smal_sup_deltaconv_ours_9k_decay",
      "smal_sup_deltaconv_vanilla_9k_decay", "smal_sup_deltaconv_ours_12k_decay"]),
    ("SMAL_r turned onto one heading (a protocol of our own, not the paper's: every shape, test shapes "
     "included, turned about the vertical onto cow2's heading by the yaw measured from the ground truth, "
     "an oracle; no yaw augmentation)",
     ["smal_heading_unsup_dgcnn_vanilla", "smal_heading_unsup_dgcnn_ours", "smal_heading_unsup_deltaconv_vanilla",
      "smal_heading_unsup_deltaconv_ours", "smal_heading_unsup_deltaconv_vanilla_6k",
      "smal_heading_unsup_deltaconv_ours_6k"]),
    ("SMAL_r with the four training hippos left out of training, or with their pairs supervised "
     "(protocols of our own, not the paper's; the same test pairs, the two test hippos included)",
     ["smal_unsup_dfn_wks_feature_pw1", "smal_unsup_dfn_wks_feature_pw1_nohippo",
      "smal_unsup_dfn_wks_feature_pw1_suphippo"]),
    ("Ablation: DGCNN, FAUST_r unsupervised, 1000 iterations each (none and feature + smooth: the "
     "step-1000 snapshots of Table 1's runs)",
     [("faust_unsup_dgcnn_vanilla", "_step1000"), "abl_dgcnn_adjoint", "abl_dgcnn_adjoint_pw1",
      "abl_dgcnn_adjoint_euclidean", "abl_dgcnn_feature", "abl_dgcnn_smooth", "abl_dgcnn_adjoint_smooth",
      ("faust_unsup_dgcnn_ours", "_step1000"), "abl_dgcnn_ours_pw1", "abl_dgcnn_ours_norot"]),
    ("Other seeds: rows of Table 1 trained again with another seed (not counted in the targets, which "
     "judge the seed-0 rows)",
     [n for g in seed_groups().values() for s, n in g.items() if s]),
]


def entries(names):
    """``(row, results tag)`` of a table's entries: a row name (its own result) or a pair
    (a tagged result of it, e.g. a snapshot's ``_step1000``)."""
    return [(n, "") if isinstance(n, str) else tuple(n) for n in names]


def all_entries():
    """``(row, results tag)`` of every table's entries, in table order, each once (a row may
    sit in two tables, e.g. as the baseline of a table of its own)."""
    seen = {}
    for _, names in TABLES:
        for entry in entries(names):
            seen.setdefault(entry, None)
    return list(seen)



def shape_fm_errors(pairs):
    """``{shape: [FM error of each pair it is in]}`` over a result's per-pair rows."""
    per_shape = {}
    for p in pairs:
        for s in (p["shape1"], p["shape2"]):
            per_shape.setdefault(s, []).append(p["fm_error"])
    return per_shape


def worst_shapes(pairs, n=2):
    """The ``n`` shapes of the highest mean FM error over their pairs, the worst first (the
    distribution table's "worst shapes")."""
    return _worst_of(shape_fm_errors(pairs), n)


def _worst_of(per_shape, n=2):
    """:func:`worst_shapes` from the ``{shape: [FM errors]}`` of :func:`shape_fm_errors`."""
    return sorted(per_shape, key=lambda s: -statistics.mean(per_shape[s]))[:n]


def _fmt(x, digits=1):
    return "" if x is None else f"{x:.{digits}f}"


def load(name, tag=""):
    path = RESULTS / f"{name}{tag}.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def _pairs(meta):
    n, total = meta["n_pairs"], pairs_total(meta)
    return f"{n} pairs" if total in (None, n) else f"**first {n} of {total} pairs only**"


def row_cells(name, tag=""):
    label, over, iters, paper = ROWS[name]
    res = load(name, tag)
    sup = over["loss"] + (", the pairs with `supervised_shapes` supervised" if over.get("supervised_shapes") else "")
    head = [f"`{name}`" + (f" (`{tag[1:]}`)" if tag.startswith("_step") else ""), label, sup]
    if res is None:
        return head + [_fmt(paper[0]), _fmt(paper[1]), "not run", "not run", "", "", "", "", "", ""]
    m, meta = res["mean"], res["meta"]
    med_fm = statistics.median(r["fm_error"] for r in res["pairs"])
    med_nn = statistics.median(r["nn_error"] for r in res["pairs"])
    step = meta["step"]
    note = f"{step}" + ("" if step >= iters else f" (of {iters} planned)")
    if tag.startswith("_step"):  # a snapshot of a longer run, chosen for its step
        note = f"{step} (snapshot of the {iters}-iteration run)"
    sel = meta.get("selection")
    if sel:  # best.pt of a validated run
        note = (f"{step}, best validation FM ({sel['val_fm']:.2f}) of {sel['trained_to']} trained"
                + ("" if sel["trained_to"] >= iters else f" (of {iters} planned)"))
    warm = meta.get("config", {}).get("warm_start")
    if warm:  # a run continued from weights only: Adam's state was reset there
        at = meta.get("warm_start_step")
        note += f" (warm start from `{warm}`" + (f" at {at}" if at is not None else "") + ", optimiser reset)"
    return head + [_fmt(paper[0]), _fmt(paper[1]), _fmt(m["fm_error"], 2), _fmt(m["nn_error"], 2),
                   f"{med_fm:.2f} / {med_nn:.2f}",
                   _fmt(m["properness"], 2), _fmt(m["basis_alignment"], 1), _fmt(m["completeness1"], 3),
                   note, f"{_pairs(meta)}, {_hours(meta)} h, seed {meta['seed']}" + _norm_note(meta)]


def _hours(meta) -> str:
    """Training hours of a result (a validated run's: to the best step, then in all)."""
    h = f"{meta['train_seconds'] / 3600:.1f}"
    sel = meta.get("selection")
    if sel and math.isfinite(sel.get("train_seconds_total", math.nan)):
        h += f" (of {sel['train_seconds_total'] / 3600:.1f})"
    return h


def _norm_note(meta) -> str:
    """A flag for DGCNN / DeltaConv results evaluated with BatchNorm running averages, before
    the extractors normalised every shape with its own statistics (docs/learn.md)."""
    if meta.get("config", {}).get("extractor") in BATCHNORM_EXTRACTORS and "batchnorm" not in meta:
        return ", **evaluated with BatchNorm running averages (before per-shape statistics)**"
    return ""


HEADER = ["row", "paper row", "loss", "paper FM", "paper NN", "our FM", "our NN", "median FM / NN", "properness",
          "basis align.", "completeness", "iterations", "budget"]


def markdown(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def distribution(tags=("",)) -> str:
    """Per evaluated row (its result ``ROW{tag}.json`` for each of ``tags``, e.g. ``_on_SCAPE``):
    the number of pairs, shares of pairs under 5 and over 20 and of pairs whose NN error is
    at most their FM error, the two test shapes whose
    pairs fail most (mean FM error over the pairs that contain them), and the mean errors of
    the pairs that contain neither (a diagnostic of where the failures sit, not a score)."""
    rows = []
    for name, tag in ((n, t) for n in ROWS for t in tags):
        res = load(name, tag)
        if res is None or not res["pairs"]:
            continue
        pairs = res["pairs"]

        def share(key, test):
            return f"{100 * sum(test(p[key]) for p in pairs) / len(pairs):.0f}%"

        per_shape = shape_fm_errors(pairs)
        worst = _worst_of(per_shape)
        rest = [p for p in pairs if p["shape1"] not in worst and p["shape2"] not in worst]
        without = (f"{statistics.mean(p['fm_error'] for p in rest):.2f} / "
                   f"{statistics.mean(p['nn_error'] for p in rest):.2f} ({len(rest)})" if rest else "-")
        rows.append([f"`{name}{tag}`", str(len(pairs)), share("fm_error", lambda e: e < 5), share("nn_error", lambda e: e < 5),
                     share("fm_error", lambda e: e > 20), share("nn_error", lambda e: e > 20),
                     f"{100 * sum(p['nn_error'] <= p['fm_error'] for p in pairs) / len(pairs):.0f}%",
                     ", ".join(f"{s} ({statistics.mean(per_shape[s]):.1f})" for s in worst), without])
    return markdown(["row", "pairs", "FM < 5", "NN < 5", "FM > 20", "NN > 20", "NN <= FM", "worst shapes (their mean FM)",
                     "mean FM / NN without their pairs (pairs left)"], rows)


#: The supplementary's Table S1 (DGCNN, FAUST_r unsupervised): property, key in the results
#: files, paper before, paper after.
TABLE_S1 = [("basis alignment (lower is better)", "basis_alignment", 9.7, 4.8),
            ("properness (lower is better)", "properness", 9.6, 4.4),
            ("completeness (higher is better)", "completeness1", 0.69, 0.90)]


def table_s1(before="faust_unsup_dgcnn_vanilla", after="faust_unsup_dgcnn_ours", tag="") -> str:
    """Table S1: the theorem's conditions before and after the modifications (DGCNN), from
    the rows' results (``tag``: a tagged result of both, e.g. their ``_step1000`` snapshots)."""
    res = {name: load(name, tag) for name in (before, after)}
    rows = []
    for label, key, p_before, p_after in TABLE_S1:
        pct = key.startswith("completeness")

        def ours(name):
            if res[name] is None:
                return "not run"
            v = res[name]["mean"][key]
            flag = " (BatchNorm running averages)" if _norm_note(res[name]["meta"]) else ""
            return (f"{100 * v:.0f} %" if pct else f"{v:.2f}") + flag

        paper = (f"{100 * p_before:.0f} %", f"{100 * p_after:.0f} %") if pct else (f"{p_before}", f"{p_after}")
        rows.append([label, *paper, ours(before), ours(after)])
    return markdown(["property", "paper before", "paper after", f"ours before (`{before}{tag}`)",
                     f"ours after (`{after}{tag}`)"], rows)


def seeds_table() -> str:
    """Per row with other seeds (:func:`seed_groups`): FM / NN of each seed, their mean, sample
    standard deviation and range over the seeds run, and the mean against the paper. A seed
    without a result reads "not run" and is left out of the statistics, which say how many
    seeds they cover. A result whose recorded seed is not its name's raises."""
    groups = seed_groups()
    seeds = sorted({s for g in groups.values() for s in g})
    rows = []
    for base, names in groups.items():
        _, _, iters, (p_fm, p_nn) = ROWS[base]
        cells, runs = [], []
        for seed in seeds:
            res = load(names[seed]) if seed in names else None
            if seed not in names:
                cells.append("")
            elif res is None:
                cells.append("not run")
            else:
                if res["meta"]["seed"] != seed:
                    raise SystemExit(f"{names[seed]}: its results were trained with seed {res['meta']['seed']}, "
                                     f"not {seed}")
                fm, nn = float(res["mean"]["fm_error"]), float(res["mean"]["nn_error"])
                pairs = _pairs(res["meta"])
                cells.append(f"{fm:.2f} / {nn:.2f}" + ("" if pairs.endswith(" pairs") else f" ({pairs})"))
                runs.append((fm, nn))
        stats = ["", "", "", ""]
        if len(runs) >= 2:
            fms, nns = [r[0] for r in runs], [r[1] for r in runs]
            mean = (statistics.mean(fms), statistics.mean(nns))
            stats = [f"{mean[0]:.2f} / {mean[1]:.2f}", f"{statistics.stdev(fms):.2f} / {statistics.stdev(nns):.2f}",
                     f"{min(fms):.2f}-{max(fms):.2f} / {min(nns):.2f}-{max(nns):.2f}",
                     f"{_pct(mean[0], p_fm)} / {_pct(mean[1], p_nn)}" if p_fm and p_nn else ""]
        rows.append([f"`{base}` ({iters} iterations)", f"{p_fm} / {p_nn}", *cells, str(len(runs)), *stats])
    if not rows:
        return "No row has results of other seeds."
    return markdown(["row", "paper FM / NN", *(f"seed {s}" + (" (the row)" if s == 0 else " (`_seed" + str(s) + "`)")
                                              for s in seeds),
                     "seeds run", "mean FM / NN", "sd FM / NN", "range FM / NN", "mean vs paper"], rows)


def symmetric_table() -> str:
    """The results that hold symmetry-aware errors (``run.py eval`` on FAUST_r): plain and
    with a left-right swap forgiven point by point, and the share of the plain error that
    the swap explains."""
    rows = []
    for name, tag in all_entries():
        res = load(name, tag)
        if res is None or "fm_error_sym" not in res["mean"]:
            continue
        m = res["mean"]
        rows.append([f"`{name}{tag}`", ROWS[name][0], _fmt(m["fm_error"], 2), _fmt(m["nn_error"], 2),
                     _fmt(m["fm_error_sym"], 2), _fmt(m["nn_error_sym"], 2),
                     f"{100 * (1 - m['fm_error_sym'] / m['fm_error']):.0f}% / "
                     f"{100 * (1 - m['nn_error_sym'] / m['nn_error']):.0f}%", _pairs(res["meta"])])
    if not rows:
        return "No results with symmetry-aware errors yet (`run.py eval` records them on FAUST_r)."
    return markdown(["result", "paper row", "FM", "NN", "FM, swap forgiven", "NN, swap forgiven",
                     "share of FM / NN removed", "pairs"], rows)


def results_on(dataset: str):
    """``(name, tag, result)`` of every result of the tables evaluated on ``dataset``, in
    table order, then the generalisation results ``ROW_on_{dataset}*.json`` (``eval ROW --on
    DATASET``) in the order of the rows."""
    for name, tag in all_entries():
        res = load(name, tag)
        if res is not None and res["meta"].get("dataset") == dataset:
            yield name, tag, res
    for name in ROWS:
        for path in sorted(RESULTS.glob(f"{name}_on_{dataset}*.json")):
            tag = path.stem[len(name):]
            res = load(name, tag)
            if res is not None and res["meta"].get("dataset") == dataset:
                yield name, tag, res


def pair_means(pairs, keys=("fm_error", "nn_error")) -> str:
    """``"FM / NN"``: the means of two per-pair columns, or ``""`` without pairs or columns."""
    if not pairs or keys[0] not in pairs[0]:
        return ""
    return " / ".join(f"{statistics.mean(p[k] for p in pairs):.2f}" for k in keys)


def shape_split_table(shapes, label: str, dataset: str = "FAUST_r", rows=None) -> str:
    """Per result on ``dataset`` (:func:`results_on`; or only the results named in ``rows``,
    as ``ROW``, ``ROW_stepN`` or ``ROW_on_DATASET``): mean errors of the pairs with one of
    ``shapes`` and of the other pairs (plain, and with a swap forgiven where the result has
    them). ``label`` names the first group in the header. A ``SystemExit`` names a row with
    no result on ``dataset`` and a shape in no pair of the chosen results."""
    shapes = set(shapes)

    def means(pairs, sym):
        return pair_means(pairs, ("fm_error_sym", "nn_error_sym") if sym else ("fm_error", "nn_error"))

    chosen = [(name, tag, res) for name, tag, res in results_on(dataset)
              if rows is None or f"{name}{tag}" in rows]
    found = {f"{name}{tag}" for name, tag, _ in chosen}
    missing = [r for r in (rows or ()) if r not in found]
    if missing or not chosen:
        raise SystemExit(f"--rows: no result on {dataset} for {', '.join(missing)}" if missing
                         else f"--dataset: no results on {dataset}")
    seen = {n for _, _, res in chosen for p in res["pairs"] for n in (p["shape1"], p["shape2"])}
    absent = sorted(shapes - seen)
    if absent:
        raise SystemExit(f"--split: no pair of the chosen results on {dataset} has the shape(s) {', '.join(absent)}")
    out = []
    for name, tag, res in chosen:
        pairs = res["pairs"]
        hit = [p for p in pairs if p["shape1"] in shapes or p["shape2"] in shapes]
        rest = [p for p in pairs if p["shape1"] not in shapes and p["shape2"] not in shapes]
        out.append([f"`{name}{tag}`", ROWS[name][0], f"{len(hit)} / {len(rest)}", means(hit, False),
                    means(rest, False), means(hit, True), means(rest, True)])
    return markdown(["result", "paper row", f"pairs: {label} / other", f"FM / NN, {label}", "FM / NN, other",
                     f"swap forgiven, {label}", "swap forgiven, other"], out)


def pose8_table() -> str:
    """Per FAUST_r result of the tables: mean errors of the pairs with a pose-8 test shape and
    of the other pairs (plain, and with a swap forgiven where the result has them)."""
    return shape_split_table(FAUST_POSE8_TEST, "pose 8")


#: The rotation probe's file whose ``facing_apart`` flags split the SMAL_r test pairs (the
#: flags come from the ground-truth yaws, the same for every row; results.md's 63 / 73).
SMAL_HEADING_SPLIT = "smal_unsup_dgcnn_ours_aligned.json"


def heading_apart():
    """``{frozenset((shape1, shape2)): facing more than 90 degrees apart}`` over the SMAL_r test
    pairs, from :data:`SMAL_HEADING_SPLIT` (unordered: either direction of a pair); ``None``
    when that file is absent."""
    path = RESULTS / SMAL_HEADING_SPLIT
    if not path.is_file():
        return None
    return {frozenset((p["shape1"], p["shape2"])): bool(p["facing_apart"]) for p in json.loads(path.read_text())["pairs"]}


def heading_table() -> str:
    """Per SMAL_r result of the tables: mean FM / NN over the test pairs whose shapes face
    more than 90 degrees apart and over the others, the split read from
    :data:`SMAL_HEADING_SPLIT` (``python experiments/rotation_probe.py smal_unsup_dgcnn_ours
    --align cow2``). A diagnostic of where the failures sit, not a score."""
    apart = heading_apart()
    if apart is None:
        return f"Not run: the split needs {SMAL_HEADING_SPLIT} (`rotation_probe.py smal_unsup_dgcnn_ours --align cow2`)."

    rows = []
    for name, tag, res in results_on("SMAL_r"):
        keys = [frozenset((p["shape1"], p["shape2"])) for p in res["pairs"]]
        missing = [p for p, k in zip(res["pairs"], keys) if k not in apart]
        if missing or not keys:
            why = (f"split unavailable: pair {missing[0]['shape1']} / {missing[0]['shape2']} is not in "
                   f"{SMAL_HEADING_SPLIT}") if missing else "no pairs"
            rows.append([f"`{name}{tag}`", ROWS[name][0], why, "", "", ""])
            continue
        far = [p for p, k in zip(res["pairs"], keys) if apart[k]]
        alike = [p for p, k in zip(res["pairs"], keys) if not apart[k]]
        rows.append([f"`{name}{tag}`", ROWS[name][0], f"{len(far)} / {len(alike)}",
                     pair_means(far), pair_means(alike), pair_means(res["pairs"])])
    return markdown(["result", "paper row", "pairs: facing apart / alike", "FM / NN, facing apart",
                     "FM / NN, facing alike", "FM / NN, all"], rows)


#: The tables whose rows carry the issue's targets (Tables 1-3: FAUST_r and SMAL_r).
TARGET_TABLES = 3
#: "NN within 10 % of FM": the largest NN / FM ratio of a modified row that meets it.
NN_WITHIN = 1.10


def _pct(ours, paper) -> str:
    """``ours`` against ``paper`` as a signed percentage (``-12 %``: 12 % below the paper)."""
    return f"{100 * (ours / paper - 1):+.1f} %" if paper else ""


def _ratio(nn, fm) -> float:
    """NN / FM, with an FM of 0 giving inf (1 when NN is 0 too)."""
    return nn / fm if fm else (math.inf if nn else 1.0)


def _count(n: int, singular: str, plural: str) -> str:
    return f"{n} {singular if n == 1 else plural}"


def targets_table() -> str:
    """The issue's targets, row by row, for the rows of Tables 1-3 with a paper number: a
    modified row ("- Ours") meets them with FM and NN at or below the paper's and NN within
    10 % of FM (NN / FM <= 1.10, unrounded; the table prints three decimals); a vanilla row
    shows the paper's NN gap when its NN / FM is above 1.10 (the paper's own ratio beside it).
    Rows without a result say "not run", a result with a non-finite mean "no valid result"."""
    rows = [cells for cells, _ in _target_rows()]
    return markdown(["row", "paper row", "kind", "paper FM / NN", "our FM / NN", "FM vs paper", "NN vs paper",
                     "paper NN / FM", "our NN / FM", "target"], rows)


def targets_summary() -> str:
    """The counts of the targets table, as a sentence (what the Discussion quotes). Rows run on
    part of their pairs are counted and said; rows with a non-finite mean are left out and said."""
    rows = _target_rows()
    judged = [j for _, j in rows if j is not None]
    valid = [j for j in judged if j["valid"]]
    mod = [j for j in valid if j["kind"] == "modified"]
    van = [j for j in valid if j["kind"] == "vanilla"]

    def partial(group):
        k = sum(j["partial"] for j in group)
        if not k:
            return ""
        return " (on part of its test pairs)" if len(group) == 1 else f" ({k} of them on part of their test pairs)"

    met, fm_ok, nn_ok = (sum(j[key] for j in mod) for key in ("met", "fm_ok", "nn_ok"))
    within, gap = sum(j["within"] for j in mod), sum(j["gap"] for j in van)
    text = (f"Of the {_count(len(mod), 'modified row', 'modified rows')} run{partial(mod)}, "
            f"{met} {'meets' if met == 1 else 'meet'} all three targets, {fm_ok} "
            f"{'has' if fm_ok == 1 else 'have'} FM at or below the paper's, {nn_ok} NN at or below the paper's, "
            f"and {within} NN within 10 % of FM (or below it). Of the "
            f"{_count(len(van), 'vanilla row', 'vanilla rows')} run{partial(van)}, {gap} "
            f"{'shows' if gap == 1 else 'show'} the NN gap. Rows not run: {len(rows) - len(judged)}.")
    if len(valid) < len(judged):
        text += f" Rows without a valid result (a non-finite mean): {len(judged) - len(valid)}."
    return text


def _target_rows():
    """(table cells, judgement dict or None when not run) for each row of Tables 1-3 with a paper number."""
    out = []
    for _, names in TABLES[:TARGET_TABLES]:
        for name, tag in entries(names):
            label, _, _, (p_fm, p_nn) = ROWS[name]
            if p_fm is None or p_nn is None:
                continue
            res = load(name, tag)
            modified = " - Ours" in label
            kind = "modified" if modified else "vanilla"
            head = [f"`{name}`", label, kind, f"{p_fm} / {p_nn}"]
            if res is None:
                out.append((head + ["not run", "", "", "", "", "not run"], None))
                continue
            fm, nn = float(res["mean"]["fm_error"]), float(res["mean"]["nn_error"])
            pairs = _pairs(res["meta"])
            judged = {"kind": kind, "valid": math.isfinite(fm) and math.isfinite(nn),
                      "partial": pairs.startswith("**")}
            if not judged["valid"]:
                out.append((head + [f"{fm:.2f} / {nn:.2f}", "", "", "", "", "no valid result (a non-finite mean)"],
                            judged))
                continue
            ratio = _ratio(nn, fm)
            judged.update(fm_ok=fm <= p_fm, nn_ok=nn <= p_nn, within=ratio <= NN_WITHIN, gap=ratio > NN_WITHIN)
            judged["met"] = judged["fm_ok"] and judged["nn_ok"] and judged["within"]
            if modified:
                misses = [w for w, bad in (("FM above the paper", not judged["fm_ok"]),
                                           ("NN above the paper", not judged["nn_ok"]),
                                           ("NN not within 10 % of FM", judged["gap"])) if bad]
                verdict = "met" if not misses else "missed: " + ", ".join(misses)
            else:
                verdict = "gap shown" if judged["gap"] else "no NN gap"
            if judged["partial"]:
                verdict += f" ({pairs})"
            out.append((head + [f"{fm:.2f} / {nn:.2f}", _pct(fm, p_fm), _pct(nn, p_nn),
                                f"{_ratio(p_nn, p_fm):.3f}", f"{ratio:.3f}", verdict], judged))
    return out


#: The sets the FAUST_r-trained models are evaluated on (``run.py eval ROW --on SET``).
GENERALISATION_SETS = ("SCAPE", "TOSCA_r")


def generalisation_entries():
    """``(row, "_on_SET")`` for every Table 1 row with a result on another set, in Table 1's
    order (a row evaluated on one set only lists that one)."""
    return [(name, f"_on_{s}") for name, tag in entries(TABLES[0][1]) if not tag
            for s in GENERALISATION_SETS if (RESULTS / f"{name}_on_{s}.json").is_file()]


def report() -> str:
    parts = []
    for title, names in TABLES:
        parts += [f"### {title}", "", markdown(HEADER, [row_cells(n, t) for n, t in entries(names)]), ""]
    gen = []
    for name, tag in generalisation_entries():
        gen.append(row_cells(name, tag)[:2] + [tag[4:]] + row_cells(name, tag)[5:])
    parts += ["### Generalisation: FAUST_r-trained models on SCAPE (original meshes, not SCAPE_r) and TOSCA_r humans",
              "", markdown(["row", "paper row", "tested on", "our FM", "our NN", "median FM / NN", "properness",
                            "basis align.",
                            "completeness", "iterations", "budget"], gen), ""]
    parts += ["### Table S1: the theorem's conditions, DGCNN on FAUST_r unsupervised, before and after the "
              "modifications", "", "At the planned 3000 iterations:", "", table_s1(), "",
              "At 1000 iterations (the step-1000 snapshots of the same runs, the ablation's budget):", "",
              table_s1(tag="_step1000"), "",
              "Our basis alignment is `||Phi2 C - Pi21 Phi1||_F` summed over all vertices of a unit-area "
              "shape and our properness `||C - C_proper||_F^2` with the adjoint `C_proper`; the paper does "
              "not give its normalisation, so compare the before/after ratio, not the absolute values.", ""]
    parts += ["### Targets (the issue's): every modified row at or below the paper's FM and NN, with NN within "
              "10 % of FM; every vanilla row showing the paper's NN gap (NN more than 10 % above FM)", "",
              targets_table(), "", targets_summary(), ""]
    parts += ["### Seeds: the spread of the rows trained with more than one seed", "",
              "Each seed sets the initial weights, the order of the training pairs and the augmentation; "
              "the evaluation (all test pairs) is the same. sd: the sample standard deviation over the "
              "seeds run.", "", seeds_table(), ""]
    parts += ["### Distribution of the per-pair errors", "", distribution(), ""]
    parts += ["### Distribution of the per-pair errors, generalisation (FAUST_r-trained models on SCAPE and "
              "TOSCA_r humans)", "", distribution(("_on_SCAPE", "_on_TOSCA_r")), ""]
    parts += ["### Symmetry-aware errors (a left-right swap forgiven, point by point: a diagnostic, not a score)",
              "", symmetric_table(), ""]
    parts += [f"### FAUST_r: the pairs with a pose-8 test shape ({', '.join(FAUST_POSE8_TEST)}) against the others "
              "(a diagnostic of where the failures sit, not a score)", "", pose8_table(), ""]
    parts += ["### SMAL_r: the test pairs whose shapes face more than 90 degrees apart (as stored) against the "
              "others (a diagnostic of where the failures sit, not a score)", "", heading_table(), ""]
    return "\n".join(parts)


BEGIN, END = "<!-- tables:begin (experiments/report.py) -->", "<!-- tables:end -->"


def update(page: Path, text: str) -> None:
    """Replace the text between the BEGIN and END markers of ``page`` (atomically)."""
    from geofmap.io import atomic_write

    old = page.read_text()
    if BEGIN not in old or END not in old:
        raise SystemExit(f"{page} lacks the markers {BEGIN!r} ... {END!r}")
    head, rest = old.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    atomic_write(page, lambda fh: fh.write(head + BEGIN + "\n\n" + text + "\n" + END + tail), mode="w")


def loss_windows(name: str, window: int = 250) -> list:
    """The training curve of a row (``experiments/results/ROW.metrics.csv``, the log that
    ``run.py park`` / ``eval`` copy beside its results) in windows of ``window`` steps: per
    window ``(end - window, end]`` (``end`` a multiple of ``window``; the docs' "250-step mean at
    S" or "over steps S-250 to S"), the logged steps in it, the mean and largest loss, the mean
    properness term and the median gradient norm (NaN where the log has no such column)."""
    if window < 1:
        raise ValueError(f"`window` must be >= 1, got {window}")
    path = RESULTS / f"{name}.metrics.csv"
    if not path.is_file():
        raise SystemExit(f"report: no training log {path} (run.py eval or park ROW writes it)")
    with open(path, newline="") as fh:
        logged = list(csv.DictReader(fh))
    if not logged or "loss" not in logged[0]:
        raise SystemExit(f"report: {path} has no loss column")
    by_end: dict = {}
    for r in logged:
        by_end.setdefault(-(-int(r["step"]) // window) * window, []).append(r)

    def column(rows, key):
        return [float(r[key]) for r in rows if r.get(key) not in (None, "")]

    out = []
    for end, rows in sorted(by_end.items()):
        loss, proper, grad = column(rows, "loss"), column(rows, "proper_loss"), column(rows, "grad_norm")
        out.append({"end": end, "n_logged": len(rows), "mean_loss": statistics.fmean(loss), "max_loss": max(loss),
                    "mean_proper": statistics.fmean(proper) if proper else math.nan,
                    "median_grad": statistics.median(grad) if grad else math.nan})
    return out


def loss_table(names, window: int = 250) -> str:
    """:func:`loss_windows` of each row, one markdown table per row."""
    blocks = []
    for name in names:
        rows = [[f"{w['end'] - window}-{w['end']}", str(w["n_logged"]), f"{w['mean_loss']:.2f}", f"{w['max_loss']:.2f}",
                 *("-" if math.isnan(w[k]) else f"{w[k]:.{d}f}" for k, d in (("mean_proper", 2), ("median_grad", 0)))]
                for w in loss_windows(name, window)]
        blocks.append(f"`{name}` ({window}-step windows of `experiments/results/{name}.metrics.csv`)\n\n"
                      + markdown(["steps", "logged", "mean loss", "largest", "mean properness term",
                                  "median grad norm"], rows))
    return "\n\n".join(blocks)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--update", help="a markdown page whose tables block is replaced")
    p.add_argument("--split", nargs="+", metavar="SHAPE",
                   help="print only the mean errors of the pairs with one of these shapes against the others")
    p.add_argument("--dataset", help="with --split: the results on this dataset (default FAUST_r; TOSCA_r "
                                     "or SCAPE: the generalisation results)")
    p.add_argument("--rows", nargs="+", metavar="ROW",
                   help="with --split: only these results (ROW, ROW_stepN or ROW_on_DATASET)")
    p.add_argument("--losses", nargs="+", metavar="ROW",
                   help="print the training loss of these rows in windows of --window steps")
    p.add_argument("--window", type=int, default=250, help="with --losses: the window in steps (default 250)")
    a = p.parse_args(argv)
    if a.window < 1:
        p.error(f"--window must be >= 1, got {a.window}")
    if a.losses:
        if a.update or a.split:
            p.error("--losses prints a table of its own: no --update or --split")
        print(loss_table(a.losses, a.window))
        return
    if not a.split and (a.dataset or a.rows):
        p.error("--dataset and --rows go with --split")
    if a.split:
        if a.update:
            raise SystemExit("report: --split prints a table of its own; it cannot --update a page")
        print(shape_split_table(a.split, ", ".join(a.split), a.dataset or "FAUST_r", a.rows))
        return
    text = report()
    print(text)
    if a.update:
        update(Path(a.update), text)


if __name__ == "__main__":
    main()
