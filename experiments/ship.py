"""Ship a trained row as a pretrained model of geofmap_learn (weights + metadata).

    python experiments/ship.py ROW NAME      # e.g. faust_unsup_dfn_feature faust_unsup_diffusionnet_feature
    python experiments/ship.py --rerecord NAME

Reads ``experiments/runs/ROW/checkpoint.pt`` (``best.pt`` for a row selected on validation,
whose results say so) and ``experiments/results/ROW.json`` (the evaluation of that very
checkpoint: the steps must agree) and writes
``geofmap_learn/pretrained_models/NAME.pt`` and ``NAME.json``.

``--rerecord NAME`` evaluates a shipped model again on the pairs of its record (after a
change of how the library evaluates, e.g. per-shape BatchNorm statistics) and rewrites the
errors and diagnostics of ``NAME.json`` (weights untouched); the results file of its row,
``experiments/results/ROW.json``, is rewritten too when it holds the evaluation of the same
step, so that the results tables follow.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import (  # noqa: E402
    BATCHNORM_EXTRACTORS,
    DATA,
    RESULTS,
    ROWS,
    RUNS,
    model_mismatch,
    pairs_total,
    seconds_or_nan,
    store_for,
    trained_seconds,
    write_json,
)


def rerecord(name):
    from geofmap_learn import pretrained
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import open_dataset

    net = pretrained.load(name)
    meta = dict(net.metadata)
    cfg = net.config.replace(root=str(DATA / meta["dataset"]))
    ds = open_dataset(cfg)
    pairs = [tuple(p[:2]) for p in meta["pairs"]]
    store = store_for(ds, pairs, cfg, progress=True, cache_dir=RUNS / "cache")
    res = evaluate_model(net.model, store, pairs, progress=True)
    mean = res.mean()
    print(name, res.table(), sep="\n")
    print(f"recorded before: FM {meta['fm_error']:.3f} / NN {meta['nn_error']:.3f}")
    meta.update({"fm_error": mean["fm_error"], "nn_error": mean["nn_error"],
                 "diagnostics": {k: mean[k] for k in ("properness", "basis_alignment", "completeness1")},
                 "pairs": [[r["shape1"], r["shape2"], r["fm_error"], r["nn_error"]] for r in res.rows],
                 "evaluated_with": f"python experiments/ship.py --rerecord {name}"})
    path = pretrained.MODEL_DIR / f"{name}.json"
    write_json(path, meta)
    print(f"wrote {path}")
    row_file = RESULTS / f"{meta['row']}.json"
    if row_file.is_file():
        old = json.loads(row_file.read_text())
        # only a result of this very model (step and training time, as ship checks) on the same pairs
        why = model_mismatch(meta["iterations"], seconds_or_nan(meta.get("train_seconds")), old["meta"])
        if why:
            print(f"{row_file} left as it is: the shipped model is another ({why})")
        elif len(old["pairs"]) == len(pairs):
            new = res.to_dict()
            new["meta"] = {**old["meta"], "re_evaluated_with": f"python experiments/ship.py --rerecord {name}"}
            if meta["extractor"] in BATCHNORM_EXTRACTORS:
                new["meta"]["batchnorm"] = "per-shape statistics"
            write_json(row_file, new)
            print(f"wrote {row_file}")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 2 and argv[0] == "--rerecord":
        return rerecord(argv[1])
    if len(argv) != 2:
        raise SystemExit(__doc__)
    row, name = argv
    from geofmap_learn import pretrained
    from geofmap_learn.training import load_checkpoint

    res = json.loads((RESULTS / f"{row}.json").read_text())
    meta = res["meta"]
    selection = meta.get("selection")  # a row evaluated at its best validation step
    ckpt = RUNS / row / (selection["checkpoint"] if selection else "checkpoint.pt")
    state = load_checkpoint(ckpt)
    why = model_mismatch(state["step"], trained_seconds(state), meta)
    if why:
        raise SystemExit(f"ship {row}: {why}: another model than the result's; "
                         f"rerun `python experiments/run.py eval {row}` first")
    cfg = meta["config"]
    training_data = f"{cfg['dataset']} split '{cfg['split']}'"
    if cfg.get("val_shapes"):
        training_data += f", its last {cfg['val_shapes']} shapes held out for validation"
    metadata = {
        "name": name, "row": row, "paper_row": ROWS[row][0], "dataset": cfg["dataset"],
        "training_data": training_data, "loss": cfg["loss"],
        "extractor": cfg["extractor"], "properness": cfg["properness"], "smooth": cfg["smooth"],
        "iterations": int(state["step"]), "train_seconds": meta["train_seconds"], "seed": cfg["seed"],
        "split": meta["split"], "protocol": meta["protocol"], "n_pairs": meta["n_pairs"],
        "n_pairs_total": pairs_total(meta),  # None: unknown (an old partial result)
        "fm_error": res["mean"]["fm_error"], "nn_error": res["mean"]["nn_error"],
        "diagnostics": {k: res["mean"][k] for k in ("properness", "basis_alignment", "completeness1")},
        "config": cfg, "evaluated_with": "python experiments/run.py eval " + row,
        # per pair, so that a partial re-evaluation (bench_pretrained.py --limit N) has a record to match
        "pairs": [[r["shape1"], r["shape2"], r["fm_error"], r["nn_error"]] for r in res["pairs"]],
    }
    if selection:
        metadata["selection"] = selection
    out = pretrained.export(ckpt, name, metadata)
    print(f"wrote {out} and {out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
