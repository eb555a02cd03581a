"""benchmarks/baseline_ablation.py: its arguments and its variants (the run itself is the
committed benchmarks/results/baseline_ablation.md, checked by tests/test_docs_numbers.py)."""

import dataclasses
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import baseline_ablation  # noqa: E402

from geofmap.pipeline import WKSPipeline  # noqa: E402


def test_each_variant_changes_pipeline_fields_from_their_defaults():
    fields = {f.name: f.default for f in dataclasses.fields(WKSPipeline)}
    labels = [label for label, _ in baseline_ablation.VARIANTS]
    assert labels[0].startswith("none") and baseline_ablation.VARIANTS[0][1] == {} and len(set(labels)) == len(labels)
    for label, over in baseline_ablation.VARIANTS[1:]:
        assert over and set(over) <= set(fields), label
        assert all(fields[k] != v for k, v in over.items()), label
        WKSPipeline(k=30, k_final=100, **over)  # a valid pipeline


def test_a_stride_below_one_is_rejected_by_name(tmp_path):
    with pytest.raises(ValueError, match="`stride`"):
        baseline_ablation.main(["--stride", "0", "--data", str(tmp_path)])


def test_without_the_data_it_says_not_run_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "table.md"
    assert baseline_ablation.main(["--data", str(tmp_path), "--out", str(out)]) == 0
    assert "not run: no FAUST_r" in capsys.readouterr().out and not out.exists()
