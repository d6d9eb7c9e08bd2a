"""The paper's simulation studies (waypoints, figure-eight), flown through the firmware in lockstep.

Owns `slidequad-paper`: the scenarios, their columnar flight record, the metrics and the figures.

May import: everything else in `firmware_sim` (it runs `sitl.Sitl`) and `slidequad_fc`.
"""
