"""geofmap_learn: the PyTorch add-on (learned features, differentiable fmap layer).

Not implemented yet: this package is reserved for the learning layer (issue
"geofmap_learn"). It imports cleanly and never is imported by :mod:`geofmap`.
"""

__all__: list[str] = []
