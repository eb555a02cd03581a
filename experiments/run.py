"""The paper's experiments (issue "Reproduce the paper's tables"), one command per row.

Usage (from the repository root, with ``../shared/data`` beside it)::

    python experiments/run.py list
    python experiments/run.py train  faust_unsup_dfn_feature [--iterations N] [--threads T]
    python experiments/run.py eval   faust_unsup_dfn_feature [--limit N] [--snapshot STEP]  # --limit: ROW_firstN.json
    python experiments/run.py all    faust_unsup_dfn_feature          # train (resuming) then eval
    python experiments/run.py all    ROW --warm-start pretrained:NAME # a new run from shipped weights
    python experiments/run.py park   ROW    # copy the run's checkpoint + log to experiments/checkpoints/

Training resumes from ``experiments/runs/ROW/checkpoint.pt`` whenever it exists, so a run
cut off by the end of a session continues where it stopped; ``--iterations`` raises the
budget of a finished run. ``experiments/runs`` is not committed: a run that must go on in
another checkout is parked (``park``: its checkpoint, optimiser included, and its log
go to ``experiments/checkpoints/``, to commit), and ``train``/``eval`` of a row whose run
folder is missing start from the parked copy. Evaluation writes ``experiments/results/ROW.json`` (per-pair FM
and NN errors and diagnostics, the training steps, wall time and seed) and copies the run's
training log to ``experiments/results/ROW.metrics.csv``; on a dataset with a flipped truth
(``.sym.vts``: FAUST_r) the results also hold the symmetry-aware errors ``fm_error_sym`` and
``nn_error_sym`` (a left-right swap forgiven point by point). A row that validates during training
(``val_every``, e.g. ``faust_unsup_dgcnn_ours_val``) is evaluated at its ``best.pt``, the step
of its lowest validation FM error, and its ``validation.csv`` is copied beside; ``report.py``
turns those files into the tables of ``docs/results.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DATA = REPO.parent / "shared" / "data"
#: Extractors with BatchNorm: their results record how it normalised (``meta["batchnorm"]``).
BATCHNORM_EXTRACTORS = ("dgcnn", "deltaconv")
RUNS = HERE / "runs"
RESULTS = HERE / "results"
#: Runs parked in git (``run.py park ROW``): the checkpoint with its optimiser and the log
#: of a run that must go on in a later session (experiments/runs is not committed).
PARKED = HERE / "checkpoints"

#: Protocol shared by every row (the paper's: k=30, 128 features, Adam 1e-3, tau=0.07, j=128).
#: Augmentation: random rotation about the vertical (y) axis, as DiffusionNet's code does
#: (FAUST_r and SMAL_r are y-up); Gaussian noise; scaling in [0.9, 1.1].
COMMON = {"k": 30, "out_channels": 128, "n_eig": 128, "lr": 1e-3, "temperature": 0.07, "seed": 0,
          "rotate": "y", "checkpoint_every": 100, "log_every": 10, "snapshot_every": 500}

_DFN = {"extractor": "diffusionnet", "input": "xyz"}
_DGCNN = {"extractor": "dgcnn", "input": "xyz"}
_DELTA = {"extractor": "deltaconv", "input": "xyz"}
_FAUST = {"dataset": "FAUST_r", "root": str(DATA / "FAUST_r")}
_SMAL = {"dataset": "SMAL_r", "root": str(DATA / "SMAL_r")}
# the hippos of SMAL_r's training split (the test split has two more: hippo_alpha, hippos)
SMAL_TRAIN_HIPPOS = ("Hippo_for_Nat", "hippo5", "hippo_alpha_mouthopen2", "hippo_walking")
_VANILLA = {"properness": "none", "smooth": False}
_FEAT = {"properness": "feature", "smooth": False}
_ADJ = {"properness": "adjoint", "smooth": False}
_OURS_DGCNN = {"properness": "feature", "smooth": True}
#: SMAL_r turned onto one heading (cow2's, measured from the ground truth: an oracle), no yaw
#: augmentation (TrainConfig.align_to)
_ALIGNED = {"align_to": "cow2", "rotate": "none"}
#: Held-out validation (TrainConfig.val_*): the last 10 training shapes, 20 of their 45 pairs
_VAL = {"val_shapes": 10, "val_pairs": 20, "val_every": 250}

#: name -> (paper row, config overrides, default iterations, paper FM / NN numbers)
# the SMAL_r WKS row with the properness term, and the hippo rows built on it
_SMAL_WKS_PW1 = {**_SMAL, **_DFN, "input": "wks", **_FEAT, "loss": "unsupervised", "proper_weight": 1.0}

ROWS = {
    # table 1 (FAUST_r unsupervised, "FA on FA")
    "faust_unsup_dfn_vanilla": ("DiffusionNet", {**_FAUST, **_DFN, **_VANILLA, "loss": "unsupervised"}, 3000, (3.9, 6.5)),
    "faust_unsup_dfn_feature": ("DiffusionNet - Ours", {**_FAUST, **_DFN, **_FEAT, "loss": "unsupervised"}, 3000, (3.3, 2.6)),
    # the same with intrinsic WKS input (immune to the orientation of the test shapes)
    "faust_unsup_dfn_wks_vanilla": ("DiffusionNet (WKS)", {**_FAUST, **_DFN, "input": "wks", **_VANILLA,
                                                           "loss": "unsupervised"}, 3000, (3.9, 6.5)),
    "faust_unsup_dfn_wks_feature": ("DiffusionNet (WKS) - Ours", {**_FAUST, **_DFN, "input": "wks", **_FEAT,
                                                                  "loss": "unsupervised"}, 3000, (3.3, 2.6)),
    # eq. 8 on the proper maps plus ||C - C_proper||^2 (the fmap layer's C is otherwise untrained)
    "faust_unsup_dfn_wks_feature_pw1": ("DiffusionNet (WKS) - Ours, + properness term",
                                        {**_FAUST, **_DFN, "input": "wks", **_FEAT, "loss": "unsupervised",
                                         "proper_weight": 1.0}, 3000, (3.3, 2.6)),
    # the two WKS rows continued from their 3000-iteration models to 6000 (the vanilla row's loss
    # was still falling steeply at 3000): both from weights only, so that both restart Adam alike
    # (the modified row's training state was not kept, only its shipped weights)
    "faust_unsup_dfn_wks_vanilla_6k": ("DiffusionNet (WKS), 6000 iterations",
                                       {**_FAUST, **_DFN, "input": "wks", **_VANILLA, "loss": "unsupervised",
                                        "warm_start": str(PARKED / "faust_unsup_dfn_wks_vanilla.pt")},
                                       6000, (3.9, 6.5)),
    "faust_unsup_dfn_wks_feature_6k": ("DiffusionNet (WKS) - Ours, 6000 iterations",
                                       {**_FAUST, **_DFN, "input": "wks", **_FEAT, "loss": "unsupervised",
                                        "warm_start": "pretrained:faust_unsup_diffusionnet_wks_feature"},
                                       6000, (3.3, 2.6)),
    # the same term on the xyz row (does the term carry over from WKS input?)
    "faust_unsup_dfn_feature_pw1": ("DiffusionNet - Ours, + properness term",
                                    {**_FAUST, **_DFN, **_FEAT, "loss": "unsupervised", "proper_weight": 1.0},
                                    3000, (3.3, 2.6)),
    # the vanilla WKS continuation again, with the step schedule halving the rate every 2000
    # steps (5e-4 for 3000-3999, 2.5e-4 for 4000-5999; not the paper's constant 1e-3): does a
    # smaller rate keep the low-loss state that the constant rate reached and then lost?
    "faust_unsup_dfn_wks_vanilla_6k_decay": ("DiffusionNet (WKS), 6000 iterations, lr halved every 2000",
                                             {**_FAUST, **_DFN, "input": "wks", **_VANILLA, "loss": "unsupervised",
                                              "warm_start": str(PARKED / "faust_unsup_dfn_wks_vanilla.pt"),
                                              "lr_decay_every": 2000, "lr_decay": 0.5},
                                             6000, (3.9, 6.5)),
    # the same schedule for the modified row with the paper's loss (from its shipped 3000-iteration
    # model, as `faust_unsup_dfn_wks_feature_6k`), to set beside the vanilla decay row; its loss
    # broke down all the same (step 3540; docs/results.md)
    "faust_unsup_dfn_wks_feature_6k_decay": ("DiffusionNet (WKS) - Ours, 6000 iterations, lr halved every 2000",
                                             {**_FAUST, **_DFN, "input": "wks", **_FEAT, "loss": "unsupervised",
                                              "warm_start": "pretrained:faust_unsup_diffusionnet_wks_feature",
                                              "lr_decay_every": 2000, "lr_decay": 0.5},
                                             6000, (3.3, 2.6)),
    # the same schedule for the row with the properness term (from its parked 3000-iteration model)
    "faust_unsup_dfn_wks_feature_pw1_6k_decay": ("DiffusionNet (WKS) - Ours, + properness term, 6000 iterations, "
                                                 "lr halved every 2000",
                                                 {**_FAUST, **_DFN, "input": "wks", **_FEAT, "loss": "unsupervised",
                                                  "proper_weight": 1.0,
                                                  "warm_start": str(PARKED / "faust_unsup_dfn_wks_feature_pw1.pt"),
                                                  "lr_decay_every": 2000, "lr_decay": 0.5},
                                                 6000, (3.3, 2.6)),
    "faust_unsup_dgcnn_vanilla": ("DGCNN", {**_FAUST, **_DGCNN, **_VANILLA, "loss": "unsupervised"}, 3000, (3.9, 9.3)),
    "faust_unsup_dgcnn_ours": ("DGCNN - Ours", {**_FAUST, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised"}, 3000, (3.9, 2.8)),
    "faust_unsup_deltaconv_vanilla": ("DeltaConv", {**_FAUST, **_DELTA, **_VANILLA, "loss": "unsupervised"}, 3000,
                                      (3.8, 12.9)),
    "faust_unsup_deltaconv_ours": ("DeltaConv - Ours", {**_FAUST, **_DELTA, **_OURS_DGCNN, "loss": "unsupervised"},
                                   3000, (3.6, 3.5)),
    # table 2 (FAUST_r supervised)
    "faust_sup_dfn_vanilla": ("DiffusionNet", {**_FAUST, **_DFN, **_VANILLA, "loss": "supervised"}, 3000, (2.6, 2.2)),
    "faust_sup_dfn_feature": ("DiffusionNet - Ours", {**_FAUST, **_DFN, **_FEAT, "loss": "supervised"}, 3000, (2.6, 2.0)),
    "faust_sup_dgcnn_vanilla": ("DGCNN", {**_FAUST, **_DGCNN, **_VANILLA, "loss": "supervised"}, 3000, (2.9, 6.0)),
    "faust_sup_dgcnn_ours": ("DGCNN - Ours", {**_FAUST, **_DGCNN, **_OURS_DGCNN, "loss": "supervised"}, 3000, (2.6, 2.6)),
    "faust_sup_deltaconv_vanilla": ("DeltaConv", {**_FAUST, **_DELTA, **_VANILLA, "loss": "supervised"}, 3000,
                                    (2.7, 13.8)),
    "faust_sup_deltaconv_ours": ("DeltaConv - Ours", {**_FAUST, **_DELTA, **_OURS_DGCNN, "loss": "supervised"}, 3000,
                                 (2.6, 2.5)),
    # table 3 (SMAL_r)
    "smal_sup_dfn_vanilla": ("DiffusionNet", {**_SMAL, **_DFN, **_VANILLA, "loss": "supervised"}, 3000, (6.1, 8.7)),
    "smal_sup_dfn_feature": ("DiffusionNet - Ours", {**_SMAL, **_DFN, **_FEAT, "loss": "supervised"}, 3000, (5.7, 7.8)),
    "smal_unsup_dfn_vanilla": ("DiffusionNet", {**_SMAL, **_DFN, **_VANILLA, "loss": "unsupervised"}, 3000, (8.0, 16.6)),
    "smal_unsup_dfn_feature": ("DiffusionNet - Ours", {**_SMAL, **_DFN, **_FEAT, "loss": "unsupervised"}, 3000, (6.4, 10.1)),
    # the unsupervised rows with intrinsic WKS input, as on FAUST_r (the xyz rows above fail)
    "smal_unsup_dfn_wks_vanilla": ("DiffusionNet (WKS)", {**_SMAL, **_DFN, "input": "wks", **_VANILLA,
                                                          "loss": "unsupervised"}, 3000, (8.0, 16.6)),
    "smal_unsup_dfn_wks_feature": ("DiffusionNet (WKS) - Ours", {**_SMAL, **_DFN, "input": "wks", **_FEAT,
                                                                 "loss": "unsupervised"}, 3000, (6.4, 10.1)),
    # with the properness term of faust_unsup_dfn_wks_feature_pw1 (not the paper's loss)
    "smal_unsup_dfn_wks_feature_pw1": ("DiffusionNet (WKS) - Ours, + properness term", _SMAL_WKS_PW1, 3000,
                                       (6.4, 10.1)),
    # the same trained without the four training hippos (a protocol of our own: no paper numbers):
    # the hippos are a spectral class apart, and the row maps hippo to hippo well but hippo to the
    # other animals not at all (experiments/descriptor_probe.py, results.md "What sets the hippos
    # apart"); does training without them still set the two test hippos apart?
    "smal_unsup_dfn_wks_feature_pw1_nohippo": ("DiffusionNet (WKS) - Ours, + properness term, trained without "
                                               "the 4 training hippos",
                                               {**_SMAL_WKS_PW1, "exclude_shapes": ",".join(SMAL_TRAIN_HIPPOS)},
                                               3000, (None, None)),
    # and with the training hippos kept, every pair with one trained on its ground truth (eq. 7)
    # and the others unsupervised, as before: can supervision tie the hippos to the other
    # animals, and do the unseen test hippos follow?
    "smal_unsup_dfn_wks_feature_pw1_suphippo": ("DiffusionNet (WKS) - Ours, + properness term, the pairs with a "
                                                "training hippo supervised",
                                                {**_SMAL_WKS_PW1, "supervised_shapes": ",".join(SMAL_TRAIN_HIPPOS)},
                                                3000, (None, None)),
    "smal_sup_dgcnn_vanilla": ("DGCNN", {**_SMAL, **_DGCNN, **_VANILLA, "loss": "supervised"}, 3000, (8.3, 18.4)),
    "smal_sup_dgcnn_ours": ("DGCNN - Ours", {**_SMAL, **_DGCNN, **_OURS_DGCNN, "loss": "supervised"}, 3000, (5.0, 4.8)),
    "smal_unsup_dgcnn_vanilla": ("DGCNN", {**_SMAL, **_DGCNN, **_VANILLA, "loss": "unsupervised"}, 3000, (10.9, 19.1)),
    "smal_unsup_dgcnn_ours": ("DGCNN - Ours", {**_SMAL, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised"}, 3000, (5.3, 5.5)),
    # the same plus a Laplacian-commutativity term (not the paper's; weight 10 is an untuned first
    # guess): does it stop the features following the animals' heading (results.md, SMAL_r)?
    "smal_unsup_dgcnn_ours_commute": ("DGCNN - Ours, + Laplacian commutativity",
                                      {**_SMAL, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised",
                                       "commute_weight": 10.0}, 3000, (5.3, 5.5)),
    # a protocol of our own, not the paper's: every SMAL_r shape (test shapes too) turned onto
    # cow2's heading by the yaw measured from the ground truth (an oracle preprocessing), and no
    # yaw augmentation; the unsupervised xyz rows above fail between animals that face apart
    # (results.md, SMAL_r): what do they reach when the headings agree? No paper numbers: the
    # paper has no such protocol
    # (not named ..._aligned: rotation_probe.py --align writes ROW_aligned.json)
    "smal_heading_unsup_dgcnn_vanilla": ("DGCNN, SMAL_r turned onto one heading (oracle)",
                                         {**_SMAL, **_DGCNN, **_VANILLA, "loss": "unsupervised", **_ALIGNED},
                                         3000, (None, None)),
    "smal_heading_unsup_dgcnn_ours": ("DGCNN - Ours, SMAL_r turned onto one heading (oracle)",
                                      {**_SMAL, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised", **_ALIGNED},
                                      3000, (None, None)),
    "smal_sup_deltaconv_vanilla": ("DeltaConv", {**_SMAL, **_DELTA, **_VANILLA, "loss": "supervised"}, 3000,
                                   (5.4, 20.7)),
    "smal_sup_deltaconv_ours": ("DeltaConv - Ours", {**_SMAL, **_DELTA, **_OURS_DGCNN, "loss": "supervised"}, 3000,
                                (4.7, 4.2)),
    "smal_unsup_deltaconv_vanilla": ("DeltaConv", {**_SMAL, **_DELTA, **_VANILLA, "loss": "unsupervised"}, 3000,
                                     (9.5, 24.1)),
    "smal_unsup_deltaconv_ours": ("DeltaConv - Ours", {**_SMAL, **_DELTA, **_OURS_DGCNN, "loss": "unsupervised"},
                                  3000, (5.1, 5.6)),
    # the heading protocol above (an oracle, not the paper's) for DeltaConv, whose unsupervised
    # SMAL_r rows fail as the DGCNN ones did (37.1 / 46.5 and 38.7 / 37.7): do the modifications
    # lower FM once the headings agree?
    "smal_heading_unsup_deltaconv_vanilla": ("DeltaConv, SMAL_r turned onto one heading (oracle)",
                                             {**_SMAL, **_DELTA, **_VANILLA, "loss": "unsupervised", **_ALIGNED},
                                             3000, (None, None)),
    "smal_heading_unsup_deltaconv_ours": ("DeltaConv - Ours, SMAL_r turned onto one heading (oracle)",
                                          {**_SMAL, **_DELTA, **_OURS_DGCNN, "loss": "unsupervised", **_ALIGNED},
                                          3000, (None, None)),
    # ablation (supplementary's table, "FA on FA"), DGCNN FAUST_r unsupervised, at a 1000-iteration
    # budget: the modified DGCNN was at its best there (13.4 / 13.2 at 1000, 16.6 / 16.1 at 3000), and
    # one core trains a row in 1.2-1.5 h. "none" and "feature + smooth" are the step-1000 snapshots
    # of faust_unsup_dgcnn_vanilla / _ours (the same seed and sampler: their first 1000 steps are
    # these runs' steps; no learning-rate schedule depends on the planned length)
    "abl_dgcnn_adjoint": ("DGCNN - adjoint", {**_FAUST, **_DGCNN, **_ADJ, "loss": "unsupervised"}, 1000, (3.5, 5.6)),
    "abl_dgcnn_feature": ("DGCNN - feature", {**_FAUST, **_DGCNN, **_FEAT, "loss": "unsupervised"}, 1000, (3.7, 3.5)),
    "abl_dgcnn_smooth": ("DGCNN - smooth", {**_FAUST, **_DGCNN, "properness": "none", "smooth": True,
                                            "loss": "unsupervised"}, 1000, (3.9, 4.7)),
    "abl_dgcnn_adjoint_smooth": ("DGCNN - adjoint + smooth", {**_FAUST, **_DGCNN, "properness": "adjoint",
                                                              "smooth": True, "loss": "unsupervised"}, 1000, (3.5, 3.6)),
    # is the adjoint variant's weak fmap properness the problem? eq. 8 on the proper maps plus an
    # explicit ||C - C_proper||^2, as faust_unsup_dfn_wks_feature_pw1 does for the feature variant
    "abl_dgcnn_adjoint_pw1": ("DGCNN - adjoint, + properness term",
                              {**_FAUST, **_DGCNN, **_ADJ, "loss": "unsupervised", "proper_weight": 1.0}, 1000,
                              (3.5, 5.6)),
    # eq. 6 as the adjoint method means it: a softmax of minus the distances (the nearest row of
    # Phi1), not of the scalar products, whose hard map on the ground-truth fmap is twice as wrong
    # (experiments/adjoint_probe.py)
    "abl_dgcnn_adjoint_euclidean": ("DGCNN - adjoint, euclidean soft map",
                                    {**_FAUST, **_DGCNN, **_ADJ, "loss": "unsupervised", "similarity": "euclidean"},
                                    1000, (3.5, 5.6)),
    # the modified DGCNN (feature-based properness + smoothing) with the explicit properness term
    # that made the WKS DiffusionNet's fmap proper (faust_unsup_dfn_wks_feature_pw1); compared
    # with the step-1000 snapshot of faust_unsup_dgcnn_ours (same seed and sampler)
    "abl_dgcnn_ours_pw1": ("DGCNN - Ours, + properness term",
                           {**_FAUST, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised", "proper_weight": 1.0}, 1000,
                           (3.9, 2.8)),
    # the orientation test (docs/results.md, rotation probe): the modified DGCNN without rotation
    # augmentation, so that it sees every shape, pose 8 included, in the orientation of the data;
    # compared with the step-1000 snapshot of faust_unsup_dgcnn_ours (same seed and sampler)
    "abl_dgcnn_ours_norot": ("DGCNN - Ours, no rotation augmentation",
                             {**_FAUST, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised", "rotate": "none"}, 1000,
                             (3.9, 2.8)),
    # model selection without the test set: train on 000-069, validate on 20 pairs of 070-079
    # every 250 steps, evaluate best.pt (the step of the lowest validation FM error)
    "faust_unsup_dgcnn_ours_val": ("DGCNN - Ours, selected on validation",
                                   {**_FAUST, **_DGCNN, **_OURS_DGCNN, "loss": "unsupervised", **_VAL}, 3000,
                                   (3.9, 2.8)),
}


# the supervised DeltaConv rows continued from their parked 3000-iteration models to 6000: weights
# only, a fresh Adam, as the FAUST_r 6000-iteration rows. Both SMAL_r rows' losses and the FAUST_r
# vanilla row's were still falling at 3000 (and the modified SMAL_r row's NN was 26 % above its FM);
# each vanilla row is its modified row's comparison at an equal budget, and the other way round
for _base in ("faust_sup_deltaconv_vanilla", "faust_sup_deltaconv_ours", "smal_sup_deltaconv_vanilla",
              "smal_sup_deltaconv_ours"):
    _label, _over, _, _paper = ROWS[_base]
    ROWS[f"{_base}_6k"] = (f"{_label}, 6000 iterations", {**_over, "warm_start": str(PARKED / f"{_base}.pt")},
                           6000, _paper)
del _base, _label, _over, _paper

# the modified supervised SMAL_r DeltaConv row continued once more, from its parked 6000-iteration
# model to 9000 with the learning rate lowered: its loss was still falling at 6000, FM 24 % and NN
# 46 % above the paper's. lr 1e-3 * 0.5 ** (step // 3000) is 2.5e-4 over steps 6000-8999
ROWS["smal_sup_deltaconv_ours_9k_decay"] = (
    "DeltaConv - Ours, 9000 iterations, lr 2.5e-4 after 6000",
    {**ROWS["smal_sup_deltaconv_ours"][1], "lr_decay_every": 3000,
     "warm_start": str(PARKED / "smal_sup_deltaconv_ours_6k.pt")}, 9000, ROWS["smal_sup_deltaconv_ours"][3])
# and once more, from its parked 9000-iteration model to 12000 (lr 1.25e-4 over steps 9000-11999):
# at 9000 it read 5.51 / 5.53, FM 17 % and NN 32 % above the paper's, its loss still falling
# (250-step means 4.70 and 4.58 over the last 500 steps)
ROWS["smal_sup_deltaconv_ours_12k_decay"] = (
    "DeltaConv - Ours, 12000 iterations, lr 1.25e-4 after 9000",
    {**ROWS["smal_sup_deltaconv_ours"][1], "lr_decay_every": 3000,
     "warm_start": str(PARKED / "smal_sup_deltaconv_ours_9k_decay.pt")}, 12000, ROWS["smal_sup_deltaconv_ours"][3])
# the FAUST_r WKS row with the properness term continued once more, from its parked 6000-iteration
# model to 9000 on the same schedule (lr 1.25e-4 over steps 6000-7999, 6.25e-5 over 8000-8999): at
# 6000 it read 3.13 / 2.61, NN 0.014 above the paper's 2.6, and 3000 more steps had lowered its NN
# by 0.10. Does NN keep falling at a lower rate? (Seeds 1 and 2 are not continued.)
ROWS["faust_unsup_dfn_wks_feature_pw1_9k_decay"] = (
    "DiffusionNet (WKS) - Ours, + properness term, 9000 iterations, lr halved every 2000",
    {**ROWS["faust_unsup_dfn_wks_feature_pw1_6k_decay"][1],
     "warm_start": str(PARKED / "faust_unsup_dfn_wks_feature_pw1_6k_decay.pt")}, 9000, (3.3, 2.6))
# and its control at the same budget: the vanilla row continued the same way from its parked
# 6000-iteration model (the modified 9000 row reads 5.51 / 5.53, the vanilla 6000 one 7.72 / 29.40)
ROWS["smal_sup_deltaconv_vanilla_9k_decay"] = (
    "DeltaConv, 9000 iterations, lr 2.5e-4 after 6000",
    {**ROWS["smal_sup_deltaconv_vanilla"][1], "lr_decay_every": 3000,
     "warm_start": str(PARKED / "smal_sup_deltaconv_vanilla_6k.pt")}, 9000, ROWS["smal_sup_deltaconv_vanilla"][3])

# the heading-aligned (oracle) DeltaConv rows continued from their parked 3000-iteration models to
# 6000, weights only and a fresh Adam at lr 1e-3, as the supervised 6k rows: the vanilla row's loss
# was still falling steeply at 3000 (23.14 in the last window, from 39.93 at 2000-2250), the
# modified row's had levelled off after 2250. Where do their FM and NN settle?
for _base in ("smal_heading_unsup_deltaconv_vanilla", "smal_heading_unsup_deltaconv_ours"):
    _label, _over, _, _paper = ROWS[_base]
    ROWS[f"{_base}_6k"] = (f"{_label}, 6000 iterations", {**_over, "warm_start": str(PARKED / f"{_base}.pt")},
                           6000, _paper)
del _base, _label, _over, _paper

# seeds 1 and 2 of faust_unsup_dfn_wks_feature_pw1 (initialisation, pair order, augmentation): is
# the spread of seeds larger than the 0.014 by which the decay row's NN 2.61 misses the paper's 2.6?
for _seed in (1, 2):
    ROWS[f"faust_unsup_dfn_wks_feature_pw1_seed{_seed}"] = (
        f"DiffusionNet (WKS) - Ours, + properness term, seed {_seed}",
        {**ROWS["faust_unsup_dfn_wks_feature_pw1"][1], "seed": _seed}, 3000, (3.3, 2.6))
    # and each continued as the decay row is, from its own parked 3000-iteration model
    ROWS[f"faust_unsup_dfn_wks_feature_pw1_6k_decay_seed{_seed}"] = (
        f"DiffusionNet (WKS) - Ours, + properness term, 6000 iterations, lr halved every 2000, seed {_seed}",
        {**ROWS["faust_unsup_dfn_wks_feature_pw1_6k_decay"][1], "seed": _seed,
         "warm_start": str(PARKED / f"faust_unsup_dfn_wks_feature_pw1_seed{_seed}.pt")}, 6000, (3.3, 2.6))
del _seed


def config_for(name: str, iterations: int | None = None, threads: int = 0, warm_start: str = ""):
    """The TrainConfig of a row (``warm_start``: see ``TrainConfig.warm_start``; default: the
    row's own, if it names one)."""
    from geofmap_learn.config import TrainConfig

    if name not in ROWS:
        raise SystemExit(f"unknown row {name!r}; `python experiments/run.py list` shows them")
    _, over, iters, _ = ROWS[name]
    run_dir = RUNS / name
    cfg = {**COMMON, **over, "iterations": iterations or iters, "out_dir": str(run_dir),
           "cache_dir": str(RUNS / "cache"), "threads": threads,
           "warm_start": warm_start or over.get("warm_start", "")}
    return TrainConfig.from_dict(cfg)


def _shipped_row(spec: str) -> str:
    """The row a shipped model (``pretrained:NAME``) was trained as ('' if unknown)."""
    from geofmap_learn import pretrained

    name = spec[len(pretrained.PREFIX):]
    return pretrained.metadata(name).get("row", "") if name in pretrained.available() else ""


#: What ``park`` keeps besides the checkpoint: run-folder file -> ``experiments/checkpoints/ROW.SUFFIX``
_PARKED_EXTRAS = (("metrics.csv", "metrics.csv"), ("validation.csv", "validation.csv"), ("best.pt", "best.pt"))


def do_park(name):
    """Copy the run's checkpoint (model, optimiser, random states) and its log to
    ``experiments/checkpoints/ROW.pt`` and ``ROW.metrics.csv`` (atomically), to commit; a
    validated run's ``validation.csv`` and ``best.pt`` too."""
    from geofmap.io import atomic_write

    src = RUNS / name / "checkpoint.pt"
    if not src.is_file():
        raise SystemExit(f"park: {name} has no checkpoint at {src}")
    for extra, suffix in _PARKED_EXTRAS:  # the extras first, the checkpoint last (as _unpark)
        log = RUNS / name / extra
        if log.is_file():
            atomic_write(PARKED / f"{name}.{suffix}", lambda fh: fh.write(log.read_bytes()))
    atomic_write(PARKED / f"{name}.pt", lambda fh: fh.write(src.read_bytes()))
    print(f"parked {name} at step {_step_of(src)} in {PARKED}; commit it, and a later "
          f"`run.py train {name}` resumes from it")


def _step_of(path):
    from geofmap_learn.training import load_checkpoint

    return int(load_checkpoint(path)["step"])


def has_checkpoint(name) -> bool:
    """Whether a row has a checkpoint to load: in its run folder, or parked."""
    return (Path(config_for(name).out_dir) / "checkpoint.pt").is_file() or (PARKED / f"{name}.pt").is_file()


def _unpark(name):
    """A parked run whose folder is absent (a new checkout) goes back to ``runs/ROW``."""
    parked, ckpt = PARKED / f"{name}.pt", RUNS / name / "checkpoint.pt"
    if ckpt.is_file() or not parked.is_file():
        return
    from geofmap.io import atomic_write

    for extra, suffix in _PARKED_EXTRAS:
        log = PARKED / f"{name}.{suffix}"
        if log.is_file():
            atomic_write(RUNS / name / extra, lambda fh: fh.write(log.read_bytes()))
    atomic_write(ckpt, lambda fh: fh.write(parked.read_bytes()))
    print(f"{name}: resuming the parked run ({parked}, step {_step_of(ckpt)})")


def do_train(name, iterations=None, threads=0, progress=True, warm_start=""):
    from geofmap_learn.training import load_checkpoint, train

    _unpark(name)
    ckpt = RUNS / name / "checkpoint.pt"
    if ckpt.is_file():  # resume; a warm-started run keeps its origin
        saved = load_checkpoint(ckpt)["config"].get("warm_start", "")
        if warm_start and warm_start != saved:
            raise SystemExit(f"{name} already has a checkpoint ({ckpt}); --warm-start applies to a new run only")
        warm_start = saved
    elif warm_start.startswith("pretrained:") and _shipped_row(warm_start) == name:
        # continuing this row from its own shipped model: its committed log continues too
        log = RESULTS / f"{name}.metrics.csv"
        if log.is_file() and not (RUNS / name / "metrics.csv").is_file():
            (RUNS / name).mkdir(parents=True, exist_ok=True)
            (RUNS / name / "metrics.csv").write_text(log.read_text())
    cfg = config_for(name, iterations, threads, warm_start)
    train(cfg, resume=ckpt.is_file(), progress=progress)


#: Generalisation protocols (issue row 6). SCAPE: the original meshes, split ``test``
#: (``mesh052``-``mesh071``, the usual SCAPE test indices; 190 unordered pairs). TOSCA_r: the
#: pairs of ``test_pairs.txt`` between two human shapes (david, michael, victoria; 147).
#: SCAPE's ground truth is the identity on all 12.5k vertices; errors are measured at the
#: ``SCAPE_TEMPLATE`` farthest-point samples of ``mesh000`` (``geofmap.datasets.scape``).
SCAPE_TEMPLATE = 1000
TOSCA_HUMANS = ("david", "michael", "victoria")
#: FAUST_r's test shapes in pose 8, which face about 90 degrees away from the others
#: (``rotation_probe.py --yaws``; ``report.py``'s pose-8 table)
FAUST_POSE8_TEST = ("tr_reg_088", "tr_reg_098")


def is_tosca_human(name: str) -> bool:
    """Whether a TOSCA_r shape (``david3``, ``cat0``, ...) is one of :data:`TOSCA_HUMANS`."""
    return name.rstrip("0123456789") in TOSCA_HUMANS


def generalisation_pairs(dataset, pairs):
    """The pairs a FAUST_r-trained model is evaluated on for ``dataset`` (TOSCA_r: humans
    only; any other dataset: all the pairs given)."""
    if dataset == "TOSCA_r":
        return [p for p in pairs if all(is_tosca_human(n) for n in p)]
    return pairs


def load_row(name, checkpoint=None):
    """``(state, model, saved config)`` of a row's checkpoint (default: its run's last one;
    a parked run is unparked first)."""
    from geofmap_learn.training import load_checkpoint, load_model

    _unpark(name)
    path = Path(checkpoint) if checkpoint is not None else Path(config_for(name).out_dir) / "checkpoint.pt"
    state = load_checkpoint(path)
    model, saved = load_model(state)
    return state, model, saved


def store_for(ds, pairs, cfg, progress=False, cache_dir=None):
    """The ``ShapeStore`` of the shapes in ``pairs``, its operators cached in ``runs/cache``
    (the same cache for every script, so that each shape's operators are computed once)."""
    from geofmap_learn.training import ShapeStore

    names = sorted({n for p in pairs for n in p})
    return ShapeStore(ds, names, cfg, progress=progress, cache_dir=cache_dir or RUNS / "cache")


def pairs_total(meta: dict):
    """The test pairs a result's split has (``n_pairs_total``). Results written before that
    field was recorded: 190 for the FAUST_r test split, otherwise ``None`` (unknown)."""
    total = meta.get("n_pairs_total")
    if total is None and meta.get("dataset") == "FAUST_r" and meta.get("split") == "test":
        total = 190
    return total


def write_json(path, obj) -> None:
    """``obj`` as indented JSON at ``path``, written atomically (a half-written file never
    replaces a good one): the one way the experiment scripts write their result files."""
    import json

    from geofmap.io import atomic_write

    atomic_write(Path(path), lambda fh: fh.write(json.dumps(obj, indent=2)), mode="w")


def check_table_files(parser, files, **others) -> None:
    """The probes' ``--table JSON...``: it reads written files, so every other argument given
    with it (``others``: name -> value) and every missing file is a parser error."""
    given = [name for name, value in others.items() if value]
    if given:
        parser.error(f"--table reads written files: give no {', '.join(given)}")
    missing = [f for f in files if not Path(f).is_file()]
    if missing:
        parser.error(f"--table: no file {missing}")


def seconds_or_nan(secs) -> float:
    """A recorded time in seconds as a float, NaN when it was not recorded (``None``)."""
    return float("nan") if secs is None else float(secs)


def trained_seconds(state: dict) -> float:
    """The training time recorded in a checkpoint (``metrics.elapsed``), NaN when absent."""
    return seconds_or_nan((state.get("metrics") or {}).get("elapsed"))


def _training_time(secs: float) -> str:
    return "no recorded training time" if math.isnan(secs) else f"{secs:.0f} s of training"


def model_mismatch(step: int, secs: float, meta: dict):
    """``None`` when a model trained for ``step`` iterations in ``secs`` seconds (NaN: not
    recorded) is the model a result's ``meta`` was evaluated on: the same step and training
    time (the step alone when neither records a time); otherwise a description of the
    difference. A row retrained from scratch to the same step is another model, which its
    training time tells apart."""
    step, own_secs = int(step), seconds_or_nan(meta.get("train_seconds"))
    same_time = (math.isnan(secs) and math.isnan(own_secs)) or math.isclose(secs, own_secs, rel_tol=1e-9,
                                                                             abs_tol=1e-6)
    if step == int(meta["step"]) and same_time:
        return None
    return (f"the checkpoint is at step {step} ({_training_time(secs)}), the result of step {meta['step']} "
            f"({_training_time(own_secs)})")


def check_same_model(name, state, results=None, tag=""):
    """A generalisation result (``eval ROW --on DATASET``) must be of the model behind the
    row's own result ``results/ROW{tag}.json`` (``tag``: ``_stepN`` for a snapshot): the same
    step and training time (:func:`model_mismatch`). A ``SystemExit`` otherwise (no own result
    yet, or a checkpoint that has trained on, or another run of the row), so that a table
    never sets two different models side by side under one name."""
    import json

    own = Path(results or RESULTS) / f"{name}{tag}.json"
    again = f"`run.py eval {name}" + (f" --snapshot {tag[5:]}" if tag else "") + "`"
    if not own.is_file():
        raise SystemExit(f"eval --on: {name} has no result of its own ({own}); evaluate the row first "
                         f"({again}), so that its generalisation rows are of the same model")
    why = model_mismatch(state["step"], trained_seconds(state), json.loads(own.read_text())["meta"])
    if why:
        raise SystemExit(f"eval --on: {name}: {why} ({own.name}): another model. Evaluate the row again "
                         f"({again}) first")


def do_eval(name, limit=0, progress=True, split="test", dataset=None, tag="", snapshot=0):
    """Evaluate a row and write ``results/ROW{tag}.json``; ``limit`` (the first N pairs, a
    quick look) writes ``ROW{tag}_firstN.json``, so that it never replaces a full result."""
    import torch

    from geofmap.io import atomic_write
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.pretrained import portable_config
    from geofmap_learn.training import load_checkpoint, open_dataset

    _unpark(name)
    cfg = config_for(name)
    ckpt = Path(cfg.out_dir) / "checkpoint.pt"
    if snapshot:  # an intermediate step of the run (``snapshot_every``), results tagged _stepN
        ckpt = Path(cfg.out_dir) / "snapshots" / f"step_{snapshot:06d}.pt"
        tag += f"_step{snapshot}"
    best = Path(cfg.out_dir) / "best.pt"
    selected = bool(cfg.val_every) and not snapshot
    if selected:  # a validated row is the step of its lowest validation error
        if not best.is_file():
            raise SystemExit(f"eval: {name} validates during training but has no {best} yet")
        ckpt = best
    state, model, saved = load_row(name, ckpt)
    if dataset is not None:
        if saved.align_to:
            raise SystemExit(f"eval: {name} trains on shapes turned onto {saved.align_to!r}'s heading "
                             f"(align_to); it has no counterpart on {dataset}")
        check_same_model(name, state, tag=f"_step{snapshot}" if snapshot else "")
        saved = saved.replace(dataset=dataset, root=str(DATA / dataset))
    ds = open_dataset(saved)
    if dataset == "SCAPE":  # 12.5k identity template points: evaluate at a fixed subset
        from geofmap.datasets import scape

        ds = scape(saved.root, n_template=SCAPE_TEMPLATE)
    pairs = generalisation_pairs(dataset, ds.pairs(split, "file" if dataset == "TOSCA_r" else "unordered"))
    n_total = len(pairs)
    if limit < 0:
        raise SystemExit(f"eval: --limit must be >= 0, got {limit}")
    if limit and limit < n_total:  # a partial result has its own file
        pairs = pairs[:limit]
        tag += f"_first{limit}"
    store = store_for(ds, pairs, saved, progress=progress)
    meta = {"row": name, "paper_row": ROWS[name][0], "paper_fm_nn": ROWS[name][3], "step": int(state["step"]),
            "train_seconds": trained_seconds(state),
            "warm_start_step": state.get("metrics", {}).get("warm_start_step"),
            "seed": saved.seed, "dataset": saved.dataset, "split": split, "n_pairs": len(pairs),
            "n_pairs_total": n_total,
            # float32 results depend on the thread count: a result is reproduced bit for bit
            # with the same count (docs/results.md, threads_probe.py)
            "eval_threads": torch.get_num_threads(),
            "protocol": {"TOSCA_r": "file, human pairs",
                         "SCAPE": f"unordered, test split, {SCAPE_TEMPLATE} FPS template points"}.get(dataset, "unordered"),
            "config": portable_config(saved.to_dict())}
    if saved.extractor in BATCHNORM_EXTRACTORS:
        meta["batchnorm"] = "per-shape statistics"
    if selected:
        last = load_checkpoint(Path(cfg.out_dir) / "checkpoint.pt")
        if int(state["step"]) != int(last.get("metrics", {}).get("best_val_step", -1)):
            raise SystemExit(f"eval: {best} is at step {int(state['step'])}, but the run's checkpoint records its "
                             f"best validation at step {last.get('metrics', {}).get('best_val_step')}")
        meta["selection"] = {"checkpoint": "best.pt", "val_fm": state["metrics"].get("val_fm"),
                             "val_nn": state["metrics"].get("val_nn"), "trained_to": int(last["step"]),
                             "train_seconds_total": trained_seconds(last)}
    # with a flipped truth (.sym.vts, FAUST_r): also the symmetry-aware errors, which tell a
    # left-right swap from a wrong map (reported beside the plain errors, never instead)
    res = evaluate_model(model, store, pairs, progress=progress, meta=meta, symmetric=ds.has_symmetry)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{name}{tag}.json"
    atomic_write(out, lambda fh: fh.write(res.to_json()), mode="w")
    upto = meta["selection"]["trained_to"] if selected else int(state["step"])
    for log, suffix in (("metrics.csv", "metrics.csv"), ("validation.csv", "validation.csv")):
        path = Path(cfg.out_dir) / log
        if path.is_file() and not tag:  # the training curve behind the row, committed beside it
            lines = path.read_text().splitlines()  # up to the evaluated step (training may go on)
            text = "\n".join([lines[0]] + [ln for ln in lines[1:] if int(ln.split(",")[0]) <= upto]) + "\n"
            atomic_write(RESULTS / f"{name}.{suffix}", lambda fh: fh.write(text), mode="w")
    print(name + tag, res.table(), sep="\n")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("command", choices=("list", "train", "eval", "all", "park"))
    p.add_argument("rows", nargs="*")
    p.add_argument("--iterations", type=int)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--limit", type=int, default=0,
                   help="evaluate only the first N test pairs (writes ROW_firstN.json, never over ROW.json)")
    p.add_argument("--on", choices=("SCAPE", "TOSCA_r"), help="evaluate a FAUST_r model on another dataset")
    p.add_argument("--snapshot", type=int, default=0, metavar="STEP",
                   help="evaluate the run's snapshot of this step (writes ROW_stepSTEP.json) instead of its checkpoint")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--warm-start", default="", metavar="SPEC",
                   help="a new run starts from these weights (a checkpoint path or pretrained:NAME; the "
                        "optimiser starts afresh, the step count continues); a resumed run keeps its own")
    a = p.parse_args(argv)
    if a.command == "list":
        for name, (row, over, iters, paper) in ROWS.items():
            ref = f"paper FM/NN {paper}" if paper[0] is not None else "no paper row (a protocol of our own)"
            print(f"{name:28s} {row:26s} {over.get('dataset')} {over['loss']:12s} {ref}")
        return 0
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    for name in a.rows:
        if a.command == "park":
            do_park(name)
        if a.command in ("train", "all"):
            do_train(name, a.iterations, a.threads, not a.no_progress, a.warm_start)
        if a.command in ("eval", "all"):
            if a.on:
                do_eval(name, a.limit, not a.no_progress, split="test", dataset=a.on, tag=f"_on_{a.on}",
                        snapshot=a.snapshot)
            else:
                do_eval(name, a.limit, not a.no_progress, snapshot=a.snapshot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
