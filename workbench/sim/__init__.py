"""Closing the loop in software: simulated line scanning, point-cloud assembly (eq. 25), coverage,
gap filling, deviation from CAD, hand-eye calibration (eqs. 8-13) and part location (eq. 24).

May import export (it reads plan folders through :mod:`workbench.export.plan_folder`), robot,
catalog, plan and below; never ui, bench or cli.

Modules (import the one you need; nothing heavy is imported here):

- :mod:`workbench.sim.scanner`: the simulated 2-D laser line scanner (embree ray casting).
- :mod:`workbench.sim.assemble`: profiles -> point cloud in the robot base frame by forward
  kinematics of the program's joints; PLY / CSV cloud input and output.
- :mod:`workbench.sim.coverage`: the measured area fraction and the unmeasured facets with reasons.
- :mod:`workbench.sim.gaps`: extra short lines for unmeasured areas (``fill_gaps``).
- :mod:`workbench.sim.deviation`: ICP alignment of a cloud to the part and signed deviations.
- :mod:`workbench.sim.handeye`: hand-eye calibration from scans of fixed points.
- :mod:`workbench.sim.locate`: the part's placement from measured corners.
- :mod:`workbench.sim.table`: the CSV tables of measured points both read.
- :mod:`workbench.sim.motion`: the exported program run in time (lines with run-in and run-out at
  constant speed, jerk-limited or trapezoidal ramps, speed override, joint moves between lines).
- :mod:`workbench.sim.timed`: the scanner's gate-mode profile stream with a trigger lag, the 4 ms
  robot pose log, the cloud from profile stamps and the log, the lag calibration (CAD or both ways).
- :mod:`workbench.sim.commands`: ``workbench simulate | compare | calibrate | locate``.

The simulator's benchmark is :mod:`workbench.bench.simulator`.
"""
