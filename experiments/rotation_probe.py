"""How much of an xyz model's FAUST_r test error is its sensitivity to yaw (a diagnostic).

FAUST_r's pose 8 (``tr_reg_008``, ``018``, ..., and the test shapes ``tr_reg_088`` and
``098``) faces about 90 degrees away from the other poses about the vertical axis (the
rotation that best aligns each shape's ground-truth template points with ``tr_reg_000``'s:
``--yaws`` prints it). Every unsupervised xyz model of ``docs/results.md`` fails on the
pairs with ``088`` or ``098``, although training rotates both shapes of every pair by a
uniformly random yaw. This script measures, for a row's checkpoint:

1. *control*: pairs of test shapes that face the same way, with shape 2 turned by a yaw
   of 0, 30, 60, 90 and 180 degrees about its centroid (the vertical axis);
2. *pose 8*: the pairs of ``088`` / ``098`` with those shapes, as they are and turned back by
   their measured yaw (an **oracle** alignment: it reads the ground truth, so it is a
   diagnostic of where the error comes from, never a score).

Each case also has the symmetry-aware errors (``.sym.vts``: a point matched to its mirror
image counts as right), which tell a left-right swap from a map that is simply wrong.

The operators (eigenbasis, mass) do not change under a rotation; only the network's xyz
input does. Usage::

    python experiments/rotation_probe.py faust_unsup_dgcnn_ours [--threads 1]
    python experiments/rotation_probe.py --yaws        # the yaw of every FAUST_r shape
    python experiments/rotation_probe.py --extents     # which axis is up: FAUST_r vs TOSCA_r humans
    python experiments/rotation_probe.py --shape-extents FAUST_r tr_reg_080 tr_reg_087   # per shape
    python experiments/rotation_probe.py smal_unsup_dgcnn_ours --align cow2   # any dataset: oracle yaw
    python experiments/rotation_probe.py smal_unsup_dgcnn_ours --objective cow2   # what eq. 8 sees

Writes ``experiments/results/ROW_rotation.json`` (``--align``: ``ROW_aligned.json``,
``--objective``: ``ROW_objective.json``) and prints a table.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from geofmap.datasets import turn_about_vertical

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from run import (  # noqa: E402
    DATA,
    FAUST_POSE8_TEST,
    RESULTS,
    config_for,
    is_tosca_human,
    load_row,
    store_for,
    write_json,
)

#: Test shapes that face as most FAUST_r shapes do, and the pose-8 test shapes.
CONTROL = ("tr_reg_080", "tr_reg_081", "tr_reg_082", "tr_reg_083", "tr_reg_084", "tr_reg_085")
POSE8 = FAUST_POSE8_TEST
ANGLES = (0, 30, 60, 90, 180)
#: Columns: plain and symmetry-aware (left-right flips forgiven, point by point) mean errors.
KEYS = ("fm_error", "nn_error", "fm_error_sym", "nn_error_sym")


def yaw_of(points, ref) -> float:
    """Degrees of the rotation about the y axis (vertical) in the rotation that best maps
    ``points`` onto ``ref`` (Kabsch on centred point sets of the same template order): the
    estimate behind this probe's recorded files. It reads the yaw off a full 3D fit, so for
    shapes that differ by more than a turn (two species) it is rough: on SMAL_r's test shapes it
    differs by up to 14 degrees (64 on the training shape ``lion3``) from
    :func:`geofmap.datasets.yaw_onto`, the least-squares fit over turns about y alone, which
    ``TrainConfig.align_to`` uses."""
    p, r = points - points.mean(0), ref - ref.mean(0)
    u, _, vt = np.linalg.svd(p.T @ r)
    d = np.sign(np.linalg.det(u @ vt))
    rot = (u @ np.diag([1.0, 1.0, d]) @ vt).T  # rot @ p_i ~ r_i
    return math.degrees(math.atan2(rot[0, 2], rot[0, 0]))


class _Turned:
    """A ShapeStore whose xyz input of some shapes is turned about the vertical axis."""

    def __init__(self, store, turns: dict):
        self._store, self._turns = store, turns

    def __getattr__(self, item):
        return getattr(self._store, item)

    def network_input(self, name, vertices=None):
        import torch

        if vertices is None and self._turns.get(name):
            v = self._store.ops[name].vertices
            turned = turn_about_vertical(v.double().numpy(), self._turns[name])
            return torch.as_tensor(turned, dtype=v.dtype)
        return self._store.network_input(name, vertices)


def probe(name: str, progress: bool = False) -> dict:
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import open_dataset

    state, model, saved = load_row(name)
    if saved.input != "xyz":
        raise SystemExit(f"{name} reads {saved.input!r}, not xyz: a rotation does not change its input")
    ds = open_dataset(saved)
    ref = ds.template_points("tr_reg_000")
    yaws = {n: yaw_of(ds.template_points(n), ref) for n in CONTROL + POSE8}
    control_pairs = [(a, b) for i, a in enumerate(CONTROL) for b in CONTROL[i + 1:]]
    pose8_pairs = [(a, b) for a in CONTROL for b in POSE8]
    store = store_for(ds, control_pairs + pose8_pairs, saved)
    rows = []
    print(f"{'case':48s} {'pairs':>3s} " + " ".join(f"{k[:7]:>7s}" for k in KEYS))

    def run(label, pairs, turns):
        mean = evaluate_model(model, _Turned(store, turns), pairs, progress=progress, symmetric=True).mean()
        rows.append({"case": label, "n_pairs": len(pairs), **{k: mean[k] for k in KEYS}})
        print(f"{label:48s} {len(pairs):3d} " + " ".join(f"{mean[k]:7.2f}" for k in KEYS), flush=True)

    for angle in ANGLES:
        run(f"control, shape 2 turned by {angle} deg", control_pairs, {b: angle for _, b in control_pairs})
    run("pose 8, as given", pose8_pairs, {})
    # turn 088 / 098 by their yaw: rot(yaw) maps them onto tr_reg_000's orientation
    run("pose 8, turned back by its measured yaw (oracle)", pose8_pairs, {n: yaws[n] for n in POSE8})
    return {"row": name, "step": int(state["step"]), "yaws_deg": yaws, "angles_deg": list(ANGLES),
            "control_shapes": list(CONTROL), "pose8_shapes": list(POSE8), "rows": rows,
            "command": f"python experiments/rotation_probe.py {name}"}


def angle_gap(a: float, b: float) -> float:
    """Degrees between two headings (degrees) on the circle, in [0, 180]."""
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def facing_apart(yaws: dict, a: str, b: str) -> bool:
    """Whether two shapes' measured yaws (degrees) differ by more than 90 degrees, on the circle."""
    return angle_gap(yaws[a], yaws[b]) > 90.0


def snapshot_path(name: str, snapshot: int) -> Path | None:
    """The run's checkpoint of step ``snapshot`` (``snapshot_every``), or ``None`` for 0 (its last)."""
    if not snapshot:
        return None
    path = Path(config_for(name).out_dir) / "snapshots" / f"step_{snapshot:06d}.pt"
    if not path.is_file():
        raise SystemExit(f"--snapshot: {name} has no snapshot of step {snapshot} ({path} is absent)")
    return path


def _tag(snapshot: int) -> str:
    return f"_step{snapshot}" if snapshot else ""


class _Oracle(NamedTuple):
    state: dict
    model: object
    saved: object
    ds: object
    pairs: list
    shapes: list
    yaws: dict
    store: object
    ref_shape: str


def _oracle_setup(name: str, ref_shape: str | None, snapshot: int = 0) -> _Oracle:
    """A row's model (its last checkpoint, or the snapshot of step ``snapshot``), its test
    pairs and every test shape's measured yaw onto ``ref_shape``."""
    from geofmap_learn.training import open_dataset

    state, model, saved = load_row(name, snapshot_path(name, snapshot))
    if saved.input != "xyz":
        raise SystemExit(f"{name} reads {saved.input!r}, not xyz: a rotation does not change its input")
    ds = open_dataset(saved)
    pairs = ds.pairs("test", "unordered")
    shapes = sorted({s for pair in pairs for s in pair})
    ref_shape = ref_shape or shapes[0]
    if ref_shape not in shapes:
        raise SystemExit(f"{ref_shape!r} is not a test shape of {saved.dataset} ({', '.join(shapes)})")
    ref = ds.template_points(ref_shape)
    yaws = {n: yaw_of(ds.template_points(n), ref) for n in shapes}
    for n in shapes:
        print(f"  yaw of {n} onto {ref_shape}: {yaws[n]:7.1f}")
    return _Oracle(state, model, saved, ds, pairs, shapes, yaws, store_for(ds, pairs, saved), ref_shape)


def _command(name: str, flag: str, o: _Oracle, snapshot: int) -> str:
    return (f"python experiments/rotation_probe.py {name} {flag} {o.ref_shape}"
            + (f" --snapshot {snapshot}" if snapshot else ""))


_SUBSETS = (("all", lambda f: True), ("facing apart", bool), ("facing alike", lambda f: not f))


def _subset_means(rows, apart, keys):
    """``[(subset, n_pairs, {key: mean})]`` over all pairs, those facing apart and those
    facing alike (``apart``: one flag per row); an empty subset is left out."""
    out = []
    for subset, keep in _SUBSETS:
        sel = [r for r, f in zip(rows, apart) if keep(f)]
        if sel:
            out.append((subset, len(sel), {k: float(np.mean([r[k] for r in sel])) for k in keys}))
    return out


def aligned(name: str, ref_shape: str | None = None, progress: bool = False, snapshot: int = 0) -> dict:
    """Every test pair of a row's own dataset, as given and with every test shape turned back
    by its measured yaw onto ``ref_shape`` (the first test shape by default): an **oracle**
    alignment (it reads the ground truth), which says how much of the error is the test
    shapes' orientation. The pairs are also split by whether their two shapes face more than
    90 degrees apart."""
    from geofmap_learn.evaluate import evaluate_model

    o = _oracle_setup(name, ref_shape, snapshot)
    model, ds, pairs, yaws, store = o.model, o.ds, o.pairs, o.yaws, o.store
    sym = ds.has_symmetry
    keys = KEYS if sym else KEYS[:2]
    apart = [facing_apart(yaws, a, b) for a, b in pairs]
    given = evaluate_model(model, store, pairs, progress=progress, symmetric=sym)
    turned = evaluate_model(model, _Turned(store, yaws), pairs, progress=progress, symmetric=sym)
    cases = {"as given": given, "turned back by measured yaw (oracle)": turned}
    rows = []
    print(f"{'case':40s} {'pairs':14s} {'n':>3s} " + " ".join(f"{k[:7]:>7s}" for k in keys))
    for label, ev in cases.items():
        for subset, n, mean in _subset_means(ev.rows, apart, keys):
            rows.append({"case": label, "pairs": subset, "n_pairs": n, **mean})
            print(f"{label:40s} {subset:14s} {n:3d} " + " ".join(f"{mean[k]:7.2f}" for k in keys), flush=True)
    return {"row": name, "step": int(o.state["step"]), "dataset": o.saved.dataset, "reference": o.ref_shape,
            "yaws_deg": yaws, "rows": rows,
            "pairs": [{"shape1": a, "shape2": b, "facing_apart": f,
                       **{f"{k}_given": r1[k] for k in keys}, **{f"{k}_turned": r2[k] for k in keys}}
                      for (a, b), f, r1, r2 in zip(pairs, apart, given.rows, turned.rows)],
            "command": _command(name, "--align", o, snapshot)}


#: The parts of :func:`objective`: eq. 8 and the Laplacian-commutativity term (both
#: directions, the eigenvalues scaled as in training), and ``||C - C_gt||^2`` (both directions).
OBJECTIVE_PARTS = ("eq8", "commute", "to_truth")
#: Where :func:`objective` reads them: the model's training maps as given and with the test
#: shapes turned back by their measured yaw (oracle); the fmaps of its hard NN maps (nearest
#: neighbours in feature space) read like the truth, by least squares over the template
#: points, as given and turned; and the ground-truth fmaps.
OBJECTIVE_CASES = ("given", "turned", "given_nn", "turned_nn", "truth")


def objective_parts(fmap_12, fmap_21, gt_12, gt_21, evals1, evals2) -> dict:
    """:data:`OBJECTIVE_PARTS` of one pair's maps ``(k, k)`` (floats)."""
    from geofmap_learn import functional as Fm
    from geofmap_learn.training import pair_commutativity

    return {"eq8": float(Fm.unsupervised_loss(fmap_12, fmap_21)),
            "commute": float(pair_commutativity(fmap_12, fmap_21, evals1, evals2)),
            "to_truth": float(Fm.supervised_loss(fmap_12, gt_12) + Fm.supervised_loss(fmap_21, gt_21))}


def objective(name: str, ref_shape: str | None = None, snapshot: int = 0) -> dict:
    """What the unsupervised objective says about a row's maps on every test pair: eq. 8 and
    the commutativity term on the maps eq. 8 reads in training (the proper fmaps of a model
    with properness, else the fmap layer's), with the test shapes as given and turned back by
    their measured yaw onto ``ref_shape`` (an oracle); the same for the fmaps of its hard NN
    maps, read like the truth (a soft map blurs, which changes both terms: compare hard maps
    with the hard truth); on the ground-truth fmaps; and each map's distance to the truth.
    A failed pair whose map scores as well as the truth is a failure the unsupervised loss
    cannot see. No geodesics: minutes, not an evaluation."""
    import torch

    from geofmap import conversion
    from geofmap_learn import functional as Fm
    from geofmap_learn.evaluate import descriptors, evaluating

    o = _oracle_setup(name, ref_shape, snapshot)
    model, pairs, yaws, store = o.model, o.pairs, o.yaws, o.store
    inputs = {"given": store, "turned": _Turned(store, yaws)}
    k = model.k
    rows = []
    with evaluating(model):
        feats = {(case, n): model.features(st.network_input(n), store.ops[n])
                 for case, st in inputs.items() for n in o.shapes}
        for a, b in pairs:
            o1, o2 = store.ops[a], store.ops[b]
            g12, g21 = store.gt_fmap(a, b, k), store.gt_fmap(b, a, k)
            row = {"shape1": a, "shape2": b, "facing_apart": facing_apart(yaws, a, b)}
            maps = {"truth": (g12, g21)}
            v1, v2 = store.vts[a], store.vts[b]
            phi1, phi2 = o1.evecs[:, :k], o2.evecs[:, :k]
            for case in inputs:
                f1, f2 = feats[case, a], feats[case, b]
                c12, c21 = model.fmaps(f1, f2, o1, o2)
                p12, p21 = model.proper_fmaps(f1, f2, c12, c21, o1, o2)
                maps[case] = (p12, p21) if p12 is not None else (c12, c21)
                d1, d2 = descriptors(model, f1), descriptors(model, f2)
                # the NN column's map (the core's), both directions
                nn21 = torch.as_tensor(conversion.features_to_p2p(d1, d2))  # (n2,) into shape 1
                nn12 = torch.as_tensor(conversion.features_to_p2p(d2, d1))  # (n1,) into shape 2
                maps[f"{case}_nn"] = (Fm.gt_fmap(nn21[v2], v2, phi1, phi2), Fm.gt_fmap(nn12[v1], v1, phi2, phi1))
            for case in OBJECTIVE_CASES:
                parts = objective_parts(*maps[case], g12, g21, o1.evals, o2.evals)
                row.update({f"{part}_{case}": v for part, v in parts.items()})
            rows.append(row)
    cols = [f"{part}_{case}" for part in OBJECTIVE_PARTS for case in OBJECTIVE_CASES
            if (part, case) != ("to_truth", "truth")]
    for r in rows:  # per pair, does the hard map as given score below the one turned back?
        for part in ("eq8", "commute"):
            r[f"{part}_given_nn_below_turned_nn"] = float(r[f"{part}_given_nn"] < r[f"{part}_turned_nn"])
    cols += [f"{part}_given_nn_below_turned_nn" for part in ("eq8", "commute")]
    summary = []
    print(f"{'pairs':14s} {'n':>3s} " + " ".join(f"{c[:14]:>14s}" for c in cols))
    for subset, n, mean in _subset_means(rows, [r["facing_apart"] for r in rows], cols):
        summary.append({"pairs": subset, "n_pairs": n, **mean})
        print(f"{subset:14s} {n:3d} " + " ".join(f"{mean[c]:14.3f}" for c in cols), flush=True)
    return {"row": name, "step": int(o.state["step"]), "dataset": o.saved.dataset, "reference": o.ref_shape,
            "maps_read": "proper" if model.properness != "none" else "fmap layer",
            "yaws_deg": yaws, "summary": summary, "pairs": rows,
            "command": _command(name, "--objective", o, snapshot)}


def print_yaws():
    from geofmap.datasets import load_dataset

    ds = load_dataset("FAUST_r", str(DATA / "FAUST_r"))
    ref = ds.template_points("tr_reg_000")
    for n in ds.split("train") + ds.split("test"):
        print(f"{n} {yaw_of(ds.template_points(n), ref):7.1f}")


def yaw_fit_gaps(ds, ref_shape: str) -> dict:
    """Shape -> ``(yaw_of, yaw_onto, gap)`` in degrees onto ``ref_shape``: this probe's
    Kabsch-derived yaw against the library's least-squares turn (the gap on the circle)."""
    from geofmap.datasets import yaw_onto

    ref = ds.template_points(ref_shape)
    out = {}
    for n in ds.names:
        p = ds.template_points(n)
        a, b = yaw_of(p, ref), yaw_onto(p, ref)
        out[n] = (a, b, angle_gap(a, b))
    return out


def print_yaw_fits(dataset: str = "SMAL_r", ref_shape: str = "cow2"):
    """Print :func:`yaw_fit_gaps` of a dataset and the largest gap over its test shapes and
    over all its shapes."""
    from geofmap.datasets import load_dataset

    ds = load_dataset(dataset, str(DATA / dataset))
    gaps = yaw_fit_gaps(ds, ref_shape)
    for n, (a, b, g) in gaps.items():
        print(f"{n:40s} yaw_of {a:7.1f}  yaw_onto {b:7.1f}  gap {g:5.1f}")
    test = ds.split("test")
    worst_test = max(test, key=lambda n: gaps[n][2])
    worst = max(gaps, key=lambda n: gaps[n][2])
    print(f"largest gap: test shapes {gaps[worst_test][2]:.1f} ({worst_test}), all {gaps[worst][2]:.1f} ({worst})")


def extents(vertices) -> np.ndarray:
    """``(3,)``: the bounding-box extent of a shape along x, y and z."""
    v = np.asarray(vertices, dtype=np.float64)
    return v.max(axis=0) - v.min(axis=0)


def print_extents():
    """Median extent along each axis (relative to the largest) of FAUST_r's shapes, of
    TOSCA_r's humans and of SCAPE's shapes (those present): the largest is the standing
    figure's vertical axis."""
    from geofmap.datasets import load_dataset

    for dataset, keep in (("FAUST_r", lambda n: True), ("TOSCA_r", is_tosca_human), ("SCAPE", lambda n: True)):
        if not (DATA / dataset).is_dir():
            print(f"{dataset:8s} absent from {DATA}")
            continue
        ds = load_dataset(dataset, str(DATA / dataset))
        names = [n for n in ds.names if keep(n)]
        ext = np.median([extents(ds.mesh(n).vertices) for n in names], axis=0)
        rel = ext / ext.max()
        print(f"{dataset:8s} {len(names):3d} shapes  median extent x {rel[0]:.2f}  y {rel[1]:.2f}  z {rel[2]:.2f}"
              f"  (largest: {'xyz'[int(np.argmax(ext))]}, smallest: {'xyz'[int(np.argmin(ext))]})")


def print_shape_extents(dataset: str, names) -> list:
    """Each named shape's extent along x, y and z relative to its largest (printed, and
    returned as ``[(name, (3,) array)]``); an unknown name is refused naming it."""
    from geofmap.datasets import DATASETS, load_dataset

    if dataset not in DATASETS:
        raise SystemExit(f"--shape-extents: {dataset!r} is not a dataset (one of {', '.join(DATASETS)})")
    if not (DATA / dataset).is_dir():
        raise SystemExit(f"--shape-extents: {dataset} is absent from {DATA}")
    ds = load_dataset(dataset, str(DATA / dataset))
    unknown = [n for n in names if n not in ds.names]
    if unknown:
        raise SystemExit(f"--shape-extents: {dataset} has no shape {', '.join(unknown)}")
    out = []
    for n in names:
        ext = extents(ds.mesh(n).vertices)
        rel = ext / ext.max()
        out.append((n, rel))
        print(f"{n:24s} extent x {rel[0]:.2f}  y {rel[1]:.2f}  z {rel[2]:.2f}")
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rows", nargs="*")
    p.add_argument("--yaws", action="store_true", help="print the yaw of every FAUST_r shape and stop")
    p.add_argument("--yaw-fits", nargs=2, metavar=("DATASET", "SHAPE"),
                   help="print this probe's yaw and geofmap.datasets.yaw_onto of every shape of DATASET "
                        "onto SHAPE, and their largest gap, and stop")
    p.add_argument("--extents", action="store_true",
                   help="print the median extent along x, y, z of FAUST_r, TOSCA_r's humans and SCAPE and stop")
    p.add_argument("--shape-extents", nargs="+", metavar=("DATASET", "SHAPE"),
                   help="print the extent along x, y, z (relative to the largest) of these shapes of DATASET "
                        "and stop")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--align", nargs="?", const="", default=None, metavar="SHAPE",
                   help="evaluate every test pair of the row's dataset as given and with each test shape turned "
                        "back by its measured yaw onto SHAPE (default: the first test shape); writes "
                        "ROW_aligned.json")
    mode.add_argument("--objective", nargs="?", const="", default=None, metavar="SHAPE",
                   help="eq. 8, the commutativity term and the distance to the truth of the row's maps on every "
                        "test pair, as given, turned back by the measured yaw onto SHAPE, and of the ground-truth "
                        "fmaps (no geodesics); writes ROW_objective.json")
    p.add_argument("--snapshot", type=int, default=0, metavar="STEP",
                   help="with --align / --objective: the run's snapshot of this step instead of its last "
                        "checkpoint (writes ROW_stepSTEP_aligned.json / ROW_stepSTEP_objective.json)")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    stops = [f for f, on in (("--yaw-fits", a.yaw_fits), ("--yaws", a.yaws), ("--extents", a.extents),
                             ("--shape-extents", a.shape_extents)) if on]
    if len(stops) > 1 or (stops and a.rows):
        p.error(f"{stops[0]} prints and stops: give it alone"
                + (f", not with {', '.join(stops[1:])}" if len(stops) > 1 else f", not with the rows {a.rows}"))
    if a.yaw_fits:
        print_yaw_fits(*a.yaw_fits)
        return 0
    if a.yaws:
        print_yaws()
        return 0
    if a.extents:
        print_extents()
        return 0
    if a.shape_extents:
        if len(a.shape_extents) < 2:
            p.error("--shape-extents takes a dataset and at least one shape")
        print_shape_extents(a.shape_extents[0], a.shape_extents[1:])
        return 0
    if not a.rows:
        p.error("give at least one row (and put --align / --objective SHAPE after the row names)")
    if a.snapshot and a.align is None and a.objective is None:
        p.error("--snapshot goes with --align or --objective")
    import torch

    if a.threads:
        torch.set_num_threads(a.threads)
    for name in a.rows:
        tag = _tag(a.snapshot)
        start = time.perf_counter()
        if a.objective is not None:
            out, path = objective(name, a.objective or None, a.snapshot), RESULTS / f"{name}{tag}_objective.json"
        elif a.align is not None:
            out = aligned(name, a.align or None, a.progress, a.snapshot)
            path = RESULTS / f"{name}{tag}_aligned.json"
        else:
            out, path = probe(name, a.progress), RESULTS / f"{name}_rotation.json"
        # the wall time and threads of the probe, so that a page quoting its cost reads it here
        out["seconds"], out["threads"] = round(time.perf_counter() - start, 1), torch.get_num_threads()
        RESULTS.mkdir(parents=True, exist_ok=True)
        write_json(path, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
