"""Campaigns (`slidequad-campaign`): many seeded runs across scenarios, control modes, seeds and sweeps.

An application of its own, above both the emulator and the ground station: it flies the paper's
studies through `firmware_sim.paper` and a `slidequad-gcs test` scenario as two processes, reading
the scenario's file as the ground station does. Owns the campaign file, the runs it expands to,
their execution on local cores or a Ray cluster, the resumable journal and results table, and the
statistical report.

May import: `firmware_sim`, `gcs_scripts` and `slidequad_fc`. Nothing imports it
(`tests/test_architecture.py` checks).
"""
