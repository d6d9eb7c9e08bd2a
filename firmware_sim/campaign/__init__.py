"""Campaigns: many seeded runs of the paper's and the ground station's scenarios across control modes and parameter
sweeps, gathered into one results table and summarised with confidence intervals and paired comparisons.

May import firmware_sim.paper, firmware_sim.sitl, slidequad_fc and gcs_scripts; nothing imports it.
"""
