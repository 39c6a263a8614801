"""The human review stage (render -> people -> render): a local web app and its SQLite state.

``drivemrp review serve DATASET`` opens a dataset folder for review; every decision is an append-only
event in ``<DATASET>/review.sqlite``; ``drivemrp review export`` writes the reviewed dataset in the
same layout, so ``train``, ``predict`` and ``eval`` take it unchanged. No JAX, no torch.
"""
