"""Campaigns: many seeded runs across scenarios, modes, seeds and parameter sweeps. May import
firmware_sim.paper, firmware_sim.sitl, slidequad_fc and gcs_scripts; nothing imports it."""
