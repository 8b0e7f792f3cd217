"""The tunables of the robot stages (:class:`RobotOptions`), shared by every part of the stage."""

from __future__ import annotations

from dataclasses import dataclass

from workbench.robot.runin import PATH_ACCEL_MM_S2, PATH_JERK_MM_S3, RUN_MARGIN_MM


@dataclass(frozen=True)
class RobotOptions:
    """Tunables of the robot stages (defaults: the issue's numbers); angles deg, lengths mm, times s."""

    max_jump_deg: float = 10.0  # largest joint step between neighbouring poses of a line
    limit_margin_deg: float = 2.0  # near_limit: some joint within this of a limit
    wrist_singular_deg: float = 5.0  # near_singular (OPW arms): |axis 5| below this
    singular_sigma: float = 0.02  # near_singular (any arm): smallest Jacobian singular value
    ramp_s: float = 0.5  # trapezoid: acceleration = velocity limit / ramp_s
    transit_speed_mm_s: float = 1000.0  # TCP speed cap of transit moves (RAPID vTransit)
    motion_step_mm: float = 4.0  # joint moves: no point of robot or tool moves more between checks
    linear_step_mm: float = 5.0  # linear moves are checked every this much along the line
    standoff_fractions: tuple[float, ...] = (1.0 / 3.0, 2.0 / 3.0, 1.0)
    detour_lifts_mm: tuple[float, ...] = (0.0, 100.0, 250.0, 500.0)  # above the safe height
    occlusion_rays: int = 33  # rays a simulated profile casts for the occlusion check (robot/occlusion.py)
    occlusion_min_seen: float = 0.05  # a line is occluded below this share of profiles seeing their layer (0: off)
    q_home: tuple[float, ...] | None = None  # rad; default the cell's home, else zeros (clipped into the limits)
    # run-in / run-out of the scan lines (workbench.robot.runin): None = the speed ramp + margin, 0 = none
    run_in_mm: float | None = None
    path_accel_mm_s2: float = PATH_ACCEL_MM_S2  # scan lines' path acceleration (the simulator's too)
    path_jerk_mm_s3: float | None = PATH_JERK_MM_S3
    run_margin_mm: float = RUN_MARGIN_MM
    max_run_in_mm: float = 300.0  # a longer ramp (a fast scan) is cut here and the cut reported
