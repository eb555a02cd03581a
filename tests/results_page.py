"""Helpers shared by the tests of the prose of docs/results.md (``tests/test_results_md_*.py``):
the page itself, the committed result files and training logs, the git history of the parked
logs, and the ways the page prints numbers. No tests here.

The page is read through the module global :data:`PAGE` at call time (:func:`page_text`,
:func:`flat_page`, :func:`has`), so a test of the tests can point it at a modified copy and
check that a test then fails::

    import pytest
    import results_page
    import test_results_md_smal

    def test_a_changed_phrase_fails(tmp_path, monkeypatch):
        copy = tmp_path / "results.md"
        copy.write_text(results_page.flat_page().replace("hardly better than the row without", "CHANGED"))
        monkeypatch.setattr(results_page, "PAGE", copy)
        with pytest.raises(AssertionError):
            test_results_md_smal.test_results_md_smal_pw1_paragraph_is_the_rows_results()

Set ``results_page.PAGE`` itself (the helpers look it up here, not in the test modules). A
flattened copy, as above, serves the prose checks; the table checks (``... in page_text()``)
need a copy that keeps the page's lines.
"""

import csv
import functools
import json
import statistics

import pytest

pytest.importorskip("torch")

from git_history import git, git_show  # noqa: E402
from test_experiments_run import REPO, _mean, runpy_mod  # noqa: E402

#: The page the tests read (a test of the tests points it at a modified copy, see above).
PAGE = REPO / "docs" / "results.md"
#: The per-pair and mean columns of the two maps, plain and with a left-right swap forgiven.
KEYS, SYM = ("fm_error", "nn_error"), ("fm_error_sym", "nn_error_sym")


def page_text():
    """The page's text.

    Returns
    -------
    str
        The text of :data:`PAGE`, read now.
    """
    return PAGE.read_text()


def flat_page():
    """The page with every run of whitespace made one space.

    Returns
    -------
    str
        :func:`page_text` flattened, so that a phrase matches across the page's line breaks.
    """
    return " ".join(page_text().split())


def has(*phrases):
    """Assert that each phrase is in the flattened page.

    Parameters
    ----------
    *phrases : str
        Phrases as the page prints them (on one line).
    """
    flat = flat_page()
    for p in phrases:
        assert p in flat, p


@functools.cache
def _read_json(path):
    return json.loads(path.read_text())


def load(name):
    """A committed result file, read once a session.

    Parameters
    ----------
    name : str
        The file's name without ``.json`` under ``experiments/results``.

    Returns
    -------
    dict
        The parsed file, shared between callers: do not change it.
    """
    return _read_json(runpy_mod.RESULTS / f"{name}.json")


def pair(a, b, d=2):
    """``"a / b"``: two numbers with ``d`` decimals, as the page prints them."""
    return f"{a:.{d}f} / {b:.{d}f}"


def fn(m, keys=KEYS, d=2):
    """``"a / b"``: two values of a dict (a result's means, a probe's row or cell).

    Parameters
    ----------
    m : dict
        The values by key.
    keys : tuple of str
        The two keys: FM and NN by default, :data:`SYM` for the swap-forgiven means.
    d : int
        Decimals.

    Returns
    -------
    str
    """
    return pair(m[keys[0]], m[keys[1]], d)


def means(pairs, keys=KEYS, d=2):
    """``"a / b"``: the means of two per-pair columns over ``pairs`` (a result's per-pair records
    or a group of them); ``keys`` and ``d`` as for :func:`fn`."""
    return pair(_mean(pairs, keys[0]), _mean(pairs, keys[1]), d)


def medians(pairs, keys=KEYS, d=2):
    """``"a / b"``: the medians of two per-pair columns over ``pairs``, as :func:`means`."""
    return pair(*(statistics.median(p[k] for p in pairs) for k in keys), d)


def train_hours(res, base=None):
    """A row's training wall time in hours (``meta.train_seconds``).

    Parameters
    ----------
    res : dict
        The row's result (:func:`load`).
    base : dict, optional
        The result of the model a continued row started from: its hours are left out, leaving
        those of the new steps.

    Returns
    -------
    float
    """
    seconds = res["meta"]["train_seconds"] - (base["meta"]["train_seconds"] if base else 0)
    return seconds / 3600


def training_log(row):
    """The committed training log of ``row``, ``experiments/results/ROW.metrics.csv``.

    Returns
    -------
    list of dict
        One record a logged step, every column a float.
    """
    with open(runpy_mod.RESULTS / f"{row}.metrics.csv", newline="") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def parked_steps(row):
    """The steps at which the training log of ``row`` was committed (each park, then its end):
    the last logged step of each version of ``experiments/checkpoints/ROW.metrics.csv`` in the
    git history. Skips the test where the clone lacks that history (a shallow clone, say).

    Returns
    -------
    list of int
        The steps, ascending.
    """
    path = f"experiments/checkpoints/{row}.metrics.csv"
    if git("rev-parse", "--is-shallow-repository").strip() == "true":
        pytest.skip("a shallow clone has no parking history")
    commits = git("log", "--diff-filter=AM", "--format=%h", "--", path).split()
    steps = sorted(int(git_show(f"{c}:{path}").strip().splitlines()[-1].split(",")[0]) for c in commits)
    if not steps:
        pytest.skip(f"no git history of {path} in this clone")
    return steps


def last_park(row):
    """The step ``row`` was parked at before the last commit of its log (the page's "parked at S
    and resumed"): the last but one of :func:`parked_steps`, which must be below the last. Skips
    the test where the history holds only one."""
    steps = parked_steps(row)
    if len(steps) < 2:
        pytest.skip(f"no earlier version of experiments/checkpoints/{row}.metrics.csv in this clone")
    assert steps[-2] < steps[-1], (row, steps)
    return steps[-2]
