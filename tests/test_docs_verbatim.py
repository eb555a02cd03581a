"""The benchmark outputs quoted in the docs are the files the scripts wrote, verbatim.

A page quotes a benchmark as a fenced block whose first line is the script's header
(``# bench_NAME``, ``# baseline_NAME`` or ``# tune_NAME``, ``--out`` writes the same text to
``benchmarks/results/*.md``). Each such
block must equal one of those files, so that a number on a page is one a reader can find in
the committed output of the command printed in the block (and rerun).
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
BLOCK = re.compile(r"^```[a-z]*\n(# ((?:bench|baseline|tune)_\w+)\n.*?)^```", re.S | re.M)


def quoted_blocks(text: str):
    """``(line, script, block)`` of every fenced block that opens with a ``# bench_NAME`` or
    ``# baseline_NAME`` or ``# tune_NAME`` header."""
    return [(text[:m.start()].count("\n") + 1, m.group(2), m.group(1)) for m in BLOCK.finditer(text)]


def test_quoted_blocks_finds_headed_blocks_only():
    text = "intro\n```\n# bench_x\nrow 1\n```\n\n```python\nprint(1)\n```\n```text\n# bench_y\ncommand: y\n```\n"
    assert [(line, name) for line, name, _ in quoted_blocks(text)] == [(2, "bench_x"), (10, "bench_y")]
    assert quoted_blocks(text)[0][2] == "# bench_x\nrow 1\n"


def _outputs():
    return {f.name: f.read_text().strip() for f in RESULTS.glob("*.md")}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_quoted_benchmark_outputs_are_committed_files_verbatim(page):
    outputs = _outputs()
    for line, name, block in quoted_blocks(page.read_text()):
        block = block.strip()
        assert any(text == block for text in outputs.values()), (
            f"{page.name}:{line}: the quoted {name} output is none of benchmarks/results/*.md verbatim; "
            "rerun the command in the block with --out, or quote the file it wrote")
        command = next((ln for ln in block.splitlines() if ln.startswith("command: ")), None)
        assert command is not None and f"{name}.py" in command, (
            f"{page.name}:{line}: the quoted {name} output does not say the command that wrote it")


def test_the_docs_quote_benchmark_outputs():
    """The check above is not vacuous: the pages quote several benchmark outputs."""
    quoted = [name for page in PAGES for _, name, _ in quoted_blocks(page.read_text())]
    assert {"bench_pretrained", "bench_learn", "bench_evaluate", "baseline_ablation", "tune_wks", "bench_geodesic"} <= set(quoted)
