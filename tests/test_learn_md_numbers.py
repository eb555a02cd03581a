"""The numbers of docs/learn.md's prose against the committed files they come from.

One test a section of the page. Each flattens the page (``" ".join(text.split())``), computes a
phrase from the files with the page's formatting and asserts it is in the page. The files: the
result files and training logs under ``experiments/results``, the shipped models' metadata
(``geofmap_learn/pretrained_models``), the benchmark outputs under ``benchmarks/results`` and,
for the library's constants and defaults, the code. Numbers tested elsewhere are not repeated
here: the DeltaConv rows (``tests/test_experiments_run.py``), the pretrained table
(``tests/test_learn_pretrained.py``) and the fenced ``# bench_*`` blocks
(``tests/test_docs_verbatim.py``).

The page is read through the module global :data:`LEARN` at call time, so the tests of the tests
at the end point it at a modified copy and check that a test then fails.
"""

import csv
import inspect
import re

import pytest
from git_history import git_show

pytest.importorskip("torch")

from results_page import fn, load, means, medians, training_log  # noqa: E402
from test_experiments_run import REPO, _hippo_groups, _mean, _result_in_history, runpy_mod  # noqa: E402

from geofmap_learn import functional, models, modules, operators, pretrained  # noqa: E402
from geofmap_learn.config import TrainConfig  # noqa: E402

#: The page the tests read (a test of the tests points it at a modified copy).
LEARN = REPO / "docs" / "learn.md"
BENCH = REPO / "benchmarks" / "results"
FAUST_KEYS = ("fm_error", "nn_error")


def page():
    """The page's text, read now from :data:`LEARN`."""
    return LEARN.read_text()


def has(*phrases):
    """Assert that each phrase is in the flattened page."""
    flat = " ".join(page().split())
    for p in phrases:
        assert p in flat, p


def sci(x):
    """``5e-4``, ``2.5e-4``: a small number as the page writes it."""
    mant, exp = f"{x:e}".split("e")
    return f"{float(mant):g}e{int(exp)}"


def bench_tables(name, text=None):
    """The tables of a benchmark output ``benchmarks/results/NAME``, by the ``## `` heading above
    them: a list of rows, each a dict from the header's cells to the row's (stripped strings)."""
    text = (BENCH / name).read_text() if text is None else text
    tables, heading = {}, None
    for line in text.splitlines():
        if line.startswith("## "):
            heading = line[3:].strip()
        elif line.startswith("|") and not line.startswith("|-"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if heading not in tables:
                tables[heading] = {"header": cells, "rows": []}
            else:
                tables[heading]["rows"].append(dict(zip(tables[heading]["header"], cells)))
    return {h: t["rows"] for h, t in tables.items()}


def train_table(name, text=None):
    """The training-iteration table of a ``bench_learn`` output: config -> row."""
    (rows,) = [t for h, t in bench_tables(name, text).items() if h.startswith("Training iteration (forward")]
    return {r["config"]: r for r in rows}


def median_s(name, config, text=None):
    return float(train_table(name, text)[config]["median s"])


def test_learn_md_pieces_and_properness_constants_are_the_code():
    """"The pieces", "The fmap layer", "Properness", "Memory", the option paragraph and "As-smooth-
    as-possible extractors": sizes, defaults and thresholds the page quotes are those of the code
    (geofmap_learn/operators.py, models.py, modules.py, functional.py, config.py)."""
    k = inspect.signature(operators.compute_operators).parameters["k"].default
    dfn = inspect.signature(models.DiffusionNet).parameters
    dg = inspect.signature(models.DGCNN).parameters
    dc = inspect.signature(models.DeltaConv).parameters
    has(f"`compute_operators(mesh, k={k})`: unit-area vertices, lumped mass, {k} eigenpairs",
        f"width {dfn['width'].default}, {dfn['n_blocks'].default} blocks, {dfn['out_channels'].default} outputs",
        f"`DGCNN` (EdgeConv on a dynamic {dg['k'].default}-NN graph, part-segmentation configuration, "
        f"{dg['emb_dims'].default}-d global feature, {dg['out_channels'].default} outputs)",
        f"layers {'/'.join(map(str, dc['channels'].default))}, maximum aggregation over a fixed {dc['k'].default}-NN graph",
        f"aggregation over the {dc['k'].default} nearest neighbours in 3-D")
    net = inspect.signature(modules.DeepFmapNet).parameters
    has(f"`DeepFmapNet` uses the resolvent term with weight {sci(net['resolvent_weight'].default)} by default",
        f"(eq. 6, `tau = {net['temperature'].default}`)")
    has(f"`functional.DENSE_MAX_ENTRIES = {functional.DENSE_MAX_ENTRIES / 1e6:.0f}e6` entries",
        f"block by block of rows ({functional._SHARED_BLOCK_ENTRIES // 10**6}M entries a block)",
        f"(memory `O(chunk * n1)`, {functional._CHUNK_ENTRIES // 10**6}M entries a chunk)")
    assert 6000 * 6000 == functional.DENSE_MAX_ENTRIES  # "e.g. two 6k-vertex shapes"
    sm = inspect.signature(models.Smoothed).parameters
    has(f"`Smoothed(extractor, n_eig={sm['n_eig'].default}, init_time={sci(sm['init_time'].default)})`",
        f"`j = {sm['n_eig'].default}` and a learnable `t` per layer")
    cfg = TrainConfig()
    has(f"(`--noise {cfg.noise}`, unit-area units) and a random scale in `[{cfg.scale_min}, {cfg.scale_max}]`",
        f"The paper states a constant Adam learning rate of {sci(cfg.lr)}, the default here")
    assert cfg.temperature == net["temperature"].default and cfg.proper_weight is None  # default by loss


def test_learn_md_properness_adjoint_variant_is_the_probe_file():
    """"Properness": on FAUST_r's ground-truth fmaps the scalar-product soft map's hard map is
    "twice as wrong" as the nearest neighbour's, from
    experiments/results/adjoint_probe_abl_dgcnn_adjoint.json (its means over the probed pairs)."""
    truth = load("adjoint_probe_abl_dgcnn_adjoint")["mean"]["truth"]
    ratio = truth["error_dot"] / truth["error_euclidean"]
    assert round(ratio) == 2 and abs(ratio - 2) < 0.1, ratio
    has("on FAUST_r's ground-truth fmaps its hard map is twice as wrong")


def _scale_rows():
    """benchmarks/results/bench_deltaconv_scale.md: ``(shape, layer, block) -> (raw, normalised)``
    and ``shape -> |G|_inf``."""
    pat = re.compile(r"^\| (tr_reg_\d+) \(n=\d+, \|G\|_inf=([\d.]+)\) \| (\d) +\| (.+?) +\| (\S+) +\| (\S+) +\|$")
    rows, norms = {}, {}
    for line in (BENCH / "bench_deltaconv_scale.md").read_text().splitlines():
        if m := pat.match(line):
            shape, g, layer, block, raw, normed = m.groups()
            rows[shape, int(layer), block] = (raw, normed)
            norms[shape] = float(g)
    return rows, norms


def test_learn_md_deltaconv_operator_scale_is_bench_deltaconv_scale():
    """"DeltaConv", the operator norm: ``|G|_inf`` of tr_reg_000 and tr_reg_080, the table of the
    second layer's input blocks on tr_reg_000 (raw and normalised RMS), the gradient of the scalar
    features after normalisation, ``1 / |G|_inf`` and the sizes of div, curl and the Hodge
    Laplacian against the features they join; from benchmarks/results/bench_deltaconv_scale.md."""
    rows, norms = _scale_rows()
    assert len(rows) == 28 and set(norms) == {"tr_reg_000", "tr_reg_080"}
    has(f"({norms['tr_reg_000']:.0f} on `tr_reg_000`, {norms['tr_reg_080']:.0f} on `tr_reg_080`)",
        f"`1 / |G|_inf = 1 / {norms['tr_reg_000']:.0f}`")
    second = [(b, v) for (s, layer, b), v in rows.items() if s == "tr_reg_000" and layer == 2]
    table = ["| block | raw `G` | `G / |G|_inf` |", "|-------|---------|---------------|"]
    table += [f"| {b.replace('|', chr(92) + '|')} | {raw} | {normed} |" for b, (raw, normed) in second]
    assert "\n".join(table) + "\n" in page()
    grad = rows["tr_reg_000", 2, "vector: grad x (and J grad x)"][1]
    has(f"the gradient of the scalar features ({float(grad):.3f} in the second layer above)")
    # "div and curl come out a hundred to a few hundred times, and the Hodge Laplacian about 1e5
    # times, larger than the features they are concatenated with" (tr_reg_000, both layers, raw G)
    for layer in (1, 2):
        x, v = (float(rows["tr_reg_000", layer, b][0]) for b in ("scalar: x", "vector: v"))
        for b in ("scalar: div v", "scalar: curl v"):
            assert 100 <= float(rows["tr_reg_000", layer, b][0]) / x < 1000, (layer, b)
        assert 10**4.5 <= float(rows["tr_reg_000", layer, "vector: Hodge Laplacian of v"][0]) / v < 10**5.7, layer
    has("div and curl come out a hundred to a few hundred times, and the Hodge Laplacian about 1e5")


def test_learn_md_warm_start_caution_is_the_continuations_files():
    """"Caution, measured": the shipped 1900-iteration DGCNN continued to 3000 by a warm start, its
    first-60-pair NN before and 100 steps after, FM before and at 3000. From the shipped model's
    metadata, experiments/results/faust_unsup_dgcnn_ours_step{2000,3000}.json and, for step 1900
    (running averages, as the step files), faust_unsup_dgcnn_ours.json before commit 7411327."""
    assert pretrained.metadata("faust_unsup_dgcnn_ours")["iterations"] == 1900
    s2000, s3000 = load("faust_unsup_dgcnn_ours_step2000"), load("faust_unsup_dgcnn_ours_step3000")
    for s, step in ((s2000, 2000), (s3000, 3000)):
        assert s["meta"]["step"] == step and s["meta"]["config"]["warm_start"] == "pretrained:faust_unsup_dgcnn_ours"
    before = _result_in_history("7411327^", "faust_unsup_dgcnn_ours")
    assert before["meta"]["step"] == 1900 and len(before["pairs"]) == 60 == len(s2000["pairs"])
    assert s2000["meta"]["step"] - before["meta"]["step"] == 100
    has(f"Continuing the shipped 1900-iteration DGCNN (`faust_unsup_dgcnn_ours`) this way to "
        f"{s3000['meta']['config']['iterations']} iterations made it much worse",
        f"on the first 60 FAUST_r test pairs NN went from {before['mean']['nn_error']:.1f} to "
        f"{s2000['mean']['nn_error']:.1f} within 100 steps, FM from {before['mean']['fm_error']:.1f} to "
        f"{_mean(s3000['pairs'][:60], 'fm_error'):.1f} by step 3000",
        "the 1900-iteration values are `experiments/results/faust_unsup_dgcnn_ours.json` as committed before 7411327")


def test_learn_md_validation_paragraph_is_the_dgcnn_results():
    """"Validation and early stopping": DGCNN with properness and smoothing at 1000 and 3000
    iterations, all 190 pairs, from experiments/results/faust_unsup_dgcnn_ours_step1000.json and
    faust_unsup_dgcnn_ours.json."""
    s1000, full = load("faust_unsup_dgcnn_ours_step1000"), load("faust_unsup_dgcnn_ours")
    assert (s1000["meta"]["step"], full["meta"]["step"]) == (1000, 3000)
    cfg = full["meta"]["config"]
    assert cfg["extractor"] == "dgcnn" and cfg["smooth"] and cfg["properness"] == "feature"
    has(f"read {fn(s1000['mean'], d=1)} at 1000 iterations and {fn(full['mean'], d=1)} at 3000")


def test_learn_md_lr_schedule_paragraph_is_the_6k_rows():
    """"Learning-rate schedule and gradient clipping": the constant-rate 6k rows leave their low-
    loss state within 2000 steps (their largest logged loss), the decay row's rates by step, its
    result, the modified row's blow-up step (first gradient norm above 100) and result, the pw1
    row's result. From experiments/results/faust_unsup_dfn_wks_*_6k*.json / .metrics.csv and the
    rows' configs (experiments/run.py)."""
    for row in ("faust_unsup_dfn_wks_vanilla_6k", "faust_unsup_dfn_wks_feature_6k"):
        log = training_log(row)
        assert load(row)["meta"]["warm_start_step"] == 3000 and {r["lr"] for r in log} == {1e-3}
        assert max(log, key=lambda r: r["loss"])["step"] - 3000 <= 2000, row
    has("both left their low-loss state within 2000 steps")
    van = "faust_unsup_dfn_wks_vanilla_6k_decay"
    cfg = runpy_mod.config_for(van)
    r0, r1 = cfg.lr_at(3000), cfg.lr_at(4000)
    assert cfg.lr_at(3999) == r0 and cfg.lr_at(5999) == r1
    log = training_log(van)
    assert {r["lr"] for r in log if r["step"] <= 4000} == {r0} and {r["lr"] for r in log if r["step"] > 4000} == {r1}
    has(f"`--lr-decay-every {cfg.lr_decay_every} --lr-decay {cfg.lr_decay}` ({sci(r0)}, then {sci(r1)} from step 4000)",
        f"kept it to the end and reads FM {load(van)['mean']['fm_error']:.2f} / NN {load(van)['mean']['nn_error']:.2f} "
        f"(row `{van}`)")
    feat = "faust_unsup_dfn_wks_feature_6k_decay"
    broke = next(r["step"] for r in training_log(feat) if r["grad_norm"] > 100)
    has(f"blew up at step {broke:.0f} all the same ({fn(load(feat)['mean'])}, `{feat}`)")
    pw1 = "faust_unsup_dfn_wks_feature_pw1_6k_decay"
    assert runpy_mod.config_for(pw1).proper_weight == 1
    has(f"(`--proper-weight 1`) the same continuation stayed stable and reads {fn(load(pw1)['mean'])} (`{pw1}`)")


def _record(name):
    """A shipped model's metadata and its per-pair records as dicts (shape1, shape2, FM, NN)."""
    meta = pretrained.metadata(name)
    return meta, [dict(zip(("shape1", "shape2", *FAUST_KEYS), p)) for p in meta["pairs"]]


def test_learn_md_pretrained_notes_are_the_records():
    """"Pretrained models", the notes on single models: the best model and its seeds, its
    3000-iteration model, the paper's numbers, the first-60-pair DGCNN against its clean rerun and
    the validated DGCNN, the SMAL_r medians and hippo split. From the shipped models' metadata
    (geofmap_learn/pretrained_models/*.json), the rows' result files and run.ROWS (paper)."""
    best, best_pairs = _record("faust_unsup_diffusionnet_wks_feature_pw1_6k_decay")
    res = load("faust_unsup_dfn_wks_feature_pw1_6k_decay")
    pfm, pnn = runpy_mod.ROWS["faust_unsup_dfn_wks_feature_pw1_6k_decay"][3]
    assert all(max(p["fm_error"], p["nn_error"]) < 5 for p in best_pairs)
    assert res["meta"]["warm_start_step"] == 3000 and best["iterations"] == 6000
    cfg, base = res["meta"]["config"], load("faust_unsup_dfn_wks_feature_pw1")["meta"]["config"]
    assert (cfg["lr_decay_every"], cfg["lr_decay"], base["lr_decay_every"], base["lr"]) == (2000, 0.5, 0, 1e-3)
    seeds = [load(f"faust_unsup_dfn_wks_feature_pw1_6k_decay_seed{s}")["mean"] for s in (1, 2)]
    assert all(best[k] < s[k] for s in seeds for k in FAUST_KEYS)  # "the best of three seeds"
    has(f"FM {best['fm_error']:.2f} / NN {best['nn_error']:.2f} against the paper's {pfm} / {pnn}, every test pair "
        "under 5 with both maps",
        f"(the others, not shipped: {fn(seeds[0])} and {fn(seeds[1])})")
    longer = load("faust_unsup_dfn_wks_feature_pw1_9k_decay")
    assert longer["meta"]["step"] == 9000 and all(best[k] < longer["mean"][k] for k in FAUST_KEYS)
    assert not any(n.startswith("faust") and "9k" in n for n in pretrained.available())
    has(f"and of its own continuation to 9000 iterations ({fn(longer['mean'])}, not shipped)")
    b3, b3_pairs = _record("faust_unsup_diffusionnet_wks_feature_pw1")
    assert all(max(p["fm_error"], p["nn_error"]) < 5 for p in b3_pairs) and b3["iterations"] == 3000
    has(f"is its 3000-iteration model: FM {b3['fm_error']:.2f} / NN {b3['nn_error']:.2f}, every test pair under 5")
    plain, _ = _record("faust_unsup_diffusionnet_wks_feature")
    pfm, pnn = runpy_mod.ROWS["faust_unsup_dfn_wks_feature"][3]
    has(f"the paper's loss: NN {plain['nn_error']:.2f} against the paper's {pnn}, and an FM of "
        f"{plain['fm_error']:.2f} that misses the paper's {pfm}")
    dg, dg_pairs = _record("faust_unsup_dgcnn_ours")
    rerun = load("faust_unsup_dgcnn_ours")
    head = rerun["pairs"][:dg["n_pairs"]]
    assert [(p["shape1"], p["shape2"]) for p in head] == [(p["shape1"], p["shape2"]) for p in dg_pairs]
    assert rerun["meta"]["step"] == 3000
    has(f"`faust_unsup_dgcnn_ours` stopped at {dg['iterations']} iterations and is recorded on the first "
        f"{dg['n_pairs']} test pairs",
        f"A clean rerun of the row to 3000 iterations reads {means(head)} on the same pairs")
    val, val_pairs = _record("faust_unsup_dgcnn_ours_val")
    with open(runpy_mod.RESULTS / "faust_unsup_dgcnn_ours_val.validation.csv", newline="") as fh:
        vlog = list(csv.DictReader(fh))
    assert int(vlog[-1]["best_step"]) == val["iterations"] and val["config"]["val_shapes"] == 10
    has(f"taken at its best validation step ({val['iterations']} of {val['selection']['trained_to']}). On the first "
        f"60 pairs it reads {means(val_pairs[:60])}, where the {dg['iterations']}-iteration model reads {fn(dg)}")
    smal, smal_pairs = _record("smal_unsup_diffusionnet_wks_feature")
    has(f"`smal_unsup_diffusionnet_wks_feature`: its median is {medians(smal_pairs)}")
    _, sp_pairs = _record("smal_unsup_diffusionnet_wks_feature_pw1")
    _, one, both, rest = _hippo_groups("smal_unsup_dfn_wks_feature_pw1")
    hippo = one + [both]
    assert sum(p["fm_error"] > 20 for p in hippo) == len(hippo) - 1  # "the hippo pairs but one still fail"
    has(f"median {medians(sp_pairs)}, and {means(rest)} on the {len(rest)} test pairs without a hippo; the "
        f"{len(hippo)} hippo pairs but one still fail")


def test_learn_md_memory_paragraph_is_bench_learn_memory():
    """"Speed and memory", the paragraph after the soft-map memory table: peak MiB, seconds and
    ratios at 5k, 10k and 50k vertices, from benchmarks/results/bench_learn_memory.md."""
    (rows,) = bench_tables("bench_learn_memory.md").values()

    def kind(impl):
        return "chunked" if "dense=False" in impl else "naive" if impl == "naive dense" else "ours"

    t = {(int(r["n1 = n2"]), kind(r["implementation"])): r for r in rows}
    assert len(t) == len(rows) == 9

    def sec(n, k):
        return float(t[n, k]["seconds"])

    def mib(n, k):
        return t[n, k]["peak MiB above baseline"]

    assert t[50000, "naive"]["seconds"] == "not run"
    gib = re.fullmatch(r"needs ~(\d+) GiB", mib(50000, "naive")).group(1)
    has(f"The 50k-vertex pair needs {mib(50000, 'ours')} MiB above the process's baseline with the default path (the "
        f"shared exponential by blocks) and takes {sec(50000, 'ours'):.0f} s, "
        f"{sec(50000, 'chunked') / sec(50000, 'ours'):.1f}x faster than the two chunked soft maps of `dense=False` "
        f"({sec(50000, 'chunked'):.0f} s, {mib(50000, 'chunked')} MiB)",
        f"the naive formula would need about {gib} GiB and was not run",
        f"At 5k vertices the default path uses {mib(5000, 'ours')} MiB (the naive one {mib(5000, 'naive')}) and is "
        f"{sec(5000, 'naive') / sec(5000, 'ours'):.1f}x faster than the naive formula; at 10k, {mib(10000, 'ours')} MiB "
        f"against {float(mib(10000, 'naive')) / 1024:.1f} GiB, {sec(10000, 'naive') / sec(10000, 'ours'):.1f}x faster")


def test_learn_md_training_iteration_prose_is_the_bench_learn_outputs():
    """"Speed and memory", the prose between the training-iteration blocks: "Target missed" (2
    threads, this code against fa4cb52, and fa4cb52 on the earlier machine), DGCNN after the k-d
    tree, DeltaConv's step, EdgeConv per point against the reference layout. From
    benchmarks/results/bench_learn_train{,_fa4cb52,_deltaconv,_dgcnn}.md and
    ``git show fa4cb52:benchmarks/results/bench_learn_train.md``."""
    feat, plain = "DiffusionNet + feature properness", "DiffusionNet, no properness"
    now, old = "bench_learn_train.md", "bench_learn_train_fa4cb52.md"
    has(f"DiffusionNet + feature-based properness takes {median_s(now, feat):.2f} s with 2 threads, "
        f"{median_s(old, feat):.2f} s for the code before these changes in the same session; without properness "
        f"{median_s(now, plain):.2f} s against {median_s(old, plain):.2f} s")
    there = git_show("fa4cb52:benchmarks/results/bench_learn_train.md")
    has(f"the same `fa4cb52` code read {median_s(None, plain, there):.3f} s and {median_s(None, feat, there):.3f} s there")
    dg, dc = "DGCNN, no properness, no smoothing", "bench_learn_train_deltaconv.md"
    has(f"DGCNN without anything reads {median_s(dc, dg):.2f} s against {median_s(now, dg):.2f} s in the table above",
        f"DeltaConv takes {median_s(dc, 'DeltaConv, no properness, no smoothing'):.1f} s a step, "
        f"{median_s(dc, 'DeltaConv + feature properness + smoothing'):.1f} s with feature-based properness and smoothing")
    ref, per_point = (median_s("bench_learn_train_dgcnn.md", c) for c in (dg + ", edge input formed (reference layout)", dg))
    has(f"makes a plain DGCNN step {ref / per_point:.1f} times faster than the reference layout in this run "
        f"({ref:.2f} / {per_point:.2f} s;")


def test_learn_md_csr_table_is_the_two_bench_learn_runs():
    """"Sparse products in CSR": the before / after table, medians and their ratio, from
    benchmarks/results/bench_learn_train_7fa09a9.md and bench_learn_train_roofline.md."""
    before, after = train_table("bench_learn_train_7fa09a9.md"), train_table("bench_learn_train_roofline.md")
    assert list(before) == list(after)
    lines = ["| config | before (`7fa09a9`), median s | CSR products, median s | ratio |",
             "|--------|------------------------------|------------------------|-------|"]
    for c in before:
        b, a = float(before[c]["median s"]), float(after[c]["median s"])
        lines.append(f"| {c} | {before[c]['median s']} | {after[c]['median s']} | {a / b:.2f} |")
    assert "\n".join(lines) + "\n" in page()


def test_learn_md_roofline_block_and_target_paragraph_are_bench_learn_train_roofline():
    """The ``--roofline`` tables quoted from the same run, verbatim, and "What this says about the
    target": dense GFLOP of the step and of the properness term, the recomputation counted from
    the shapes (2 n1 n2 x 128), the time in dense products, the bound at the best rate, what is
    left for the rest, and the extrapolation to the earlier machine. From
    benchmarks/results/bench_learn_train_roofline.md, bench_learn_train_fa4cb52.md and
    ``git show fa4cb52:benchmarks/results/bench_learn_train.md``."""
    text = (BENCH / "bench_learn_train_roofline.md").read_text()
    block = page().split("```\n## Dense float32 products", 1)[1].split("```", 1)[0]
    assert ("## Dense float32 products" + block).strip() in text
    tabs = bench_tables("bench_learn_train_roofline.md")
    rate = max(float(r["GFLOP/s"]) for r in tabs["Dense float32 products, torch.mm (median of 5 timings)"])
    (bound,) = [t for h, t in tabs.items() if h.startswith("Training iteration against its dense products")]
    row = {r["config"]: r for r in bound}
    feat, plain = row["DiffusionNet + feature properness"], row["DiffusionNet, no properness"]
    g, g0 = float(feat["dense GFLOP (fwd + bwd)"]), float(plain["dense GFLOP (fwd + bwd)"])
    n1, n2 = map(int, feat["vertices"].split(" / "))
    recompute = 2 * n1 * n2 * 128 / 1e9
    dense_s, measured = float(feat["s in dense products"]), float(feat["measured median s"])
    lower, without = float(feat["lower bound s"]), (g - recompute) / rate
    target = 0.6
    has(f"The step has {g:.1f} GFLOP of dense products ({g0:.1f} of them DiffusionNet's, {g - g0:.1f} the properness "
        f"term's: the scores, their recomputation in the backward pass, about {recompute:.1f} GFLOP",
        f"In this run they took {dense_s:.2f} s by themselves",
        f"({rate:.0f} GFLOP/s) they would need {lower:.2f} s, or {without:.2f} s without the recomputation, leaving "
        f"{target - round(lower, 2):.2f} to {target - round(without, 2):.2f} s",
        f"which take about {measured - dense_s:.2f} s now (the step's {feat['measured median s']} s less its "
        f"{feat['s in dense products']} s of dense products)")
    assert abs(g * 1e9 / rate / 1e9 - lower) < 1e-3  # the bound is the FLOPs at the best rate
    f = "DiffusionNet + feature properness"
    there = median_s(None, f, git_show("fa4cb52:benchmarks/results/bench_learn_train.md"))
    here = median_s("bench_learn_train_fa4cb52.md", f)
    current = median_s("bench_learn_train_roofline.md", f)
    has(f"ran the code of `fa4cb52` {here / there:.1f} times faster than this one on the target row ({there:.3f} s "
        f"there, {here:.3f} s here, see above)",
        f"the current code would take about {current / (here / there):.2f} s there")


# --- tests of the tests: each fails on a page with one of its numbers changed --------------------

MUTATIONS = [
    (test_learn_md_warm_start_caution_is_the_continuations_files, "NN went from 17.2 to 29.3", "NN went from 17.2 to 29.4"),
    (test_learn_md_validation_paragraph_is_the_dgcnn_results, "13.4 / 13.2 at 1000", "13.5 / 13.2 at 1000"),
    (test_learn_md_deltaconv_operator_scale_is_bench_deltaconv_scale, "| 559 | 0.131 |", "| 559 | 0.132 |"),
    (test_learn_md_deltaconv_operator_scale_is_bench_deltaconv_scale, "1548 on `tr_reg_000`", "1549 on `tr_reg_000`"),
    (test_learn_md_lr_schedule_paragraph_is_the_6k_rows, "at step 3540 all", "at step 3550 all"),
    (test_learn_md_pretrained_notes_are_the_records, "reads 7.20 / 7.02", "reads 7.21 / 7.02"),
    (test_learn_md_memory_paragraph_is_bench_learn_memory, "3.6x faster", "3.5x faster"),
    (test_learn_md_training_iteration_prose_is_the_bench_learn_outputs, "(2.04 / 1.69 s;", "(2.04 / 1.70 s;"),
    (test_learn_md_csr_table_is_the_two_bench_learn_runs, "| 0.699 | 0.74 |", "| 0.699 | 0.75 |"),
    (test_learn_md_roofline_block_and_target_paragraph_are_bench_learn_train_roofline, "about 0.47 s", "about 0.46 s"),
    (test_learn_md_pieces_and_properness_constants_are_the_code, "(2M entries a block)", "(3M entries a block)"),
]


@pytest.mark.parametrize("test, old, new", MUTATIONS, ids=lambda x: getattr(x, "__name__", None) or str(x)[:24])
def test_a_changed_number_fails_its_test(test, old, new, tmp_path, monkeypatch):
    text = LEARN.read_text()
    assert text.count(old) == 1, old  # the mutation hits the one phrase meant
    copy = tmp_path / "learn.md"
    copy.write_text(text.replace(old, new))
    test()  # passes on the real page ...
    monkeypatch.setattr(f"{__name__}.LEARN", copy)
    with pytest.raises(AssertionError):
        test()  # ... and fails on the changed copy
