"""geofmap_learn: learned features for deep functional maps (PyTorch add-on of geofmap).

Modules, by layer (each imports only from the layers below, and from :mod:`geofmap`):

- :mod:`geofmap_learn.operators`: per-shape torch operators (mass, eigenpairs, tangent
  gradients) computed by the core and cached on disk; padding for batches.
- :mod:`geofmap_learn.models`: DiffusionNet, DGCNN, DeltaConv, and the as-smooth-as-possible wrapper
  :class:`~geofmap_learn.models.Smoothed` of Attaiki & Ovsjanikov (CVPR 2023).
- :mod:`geofmap_learn.functional`: the differentiable fmap layer, soft maps, the proper
  fmap ``Phi2^+ Pi21 Phi1`` and the losses; :mod:`geofmap_learn.modules` wraps them.
- :mod:`geofmap_learn.config`, :mod:`geofmap_learn.training`,
  :mod:`geofmap_learn.evaluate`, :mod:`geofmap_learn.pretrained`: training with
  checkpoints and resume, evaluation (FM and NN errors, diagnostics), shipped models.
- :mod:`geofmap_learn.cli`: ``geofmap-learn train | evaluate | features | pretrained``.

Conventions are the core's: ``fmap_12`` is ``(k2, k1)``, a soft map ``pi_21`` is
``(n2, n1)``.
"""

__all__ = ["operators", "models", "functional", "modules", "config", "training", "evaluate", "pretrained"]
