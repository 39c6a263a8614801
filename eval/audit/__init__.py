"""``drivemrp dataset audit``: what a dataset teaches, measured as a model would meet it.

Probes (an ego-motion-only classifier, a small CNN on the pictures), picture statistics and label facts;
:mod:`drivemrp.eval.audit.report` writes ``audit.md`` with its plots.
"""
