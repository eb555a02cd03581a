"""The prose numbers of docs/benchmarks.md, docs/evaluation.md, docs/conventions.md and README.md
against the committed files they come from.

One test a section of a page. Each flattens the page (``" ".join(text.split())``), computes a
phrase from a file with the page's formatting and asserts it is in the page. The files: the
benchmark outputs under ``benchmarks/results`` (``tune_slices.md``, ``bench_zoomout_1000_1thread.md``,
``bench_zoomout_bijective.md``, ``bench_evaluate.md``, ``baseline_ablation.md``), the per-pair CSV files of the axiomatic
baseline (``benchmarks/results/baseline/*.csv``, also as committed in 90b36b4) and, for constants
and defaults, the code. The fenced ``# bench_*`` blocks are checked verbatim by
``tests/test_docs_verbatim.py`` and not repeated here.

The ``bench_spectral``, ``bench_nn`` and two full ``bench_zoomout`` outputs of docs/benchmarks.md are
committed under ``benchmarks/results/`` (quoted verbatim); the last group of tests checks the summary
and the prose against the tables the page quotes. The ``bench_geodesic`` output the page quotes is
``benchmarks/results/bench_geodesic.md`` (checked verbatim), and the same group checks
docs/evaluation.md against it.

The pages are read through the module globals :data:`BENCHMARKS`, :data:`EVALUATION`,
:data:`CONVENTIONS` and :data:`README` at call time, so the tests of the tests at the end point
one of them at a modified copy and check that a test then fails.
"""

import csv
import io
import re
from pathlib import Path

import numpy as np
import pytest
from git_history import git_show

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "results"
BASELINE = BENCH / "baseline"
#: The pages the tests read (a test of the tests points one at a modified copy).
BENCHMARKS = ROOT / "docs" / "benchmarks.md"
EVALUATION = ROOT / "docs" / "evaluation.md"
CONVENTIONS = ROOT / "docs" / "conventions.md"
README = ROOT / "README.md"


def text(doc):
    """The text of the page named by the module global ``doc`` ("BENCHMARKS", ...), read now."""
    return globals()[doc].read_text()


def flat(doc):
    return " ".join(text(doc).split())


def has(doc, *phrases):
    """Assert that each phrase is in the flattened page."""
    page = flat(doc)
    for p in phrases:
        assert p in page, f"{doc}: {p}"


def md_tables(source):
    """Every markdown table of a text, in order: a list of rows, each a dict header -> stripped cell."""
    tables, header = [], None
    for line in source.splitlines() + [""]:
        if not line.startswith("|"):
            header = None
            continue
        if line.startswith("|-") or line.startswith("|---"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = cells
            tables.append([])
        else:
            tables[-1].append(dict(zip(header, cells)))
    return tables


def baseline_rows(name, source=None):
    """The per-pair rows of ``benchmarks/results/baseline/NAME.csv`` (or of the CSV text ``source``)."""
    source = (BASELINE / f"{name}.csv").read_text() if source is None else source
    return list(csv.DictReader(io.StringIO(source)))


def col(rows, key):
    return np.array([float(r[key]) for r in rows if r[key] != ""])


# --- docs/benchmarks.md, against committed files ------------------------------------------------


def test_benchmarks_md_eigenbases_slice_size_is_tune_slices():
    """"Eigenbases": the slice size raised from 56 to 100 eigenpairs, one slice at k = 128 and two at
    k = 200, the script and its output file; from benchmarks/results/tune_slices.md (the "(default)"
    of its first run, the slice counts of its second) and geofmap/_eigsolve.py (``_SLICE_TARGET``)."""
    from geofmap import _eigsolve

    src = (BENCH / "tune_slices.md").read_text()
    first, second = md_tables(src)
    (old,) = {r["slice target"].split()[0] for r in first if "(default)" in r["slice target"]}
    new = _eigsolve._SLICE_TARGET
    slices = {int(r["k"]): int(r["slices"]) for r in second if r["slice target"] == str(new)}
    words = {1: "one", 2: "two"}
    assert "command: `/work/main/.venv/bin/python benchmarks/tune_slices.py" in src
    has("BENCHMARKS", f"with the slice size of the slicing solver raised from {old} to {new} eigenpairs (one slice at "
        f"k = 128, {words[slices[200]]} at k = 200; `python benchmarks/tune_slices.py`, output in "
        "`benchmarks/results/tune_slices.md`)")
    assert words[slices[128]] == "one"


def test_benchmarks_md_zoomout_third_run_is_bench_zoomout_1000_1thread():
    """"ZoomOut against pyFM", the third run, and the summary's "in an earlier third run":
    the coarse-to-fine error against pyFM's full-resolution error and the time ratio, with the
    command, from benchmarks/results/bench_zoomout_1000_1thread.md."""
    src = (BENCH / "bench_zoomout_1000_1thread.md").read_text()
    (rows,) = md_tables(src)
    by = {(r["method"], r["samples"]): r for r in rows}
    ctf = by["geofmap zoomout(samples, k_full=80) + fmap_to_p2p pullback", "1000"]
    ref = by["pyFM zoomout_refine + FM_to_p2p (pullback)", "all"]
    err, ref_err, ratio = ctf["geo. err x100"], ref["geo. err x100"], ctf["time / pyFM full"]
    assert "--samples 1000 --out benchmarks/results/bench_zoomout_1000_1thread.md`" in src
    assert "OPENBLAS_NUM_THREADS=1, OMP_NUM_THREADS=1" in src
    has("BENCHMARKS",
        "`OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/bench_zoomout.py --samples 1000 "
        "--out benchmarks/results/bench_zoomout_1000_1thread.md`, committed",
        f"reads a mean error of {err} for the coarse-to-fine mode against {ref_err} for pyFM's full-resolution run, "
        f"at {ratio} of its time",
        f"in an earlier third run, {err} against {ref_err} at {ratio} of the time")


def test_benchmarks_md_bijective_prose_is_bench_zoomout_bijective():
    """"Bijective ZoomOut", the paragraph after the quoted output: pairs, errors of both directions
    without and with the coupling, round trip, time, weights, coverage; from
    benchmarks/results/bench_zoomout_bijective.md."""
    src = (BENCH / "bench_zoomout_bijective.md").read_text()
    (rows,) = md_tables(src)
    w0, coupled = rows[0], rows[1:]
    weights = [r["method"].split("w = ")[1] for r in coupled]
    e21, e12 = "err p2p_21 x100", "err p2p_12 x100"
    assert {r[e21] for r in coupled} == {coupled[1][e21]} and {r["coverage %"] for r in coupled} == {coupled[1]["coverage %"]}
    best = max(coupled, key=lambda r: float(r["round trip %"]))
    n = int(re.search(r"--pairs (\d+)", src).group(1))
    cut = sorted(round(100 * (1 - float(best[k]) / float(w0[k]))) for k in (e21, e12))
    has("BENCHMARKS", f"On these {n} pairs the coupling lowers the mean error of both directions by {cut[0]}-{cut[1]} %",
        f"({w0[e21]} / {w0[e12]} to {best[e21]} / {best[e12]})",
        f"(round trip {w0['round trip %']} % to {best['round trip %']} %)",
        f"the weight matters little between {weights[0]} and {weights[-1]}")
    times = [float(r["s / pair"]) / float(w0["s / pair"]) for r in coupled]
    assert all(1.75 <= t < 2.25 for t in times), times  # "at about twice the time"
    assert abs(float(best["coverage %"]) - float(w0["coverage %"])) < 0.15  # "Coverage does not change"


def test_benchmarks_md_evaluate_prose_is_bench_evaluate():
    """"`geofmap evaluate` on the whole FAUST_r test set": the pairs, wall seconds of -j 1 and -j 2
    and seconds a pair after the quoted output, from benchmarks/results/bench_evaluate.md."""
    (rows,) = md_tables((BENCH / "bench_evaluate.md").read_text())
    j1, j2 = rows
    assert j1["pairs"] == j2["pairs"] and j1["mean error x100"] == j2["mean error x100"]  # "the same numbers"
    assert 0.45 <= float(j2["wall s"]) / float(j1["wall s"]) <= 0.55  # "half the wall time"
    has("BENCHMARKS", f"With `-j 2` the {j1['pairs']} pairs take half the wall time ({float(j2['wall s']):.0f} s against "
        f"{float(j1['wall s']):.0f} s, {j2['s / pair']} s a pair) and give the same numbers")


def _summary_row(name, rows):
    """The row of ``baseline_table.py --report-only`` for one dataset, flattened (bases unknown)."""
    def m(key):
        return f"{col(rows, key).mean():.2f}"

    proto = {"FAUST_r": "test/unordered", "SMAL_r": "test/unordered", "TOSCA_r": "test/file"}[name]
    return (f"| {name} | {proto} | {len(rows)} of {len(rows)} | {m('geofmap_fmap_x100')} | {m('geofmap_zoomout_x100')} | "
            f"{m('geofmap_s')} (+ bases) | {m('pyfm_fmap_x100')} | {m('pyfm_zoomout_x100')} | {m('pyfm_s')} |")


def _details(name, rows):
    """``baseline_table._details``: medians, wins, pairs above 15, class means (geofmap / pyFM)."""
    g, p = col(rows, "geofmap_zoomout_x100"), col(rows, "pyfm_zoomout_x100")
    gf, pf = col(rows, "geofmap_fmap_x100"), col(rows, "pyfm_fmap_x100")
    classes = {}
    if name == "TOSCA_r":
        names = np.array([r["name1"].rstrip("0123456789") for r in rows])
        classes = {c: (int((names == c).sum()), g[names == c].mean(), p[names == c].mean()) for c in sorted(set(names))}
    return dict(n=len(rows), median_fmap=(np.median(gf), np.median(pf)), median=(np.median(g), np.median(p)),
                wins=(int((g < p).sum()), int((p < g).sum())), above=(int((g > 15).sum()), int((p > 15).sum())),
                mean=(g.mean(), p.mean()), classes=classes, fmap_gap=np.abs(gf - pf).max())


def _details_row(name, d):
    cls = "; ".join(f"{c} ({n}): {a:.2f} / {b:.2f}" for c, (n, a, b) in d["classes"].items())
    return (f"| {name} | {d['n']} | {d['median_fmap'][0]:.2f} / {d['median_fmap'][1]:.2f} | "
            f"{d['median'][0]:.2f} / {d['median'][1]:.2f} | {d['wins'][0]} / {d['wins'][1]} | "
            f"{d['above'][0]} / {d['above'][1]} | {cls} |".replace("|  |", "| |"))


DATASETS = ("FAUST_r", "SMAL_r", "TOSCA_r")


def test_benchmarks_md_baseline_tables_are_the_baseline_csvs():
    """"Axiomatic baseline against pyFM": the ``--report-only`` block (means, pairs, s/pair; per pair:
    medians, wins, pairs above 15, TOSCA_r class means), the rows the runs printed (their bases
    times excepted: no file holds them) and the s/pair of the prose, recomputed as
    benchmarks/baseline_table.py does from benchmarks/results/baseline/{FAUST_r,SMAL_r,TOSCA_r}.csv."""
    page = flat("BENCHMARKS")
    no_bases = re.sub(r"\(\+ [\d.]+ bases\)", "(+ bases)", page)
    for name in DATASETS:
        rows = baseline_rows(name)
        row = _summary_row(name, rows)
        assert no_bases.count(row) == 2, row  # the --report-only table and the runs' printed line
        assert row in page, row
        has("BENCHMARKS", _details_row(name, _details(name, rows)), f"{name} `{col(rows, 'geofmap_s').mean():.2f} (+ ")
    has("BENCHMARKS", "python benchmarks/baseline_table.py --report-only")


def test_benchmarks_md_baseline_bullets_and_literature_are_the_baseline_csvs():
    """The bullets under the baseline tables (fitted map within 1.9 of pyFM's, wins, pairs above 15,
    means, the human classes' range, medians) and "Against the literature" (means, the 13 pairs
    above 15 and their share of the mean, the other pairs' mean, the median), from
    benchmarks/results/baseline/*.csv and the pyFM ZoomOut settings of benchmarks/baseline_table.py."""
    f, s, t = (_details(n, baseline_rows(n)) for n in DATASETS)
    has("BENCHMARKS",
        f"**FAUST_r**: complete ({f['n']} of {f['n']} unordered test pairs). Our fitted map equals pyFM's to within "
        f"{f['fmap_gap']:.1f} per pair; after ZoomOut ours is lower on {f['wins'][0]} pairs, pyFM's on {f['wins'][1]}; "
        f"{f['above'][0]} pairs stay above 15 for us, {f['above'][1]} for pyFM",
        f"**SMAL_r**: complete ({s['n']} pairs). Both pipelines fail alike (means {s['mean'][0]:.1f} and "
        f"{s['mean'][1]:.1f} after ZoomOut, {s['above'][0]} and {s['above'][1]} pairs above 15)",
        f"**TOSCA_r**: complete ({t['n']} pairs of `test_pairs.txt`, within each class). geofmap is lower after ZoomOut "
        f"on {t['wins'][0]} pairs, pyFM on {t['wins'][1]}; the means ({t['mean'][0]:.2f} and {t['mean'][1]:.2f})",
        f"medians {t['median'][0]:.2f} and {t['median'][1]:.2f}.")
    human = [t["classes"][c][1] for c in ("david", "michael", "victoria")]
    has("BENCHMARKS", f"(david, michael, victoria: {min(human):.1f} to {max(human):.1f})")
    g = col(baseline_rows("FAUST_r"), "geofmap_zoomout_x100")
    assert "zoomout_refine(nit=14, step=5)" in (ROOT / "benchmarks" / "baseline_table.py").read_text()
    has("BENCHMARKS", "pyFM's ZoomOut takes steps of 5 (14 iterations)",
        f"Ours is {g.mean():.2f} (pyFM's pipeline {f['mean'][1]:.2f})",
        f"the {len(g)} unordered pairs of test shapes 080-099",
        f"the {(g > 15).sum()} pairs above 15 after ZoomOut contribute {g[g > 15].sum() / len(g):.2f} of the "
        f"{g.mean():.2f}; the other {(g <= 15).sum()} pairs average {g[g <= 15].mean():.2f} (median over all "
        f"{len(g)}: {np.median(g):.2f})")


def test_benchmarks_md_former_gap_is_the_first_runs_csv():
    """"The former gap": the pairs of the first (partial) run and both pipelines' means on them, from
    ``git show 90b36b4:benchmarks/results/baseline/FAUST_r.csv``, and the current pipeline's means on
    the same pairs, from benchmarks/results/baseline/FAUST_r.csv."""
    first = baseline_rows(None, git_show("90b36b4:benchmarks/results/baseline/FAUST_r.csv"))
    now = {(r["name1"], r["name2"]): r for r in baseline_rows("FAUST_r")}
    same = [now[r["name1"], r["name2"]] for r in first]

    def m(rows, key):
        return f"{col(rows, key).mean():.2f}"

    pyfm = ("pyfm_fmap_x100", "pyfm_zoomout_x100")
    assert [m(same, k) for k in pyfm] == [m(first, k) for k in pyfm]  # pyFM's pipeline did not change
    has("BENCHMARKS", f"on the {len(first)} FAUST_r pairs of the first run, geofmap {m(first, 'geofmap_fmap_x100')} (fmap) "
        f"and {m(first, 'geofmap_zoomout_x100')} (+ ZoomOut) against pyFM's {m(first, 'pyfm_fmap_x100')} and "
        f"{m(first, 'pyfm_zoomout_x100')}; now {m(same, 'geofmap_fmap_x100')} and {m(same, 'geofmap_zoomout_x100')} "
        f"on those same {len(first)} pairs")



def _ablation():
    """The lines of benchmarks/results/baseline_ablation.md by their first cell, and its footer."""
    out = (BENCH / "baseline_ablation.md").read_text()
    (table,) = md_tables(out)
    return {r["change from the current defaults"].split(" (")[0]: r for r in table}, out


def test_benchmarks_md_ablation_prose_is_baseline_ablation():
    """The paragraph under the baseline ablation: each setting's fitted and ZoomOut errors, the pairs
    above 15, the order of (1)-(4) by the fitted map's error, the area range and the run's minutes,
    from benchmarks/results/baseline_ablation.md (the defaults' line there equals the baseline CSV)."""
    t, out = _ablation()
    fm, zo, above = (lambda k: t[k]["fmap"]), (lambda k: t[k]["+ ZoomOut"]), (lambda k: t[k]["+ ZoomOut above 15"])
    none, adj, raw = "none", "adjoint instead of pullback conversion of the fitted map", "raw bases instead of unit-area ones"
    dcomm, wks30 = "no descriptor commutativity", "WKS from the 30 fmap eigenpairs instead of 128"
    free, former, pyfm = "first column of C free", "the former pipeline", "pyFM's README pipeline"
    order = [adj, dcomm, wks30, raw]
    assert [float(fm(k)) for k in order] == sorted((float(fm(k)) for k in order), reverse=True)
    assert all(float(fm(k)) > float(fm(none)) for k in order)
    assert max(int(above(k)) for k in t if k not in (wks30, former)) == int(above(none)) < int(above(wks30))
    pairs = re.search(r"over (\d+) FAUST_r test pairs \(every (\d+)th", out)
    seconds = int(re.search(r"; (\d+) s\n", out).group(1))
    lo, hi = re.search(r"areas of the 20 FAUST_r test shapes: ([\d.]+) to ([\d.]+)", out).groups()
    assert re.search(r"largest difference 0\.0000", out)
    has("BENCHMARKS",
        f"one changed at a time on {pairs.group(1)} of the 190 test pairs (every {pairs.group(2)}th; about "
        f"{round(seconds / 600) * 10} minutes on one core",
        f"(1) the adjoint conversion of the fitted map ({fm(adj)} against {fm(none)};",
        f"which ZoomOut then repairs ({zo(adj)}); (2) no descriptor commutativity ({fm(dcomm)}, and {zo(dcomm)} after "
        f"ZoomOut); (3) WKS computed from the 30 fmap eigenpairs instead of 128 ({fm(wks30)}), the one change whose "
        f"flips ZoomOut keeps ({zo(wks30)} after it, {above(wks30)} pairs above 15 against {above(none)}); (4) raw "
        f"instead of unit-area bases ({fm(raw)})",
        f"(the FAUST_r test shapes' areas range from {lo} to {hi}); after ZoomOut the raw bases read {zo(raw)}, no "
        "worse than the unit-area ones",
        f"(the former pipeline's line) give {fm(former)} and {zo(former)}, with {above(former)} pairs above 15",
        f"helps the fitted map a little ({fm(none)} against {fm(free)}), not the map after ZoomOut ({zo(none)} against "
        f"{zo(free)})",
        f"pyFM's pipeline reads {fm(pyfm)} / {zo(pyfm)} on the same pairs, with {['no', 'one', 'two'][int(above(pyfm))]} "
        f"pair above 15 where ours has {['no', 'one', 'two'][int(above(none))]}.")
    assert float(zo(raw)) <= float(zo(none)) and float(fm(free)) > float(fm(none)) and float(zo(free)) < float(zo(none))
    from geofmap.pipeline import WKSPipeline

    doc = " ".join(WKSPipeline.__doc__.split())  # the parameters' notes quote the same lines
    assert (f"WKS from 30 eigenpairs raised the fitted map's error by {round(100 * (float(fm(wks30)) / float(fm(none)) - 1))} % "
            "and doubled the error after ZoomOut") in doc and round(float(zo(wks30)) / float(zo(none))) == 2
    assert "the adjoint conversion of it was three times less accurate on FAUST_r" in doc
    assert round(float(fm(adj)) / float(fm(none))) == 3
    small = [next(x for x in t if x.startswith(k)) for k in ("resolvent Laplacian mask", "WKS from 100 instead")]
    assert all(above(k) == above(none) for k in small)
    d_fm, d_zo = (max(abs(float(f(k)) - float(f(none))) for k in small) for f in (fm, zo))
    has("BENCHMARKS", f"move the fitted map's mean by at most {d_fm:.2f} and the ZoomOut one by at most {d_zo:.2f}, with "
        "as many pairs above 15.")


# --- docs/evaluation.md, README.md, docs/conventions.md: files and code -----------------------


def test_evaluation_md_pair_counts_and_defaults_are_the_csvs_and_code():
    """"Pair protocols": the unordered / file pair counts of FAUST_r, SMAL_r and TOSCA_r are the pairs
    of benchmarks/results/baseline/*.csv (ordered: twice unordered), and with the FAUST_r file pairs,
    SMAL_r's split and SCAPE's pairs the expectations of tests/test_datasets.py; "Errors": the first Dijkstra
    bound and the error curve's thresholds (geofmap/evaluation.py), the icosphere bound
    (tests/test_evaluation.py, ``icosphere(4)``)."""
    from geofmap import evaluation
    from geofmap.shapes import icosphere

    f, s, t = (len(baseline_rows(n)) for n in DATASETS)
    has("EVALUATION", f"| FAUST_r | test = 080-099 | {f} | {2 * f} |",
        f"| SMAL_r | test = `shapes_test` (17) | {s} | {2 * s} | - |", f"| {t} (`test_pairs.txt`) |")
    # the dataset facts tests/test_datasets.py asserts where the data is present
    facts = {m[0]: m[1:] for m in re.findall(r'\("(\w+)", \d+, \{([^}]*)\}, (\d+|None), (\d+|None)',
                                              (ROOT / "tests" / "test_datasets.py").read_text())}
    split = dict(re.findall(r'"(\w+)": (\d+)', facts["SMAL_r"][0]))
    assert (facts["FAUST_r"][1], facts["SMAL_r"][1], facts["TOSCA_r"][2]) == (str(f), str(s), str(t))
    has("EVALUATION", f"| {f} | {2 * f} | {facts['FAUST_r'][2]} (`test_pairs.txt`, BCICP's pairs",
        f"| SMAL_r | test = `shapes_test` ({split['test']}) |", f"SMAL_r here is the {split['train']}/{split['test']} split",
        f"| SCAPE (original) | test = 052-071 | {facts['SCAPE'][1]} | {2 * int(facts['SCAPE'][1])} | - |")
    th = evaluation.DEFAULT_THRESHOLDS
    has("EVALUATION", f"a search bounded at {evaluation._FIRST_RADIUS} sqrt(area)",
        f"(default {th[0]:.0f} to {th[-1]} in units of `sqrt(area)`, {len(th)} points)")
    src = (ROOT / "tests" / "test_evaluation.py").read_text()
    assert "icosphere(4)" in src and "got <= 1.2 * arc" in src
    has("EVALUATION", f"On the {len(icosphere(4).vertices):,}-vertex icosphere the edge paths are at most 20% longer")


def test_readme_and_conventions_numbers_are_the_code():
    """README.md: the Python floor (pyproject.toml) and the CPU torch pin (.ci/run); docs/conventions.md:
    the libigl tolerance (tests/test_laplacian.py) and the example error message (geofmap/_validation.py,
    an icosphere(3) with a face index of 650)."""
    py = re.search(r'requires-python = ">=([\d.]+)"', (ROOT / "pyproject.toml").read_text()).group(1)
    torch = re.search(r"torch==([\d.]+)", (ROOT / ".ci" / "run").read_text()).group(1)
    has("README", f"On a fresh machine with Python >= {py}", f"`.ci/run` runs command 2 in a fresh virtual environment, "
        f"after installing the CPU torch wheel (`pip install torch=={torch}`)")
    assert "abs(L + igl.cotmatrix(m.vertices, m.faces)).max() < 1e-10" in (ROOT / "tests" / "test_laplacian.py").read_text()
    has("CONVENTIONS", "(`cotan_laplacian(V, F) == -igl.cotmatrix(V, F)` to 1e-10 on FAUST_r and TOSCA_r, tested)")
    from geofmap.laplacian import cotan_laplacian
    from geofmap.shapes import icosphere

    m = icosphere(3)
    faces = np.array(m.faces)
    faces[0, 0] = 650
    with pytest.raises(ValueError) as err:
        cotan_laplacian(m.vertices, faces)
    has("CONVENTIONS", f"``ValueError: {err.value}``")


def test_conventions_md_sliver_lion_entries_are_the_mesh():
    """"up to 3.4e8 on the SMAL_r lion ..., whose median entry is 2.9e4": the diagonal of
    ``M^-1/2 L M^-1/2`` (``L_ii / M_ii``, lumped mass) of that mesh; 1e8 and more is its largest."""
    from geofmap.io import load_mesh
    from geofmap.laplacian import cotan_laplacian, mass_matrix
    from tests.conftest import data_path

    name = "450-122410176-lions-natural-habitat"
    m = load_mesh(data_path("SMAL_r", "shapes_train", f"{name}.off"))
    d = cotan_laplacian(m.vertices, m.faces).diagonal() / mass_matrix(m.vertices, m.faces).diagonal()
    assert d.max() >= 1e8
    has("CONVENTIONS", f"of 1e8 and more (up to {d.max():.1e} on the SMAL_r lion `{name}`, whose median entry is "
        f"{np.median(d):.1e})".replace("e+0", "e"))


# --- docs/benchmarks.md and docs/evaluation.md against the outputs the page quotes (no file) ----


def _page_tables():
    """The page's own tables by their first header cell and a cell that tells them apart."""
    tabs = [t for t in md_tables(text("BENCHMARKS")) if t]
    eig = next(t for t in tabs if "eval err" in t[0] and "threads" in t[0])
    zoom = [t for t in tabs if "time / pyFM full" in t[0] and len(t) == 10]
    assert len(zoom) == 2  # default threads, single-threaded
    geo = next(t for t in tabs if "peak traced MiB" in t[0] and "seconds" in t[0])
    pairs = next(t for t in tabs if "ratio to its reference row" in t[0])
    return eig, zoom, geo, pairs


def _span(lo, hi):
    """``lo-hi``, or ``lo`` alone where the two print the same."""
    return lo if lo == hi else f"{lo}-{hi}"


def test_benchmarks_md_summary_is_the_tables_it_quotes():
    """"Summary against the targets": the eigenbasis and ZoomOut rows against the ``bench_spectral``
    and the two ``bench_zoomout`` outputs quoted on the page (benchmarks/results/bench_spectral.md,
    bench_zoomout.md, bench_zoomout_1thread.md, verbatim: tests/test_docs_verbatim.py)."""
    eig, zoom, _, _ = _page_tables()

    def ratios(k, threads):
        return sorted(float(r["time / baseline"]) for r in eig
                      if r["k"] == str(k) and r["threads"] in threads and r["method"] == "geofmap eigenpairs (default solver)")

    def rng(v, x=False):
        lo, hi = (f"{a:.1f}" for a in (1 / v[-1], 1 / v[0])) if x else (f"{a:.2f}" for a in (v[0], v[-1]))
        return lo if lo == hi else f"{lo}-{hi}"

    one, two = ratios(128, ("1",)), ratios(128, ("default",))
    has("BENCHMARKS", f"| {rng(one)} single-threaded ({rng(one, True)}x); {rng(two)} with default threads ({rng(two, True)}x) |")
    _, _, geo, _ = _page_tables()
    d, p = (next(r for r in geo if m in r["method"]) for m in ("(dijkstra)", "pyFM"))
    has("BENCHMARKS", f"| {d['seconds']} s and {d['peak traced MiB']} MiB vs {p['seconds']} s and {p['peak traced MiB']} "
        f"MiB ({float(d['seconds']) / float(p['seconds']):.2f} of the time;")
    one, two = ratios(200, ("1",)), ratios(200, ("default",))
    has("BENCHMARKS", f"| {rng(one)} single-threaded ({rng(one, True)}x); {rng(two)} default threads ({rng(two, True)}x) |",
        f"| {rng(ratios(30, ('1', 'default')))} (both settings) |")
    worst = max(float(r["eval err"]) for r in eig if r["method"].startswith("geofmap"))
    has("BENCHMARKS", f"| max {worst:.1e} |")

    def cell(method, samples, key):
        return [r[key] for t in zoom for r in t if r["method"] == method and r["samples"] == samples]

    ctf = sorted(float(x) for x in cell("geofmap zoomout(samples, k_full=80) + fmap_to_p2p pullback", "1000", "time / pyFM full"))
    errs = set(cell("geofmap zoomout(samples, k_full=80) + fmap_to_p2p pullback", "1000", "geo. err x100"))
    ref = set(cell("pyFM zoomout_refine + FM_to_p2p (pullback)", "all", "geo. err x100"))
    full = sorted(float(x) for x in cell("geofmap zoomout + fmap_to_p2p pullback", "all", "time / pyFM full"))
    sampled = sorted(float(x) for x in cell("geofmap zoomout(samples) + fmap_to_p2p pullback", "1000", "time / pyFM full"))
    (e,), (r,) = errs, ref
    (sampled_err,) = set(cell("geofmap zoomout(samples) + fmap_to_p2p pullback", "1000", "geo. err x100"))
    # "max |C - C_pyFM| (same config)": md_tables splits that header at its pipes, "max" is its first part
    assert set(cell("geofmap zoomout + fmap_to_p2p pullback", "all", "max")) == {"0.0e+00"}
    has("BENCHMARKS", f"{rng(ctf)} ({rng(ctf, True)}x, both thread settings) at the same or a lower error, {e} against {r}",
        f"full resolution: {rng(full)} ({rng(full, True)}x)", "identical maps (max diff 0)",
        f"sampled all the way: {rng(sampled)} ({_span(f'{1 / sampled[-1]:.0f}', f'{1 / sampled[0]:.0f}')}x)",
        f"the exact full-resolution mode is {rng(full, True)}x |",
        f"error {sampled_err} |")


def test_solver_and_zoomout_docstrings_are_the_committed_benchmarks():
    """spectral.eigenpairs' and conversion.zoomout's docstrings quote the slicing solver's speed-up
    and the coarse-to-fine ZoomOut's time ratio and error: from benchmarks/results/bench_spectral.md,
    bench_zoomout.md and bench_zoomout_1thread.md (both thread settings together)."""
    from geofmap import conversion, spectral

    eig = md_tables((BENCH / "bench_spectral.md").read_text())[0]
    zoom = [r for f in ("bench_zoomout.md", "bench_zoomout_1thread.md") for r in md_tables((BENCH / f).read_text())[0]]

    def speedups(k):
        x = sorted(1 / float(r["time / baseline"]) for r in eig
                   if r["k"] == str(k) and r["method"] == "geofmap eigenpairs (default solver)")
        return f"{x[0]:.1f}-{x[-1]:.1f}x"

    doc = " ".join(spectral.eigenpairs.__doc__.split())
    assert f"{speedups(128)} (k = 128) and {speedups(200)} (k = 200) faster than scipy's shift-invert ``eigsh``" in doc
    ctf = [r for r in zoom if r["method"] == "geofmap zoomout(samples, k_full=80) + fmap_to_p2p pullback"
           and r["samples"] == "1000"]
    (ref,) = {r["geo. err x100"] for r in zoom if r["method"] == "pyFM zoomout_refine + FM_to_p2p (pullback)"}
    (err,) = {r["geo. err x100"] for r in ctf}
    ratios = sorted(r["time / pyFM full"] for r in ctf)
    doc = " ".join(conversion.zoomout.__doc__.split())
    assert f"took {ratios[0]}-{ratios[-1]} of pyFM's full-resolution time at a mean error of {err} against pyFM's {ref}" in doc


def test_benchmarks_md_geodesic_prose_and_evaluation_md_are_the_quoted_bench_geodesic():
    """"Geodesic evaluation of one pair": the paragraph after the two-map table, and docs/evaluation.md's
    methods table and prose, against the ``bench_geodesic`` output quoted in docs/benchmarks.md
    (benchmarks/results/bench_geodesic.md, verbatim: tests/test_docs_verbatim.py)."""
    _, _, geo, pairs = _page_tables()
    d, h, p = (next(r for r in geo if m in r["method"]) for m in ("(dijkstra)", "(heat)", "pyFM"))
    ratio = [r["ratio to its reference row"] for r in pairs]
    has("BENCHMARKS", f"(two swapped maps: {ratio[5]}), less with one right map, whose swapped partner sends every source "
        f"to it anyway ({ratio[1]})", f"as most of a good model's points are ({ratio[3]})",
        f"so there it gains nothing ({ratio[7]};")
    assert float(ratio[5]) < float(ratio[1]) < 1 and float(ratio[7]) >= 0.95  # "pays most", "less", "gains nothing"
    has("EVALUATION", f"| {d['seconds']} s, {d['peak traced MiB']} MiB (pyFM's dense 5,000^2 matrix: {p['seconds']} s, "
        f"{p['peak traced MiB']} MiB) |", f"| {float(h['seconds']):.0f} s |",
        f"took {ratio[3]} of the time of a full search", f"two swapped maps gain nothing: {ratio[7]}",
        f"Stacking two maps took {ratio[1]} of the time of two calls when one of them is right, and {ratio[5]} when both")
    exact = re.search(r"Dijkstra vs exact \(libigl\) on (\d+) template points \(exact took ([\d.]+) s\): mean error x100 "
                      r"([\d.]+) vs ([\d.]+) \(([+\d.]+%)\); per point, Dijkstra / exact: median ([\d.]+), 90th percentile "
                      r"([\d.]+), max (\d+\.\d+)", flat("BENCHMARKS"))
    n, secs, dj, ex, pct, med, p90, mx = exact.groups()
    has("BENCHMARKS", f"overestimates the exact geodesic error by {pct[1:-1]} % on a ZoomOut map")
    has("EVALUATION", f"| {float(secs):.0f} s for {n} points |", f"the mean error over {n} template points is {dj} with "
        f"Dijkstra and {ex} with the exact geodesic ({pct}); per point the ratio has median {med}, 90th percentile {p90} "
        f"and maximum {mx}")


# --- tests of the tests: each fails on a page with one of its numbers changed --------------------

MUTATIONS = [
    (test_conventions_md_sliver_lion_entries_are_the_mesh, "CONVENTIONS", "up to 3.4e8 on", "up to 3.5e8 on"),
    (test_benchmarks_md_ablation_prose_is_baseline_ablation, "BENCHMARKS", "(12.13, and 5.46 after", "(12.13, and 5.45 after"),
    (test_benchmarks_md_eigenbases_slice_size_is_tune_slices, "BENCHMARKS", "raised from 56 to 100", "raised from 64 to 100"),
    (test_benchmarks_md_zoomout_third_run_is_bench_zoomout_1000_1thread, "BENCHMARKS",
     "1.540 against 1.542 at", "1.540 against 1.543 at"),
    (test_benchmarks_md_bijective_prose_is_bench_zoomout_bijective, "BENCHMARKS",
     "trip 58.9 % to 62.7 %", "trip 58.9 % to 62.5 %"),
    (test_benchmarks_md_evaluate_prose_is_bench_evaluate, "BENCHMARKS", "(140 s against 284 s", "(141 s against 284 s"),
    (test_benchmarks_md_baseline_tables_are_the_baseline_csvs, "BENCHMARKS", "| 173 / 111 ", "| 172 / 111 "),
    (test_benchmarks_md_baseline_tables_are_the_baseline_csvs, "BENCHMARKS",
     "| 6.87 (+ 0.99 bases) | 9.36      | 4.99 ", "| 6.87 (+ 0.99 bases) | 9.36      | 4.98 "),
    (test_benchmarks_md_baseline_bullets_and_literature_are_the_baseline_csvs, "BENCHMARKS",
     "contribute 1.41 of", "contribute 1.42 of"),
    (test_benchmarks_md_former_gap_is_the_first_runs_csv, "BENCHMARKS", "geofmap 25.92 (fmap)", "geofmap 25.93 (fmap)"),
    (test_evaluation_md_pair_counts_and_defaults_are_the_csvs_and_code, "EVALUATION", "| 136 | 272 |", "| 137 | 272 |"),
    (test_readme_and_conventions_numbers_are_the_code, "README", "Python >= 3.10", "Python >= 3.9"),
    (test_readme_and_conventions_numbers_are_the_code, "CONVENTIONS", "got indices in [0, 650]", "got indices in [0, 651]"),
    (test_benchmarks_md_summary_is_the_tables_it_quotes, "BENCHMARKS", "| max 6.6e-14 |", "| max 6.7e-14 |"),
    (test_benchmarks_md_summary_is_the_tables_it_quotes, "BENCHMARKS", "0.21-0.28 (3.6-4.8x", "0.21-0.28 (3.6-4.9x"),
    (test_benchmarks_md_geodesic_prose_and_evaluation_md_are_the_quoted_bench_geodesic, "EVALUATION",
     "90th percentile 1.116", "90th percentile 1.117"),
]


@pytest.mark.parametrize("test, doc, old, new", MUTATIONS, ids=lambda x: getattr(x, "__name__", None) or str(x)[:24])
def test_a_changed_number_fails_its_test(test, doc, old, new, tmp_path, monkeypatch):
    """Each test above passes on the real page and fails on a copy with one of its numbers changed."""
    original = text(doc)
    assert original.count(old) == 1, old
    test()
    copy = tmp_path / globals()[doc].name
    copy.write_text(original.replace(old, new))
    monkeypatch.setitem(globals(), doc, copy)  # this module's globals: what text() reads
    with pytest.raises(AssertionError):
        test()
