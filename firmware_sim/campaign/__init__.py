"""Campaigns: many seeded runs across scenarios, control modes, seeds and parameter sweeps.

Owns `slidequad-campaign`: the campaign file, the runs it expands to, their execution on local
cores or a Ray cluster, the resumable journal and results table, and the statistical report.

May import: `firmware_sim.paper` (the paper's studies), the rest of `firmware_sim`, `slidequad_fc`
and `gcs_scripts` (a `slidequad-gcs test` scenario's file format). Nothing imports it.
"""
