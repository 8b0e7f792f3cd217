"""Every file format the workbench writes: program.csv (:mod:`.csv`), plan.json (:mod:`.report`),
ABB RAPID (:mod:`.rapid`, checked by :mod:`.rapid_check`) and the set of files of a plan (:mod:`.outputs`).

May import the planning core (``workbench.plan``, ``part``, ``frames``, ``params``, ``errors``) and read a
:class:`workbench.robot.program.RobotProgram`; nothing in ``plan`` or ``robot`` imports this package.
"""
