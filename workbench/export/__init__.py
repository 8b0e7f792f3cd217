"""Every file format of the workbench: plan.json (:mod:`.report`), program.csv (:mod:`.csv`), RAPID
modules, the zip of downloads, and reading a plan folder back (:mod:`workbench.export.plan_folder`).

May import plan, robot, catalog and below; never sim, ui, bench or cli (sim reads plan folders
through here, so the direction is sim -> export).
"""
