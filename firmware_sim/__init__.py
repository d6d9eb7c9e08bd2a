"""The runtime around the flight code: the simulated board, its world, its radio and the applications.

Rooms, from the top (each may import only the rooms below it; `tests/test_architecture.py` checks):

- the applications, at the top of this package: `sitl_cli` (`slidequad-sitl`), `swarm` (`--count N`),
  `sitl` (one vehicle wired together), with `emulator_params`, `kernels`, `compile_notice`,
  `forked_process` and `cli_args` beside them; `paper/` (`slidequad-paper`, the paper's studies);
- `mavlink/` (the vehicle's MAVLink side) and `logs/` (tlog, truth log);
- `runtime/` (clock, scheduler, bus, pacing, plant runner, the firmware's task table, state file);
- `sim/` (the simulated world: plant, sensors, battery, truth feed, HAL).

Every room may import the flight code (`slidequad_fc`); none imports the ground station (`gcs_scripts`)
or the campaign runner (`slidequad_campaign`), which stands above both.
"""
