"""The tunables of the robot stages (:class:`RobotOptions`), shared by every part of the stage."""

from __future__ import annotations

from dataclasses import dataclass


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
