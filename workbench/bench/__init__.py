"""``workbench bench``: every benchmark in one place, one module per subject.

- :mod:`workbench.bench.common`: medians, machine facts, formats, the goal mark, exponents, memory,
  real meshes.
- :mod:`workbench.bench.planning`: planning time per part and stage, re-plans, scaling with facets.
- :mod:`workbench.bench.methods`: the article against the alternative planners (table, plots).
- :mod:`workbench.bench.robustness`: the planners on moved and jittered copies (median and spread).
- :mod:`workbench.bench.simulator`: ray casting, programs simulated, hand-eye error.
- :mod:`workbench.bench.robot`, :mod:`workbench.bench.browser`: the robot stages, the browser latency.
- :mod:`workbench.bench.ik`: IK poses/s (closed form against DLS), collision checks/s, the robot
  stages at the default and a partly reachable placement.
- :mod:`workbench.bench.machined`: every planner on the machined parts with simulated coverage (rows).
- :mod:`workbench.bench.report`: runs the sections and writes docs/benchmarks.md.

May import every package below it (catalog, plan, robot, export, sim, and ui for the browser
latency); only the CLI imports it. Nothing heavy is imported here.
"""

#: The report's sections in order: ``workbench bench --only NAME,...`` runs some of them.
SECTIONS = ("planning", "robot", "ik", "safety", "browser", "simulator", "step", "methods", "machined",
            "placement", "ordering", "real", "scaling")
