"""The code of README.md, docs/conventions.md and docs/evaluation.md, and examples/match_demo_pair.py,
run as a reader would run it.

tests/test_docs_numbers.py checks the pages' numbers against files and code, tests/test_docs_verbatim.py
the quoted benchmark outputs; here: the README's Python snippet runs and gives the shapes its comments
state, the example prints what ``geofmap demo`` prints (the README says it does what the demo does),
every ``geofmap`` / ``geofmap-learn`` command line of the README parses with the real parsers, and the
API names, arguments and defaults the three pages name exist.
"""

import contextlib
import dataclasses
import inspect
import io
import re
import runpy
import shlex
from itertools import product
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CONVENTIONS = ROOT / "docs" / "conventions.md"
EVALUATION = ROOT / "docs" / "evaluation.md"
EXAMPLE = ROOT / "examples" / "match_demo_pair.py"


def flat(path):
    return " ".join(path.read_text().split())


def readme_python_block():
    """The one fenced ``python`` block of the README ("In a script")."""
    (block,) = re.findall(r"^```python\n(.*?)^```", README.read_text(), re.S | re.M)
    return block


def test_readme_script_runs_and_gives_the_documented_shapes(tmp_path, monkeypatch):
    """"In a script", on the demo pair saved as the snippet's source.off and target.off: it runs,
    prints a diagnostics report, and ``fmap_12`` is (k2, k1), ``p2p_21`` (n2,) indices into shape 1."""
    from geofmap import io as gio
    from geofmap.shapes import demo_pair

    mesh1, mesh2, _ = demo_pair(3)
    gio.save_mesh(mesh1, tmp_path / "source.off")
    gio.save_mesh(mesh2, tmp_path / "target.off")
    monkeypatch.chdir(tmp_path)
    code = readme_python_block()
    assert "fmap_12 = fmap.fit(" in code and "# (k2, k1)" in code and "# (n2,) indices into shape 1" in code
    out, ns = io.StringIO(), {}
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), ns)
    assert "fmap size (k2 x k1)" in out.getvalue() and "100 x 100" in out.getvalue()
    fit = ns["fmap"].fit(ns["descr1"], ns["descr2"], ns["b1"], ns["b2"], lap_weight=1e-3)
    assert fit.shape == (ns["b2"].k, ns["b1"].k) == (30, 30)
    assert ns["fmap_12"].shape == (100, 100)  # after ZoomOut to k_final=100
    p2p = ns["p2p_21"]
    assert p2p.shape == (mesh2.n_vertices,) and p2p.dtype.kind == "i" and 0 <= p2p.min() and p2p.max() < mesh1.n_vertices


def _demo_report(text):
    """The lines of a demo run from the first diagnostics heading to the end of the accuracy table."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.startswith("diagnostics of the fitted"))
    end = next(i for i, ln in enumerate(lines) if ln.startswith("timings:")) if "timings:" in text else len(lines)
    return lines[start:end]


def test_example_prints_what_geofmap_demo_prints(capsys):
    """README: "`examples/match_demo_pair.py` does what `geofmap demo` does, step by step": its
    diagnostics and accuracy table are the demo's, digit for digit."""
    from geofmap.cli import main

    assert "`examples/match_demo_pair.py` does what `geofmap demo` does, step by step." in flat(README)
    assert main(["demo", "--quiet"]) == 0
    demo = _demo_report(capsys.readouterr().out)
    runpy.run_path(str(EXAMPLE), run_name="__main__")
    example = _demo_report(capsys.readouterr().out)
    assert any("+ ZoomOut to 100" in ln for ln in demo) and len(demo) > 25
    assert example == demo


def _expand(command):
    """Every argv a README command line stands for: ``[...]`` groups included, each ``a|b|c`` alternative."""
    words = shlex.split(command.replace("[", " ").replace("]", " "))
    options = [w.split("|") if "|" in w else [w] for w in words]
    return [list(c) for c in product(*options)]


def readme_commands():
    """The ``geofmap`` and ``geofmap-learn`` command lines of the README (inline code and the bash block)."""
    text = README.read_text()
    spans = re.findall(r"`((?:geofmap|geofmap-learn) [^`]+)`", text)
    for block in re.findall(r"^```bash\n(.*?)^```", text, re.S | re.M):
        for line in block.splitlines():
            for part in line.split("#")[0].split("&&"):
                if part.strip().startswith(("geofmap ", "geofmap-learn ")):
                    spans.append(part.strip())
    return spans


def test_readme_command_lines_parse():
    """Each command line of the README, with each optional group and alternative, is accepted by the
    parser of its CLI (an unknown option or a refused choice exits)."""
    from geofmap.cli import build_parser as geofmap_parser
    from geofmap_learn.cli import build_parser as learn_parser

    commands = readme_commands()
    names = {c.split()[1] for c in commands if c.startswith("geofmap ")}
    assert {"demo", "match", "diagnose", "evaluate"} <= names
    assert any(c.startswith("geofmap-learn train") for c in commands) and "geofmap-learn pretrained" in commands
    for command in commands:
        for argv in _expand(command):
            parser = geofmap_parser() if argv[0] == "geofmap" else learn_parser()
            try:
                args = parser.parse_args(argv[1:])
            except SystemExit as err:
                pytest.fail(f"README: `{command}` as {argv}: the parser refuses it ({err})")
            if argv[:2] == ["geofmap-learn", "train"]:  # the config checks the values the parser takes as text
                from geofmap_learn.config import TrainConfig

                given = {k: v for k, v in vars(args).items() if k in {f.name for f in dataclasses.fields(TrainConfig)}}
                assert TrainConfig().replace(**given).properness == "feature"


def _default(func, name):
    return inspect.signature(func).parameters[name].default


def test_api_names_arguments_and_defaults_of_the_pages_exist():
    """The functions, arguments and defaults the three pages name, against the code."""
    from geofmap import conversion, evaluation, laplacian, spectral
    from geofmap_learn import evaluate, pretrained

    readme, conv, ev = flat(README), flat(CONVENTIONS), flat(EVALUATION)
    # README
    assert "`geofmap_learn.pretrained.available()`" in readme and "`pretrained.load(NAME)`" in readme
    names = pretrained.available()
    assert {pretrained.metadata(n)["dataset"] for n in names} == {"FAUST_r", "SMAL_r"}
    assert callable(pretrained.load)
    # docs/conventions.md: map directions
    assert "`fmap_to_p2p(..., method=\"adjoint\")` (default;" in conv and "`method=\"pullback\"`" in conv
    assert _default(conversion.fmap_to_p2p, "method") == "adjoint"
    assert conversion._P2P_METHODS == ("adjoint", "pullback")
    for func, args in ((conversion.p2p_to_fmap, ["p2p_21", "basis1", "basis2"]),
                       (conversion.fmap_to_p2p, ["fmap_12", "basis1", "basis2"]),
                       (conversion.p2p_12_to_fmap_12, ["p2p_12", "basis1", "basis2"]),
                       (conversion.features_to_p2p, ["features1", "features2"])):
        assert list(inspect.signature(func).parameters)[:len(args)] == args, func.__name__
    # mass matrices and Laplacians
    assert "`kind=\"lumped\"` (default)" in conv and "`kind=\"full\"`" in conv
    assert _default(laplacian.mass_matrix, "kind") == "lumped" and laplacian.MASS_KINDS == ("lumped", "full")
    assert "`laplacian=\"robust\"`" in conv and "robust" in laplacian.LAPLACIANS
    # eigenpairs: solvers and the thresholds of 'auto'
    assert "`'auto'` (default)" in conv and "`k >= 64`" in conv and "the dense solver up to 400 vertices" in conv
    assert _default(spectral.laplacian_basis, "solver") == "auto" and spectral._SLICING_MIN_K == 64
    assert spectral._DENSE_MAX_N == 400 and set(spectral._SOLVERS) == {"auto", "slicing", "arpack", "dense"}
    # docs/evaluation.md
    assert _default(evaluation.geodesic_errors, "method") == "dijkstra" and evaluation._METHODS == ("dijkstra", "exact",
                                                                                                    "heat")
    assert "`symmetric_geodesic_errors(..., errors=plain)`" in ev and "errors" in inspect.signature(
        evaluation.symmetric_geodesic_errors).parameters
    assert "`symmetric=True` (or `--symmetric`)" in ev and _default(evaluation.evaluate_pairs, "symmetric") is False
    assert "`geofmap_learn.evaluate.evaluate_model` uses both" in ev and callable(evaluate.evaluate_model)
    # "at or below each threshold": a point exactly at a threshold counts
    t, frac = evaluation.error_curve(np.array([0.0, 0.1, 0.2]), np.array([0.0, 0.1, 0.2]))
    assert "error is at or below each threshold" in ev and frac.tolist() == [1 / 3, 2 / 3, 1.0]
    assert evaluation.auc(np.zeros(4)) == 1.0  # "(1 is perfect)"


def test_scipy_eigsh_order_is_what_conventions_md_says():
    """"scipy's `eigsh` returns `(evals, evecs)` ... ascending for its default `which='LM'` with
    eigenvectors, shift-invert included", and geofmap's pairs ascend."""
    import scipy.sparse.linalg as sla

    from geofmap.laplacian import cotan_laplacian, mass_matrix
    from geofmap.shapes import bumpy_shape
    from geofmap.spectral import eigenpairs

    assert "ascending for its default `which='LM'` with eigenvectors, shift-invert included" in flat(CONVENTIONS)
    m = bumpy_shape(2)
    L, M = cotan_laplacian(m.vertices, m.faces), mass_matrix(m.vertices, m.faces)
    for sigma in (-1e-3, 5.0):
        w, _ = sla.eigsh(L, 8, M, sigma=sigma)
        assert np.all(np.diff(w) >= 0), (sigma, w)
    evals, _ = eigenpairs(L, M, 8, solver="arpack")
    assert np.all(np.diff(evals) >= 0)
