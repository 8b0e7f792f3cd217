"""Frozen, validated scan parameters (defaults: the article's experiment)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from workbench.errors import ParameterError


@dataclass(frozen=True)
class ScanParams:
    """Scanner and method parameters; lengths in mm, angles in degrees, rate in Hz.

    theta_t_deg: direction-angle threshold (facet normal vs scanner axis).
    scan_width_mm: laser line width w at the best distance.
    depth_of_field_mm: h, the measuring window centred on the best distance.
    standoff_mm: H, the best distance from the laser source to the reference plane.
    step_mm: spacing of profiles (viewpoints) along a scan line.
    rate_hz: profile rate; the scan speed is step_mm * rate_hz.
    scan_all: keep facets that face the fixture (normal z < -sin 10 deg).
    clearance_mm: approach/retract distance behind the first/last viewpoint, and the
        height above the part's top used for transit moves.
    min_region_mm2: regions smaller than this area are not scanned (0: every region).
    skip_facets: the input file's facet indices (``Part.source_facet``) whose regions are not scanned.
    only_facets: when not empty, only the regions holding one of these input facets are scanned.
    scanner_housing: the scanner's housing box the planner keeps off the part, as 9 numbers: edge
        lengths x, y, z (mm), then its centre x, y, z (mm) and rx, ry, rz (deg, fixed axes) in the
        scanner frame (a cell file's ``scanner.housing``); then optionally the cell's clearance (mm) and
        its tool shapes (:meth:`workbench.plan.housing.ScannerHousing.as_numbers`); empty: the shipped
        scanner's.
    """

    theta_t_deg: float = 30.0
    scan_width_mm: float = 100.0
    depth_of_field_mm: float = 100.0
    standoff_mm: float = 240.0
    step_mm: float = 1.0
    rate_hz: float = 200.0
    scan_all: bool = False
    clearance_mm: float = 50.0
    min_region_mm2: float = 0.0
    skip_facets: tuple[int, ...] = ()
    only_facets: tuple[int, ...] = ()
    scanner_housing: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", float):
                if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                    raise ParameterError(f"{f.name} must be a finite number, got {value!r}")
                object.__setattr__(self, f.name, float(value))
        for name in ("skip_facets", "only_facets"):
            object.__setattr__(self, name, _facet_tuple(name, getattr(self, name)))
        object.__setattr__(self, "scanner_housing", _housing_tuple(self.scanner_housing))
        checks = [
            (0.0 < self.theta_t_deg < 90.0, f"theta_T must be between 0 and 90 degrees (exclusive), got {self.theta_t_deg:g}"),
            (self.scan_width_mm > 0.0, f"scan width must be > 0 mm, got {self.scan_width_mm:g}"),
            (self.depth_of_field_mm > 0.0, f"depth of field must be > 0 mm, got {self.depth_of_field_mm:g}"),
            (self.standoff_mm > 0.0, f"best distance (standoff) must be > 0 mm, got {self.standoff_mm:g}"),
            (self.step_mm > 0.0, f"scan step must be > 0 mm, got {self.step_mm:g}"),
            (self.rate_hz > 0.0, f"profile rate must be > 0 Hz, got {self.rate_hz:g}"),
            (self.clearance_mm >= 0.0, f"clearance must be >= 0 mm, got {self.clearance_mm:g}"),
            (self.min_region_mm2 >= 0.0, f"minimum region area must be >= 0 mm^2, got {self.min_region_mm2:g}"),
        ]
        for ok, message in checks:
            if not ok:
                raise ParameterError(message)
        if self.depth_of_field_mm >= 2.0 * self.standoff_mm:
            raise ParameterError(
                f"depth of field {self.depth_of_field_mm:g} mm must be less than twice the best distance "
                f"{self.standoff_mm:g} mm (the near edge of the window would be at or behind the scanner)"
            )
        if self.step_mm > self.scan_width_mm:
            raise ParameterError(
                f"scan step {self.step_mm:g} mm is larger than the scan width {self.scan_width_mm:g} mm: "
                "profiles would leave gaps along the line; use a step of a few mm at most"
            )

    def as_dict(self) -> dict:
        """The parameters as a plain dict (field name: value; facet choices as lists)."""
        d = asdict(self)
        d["skip_facets"], d["only_facets"] = list(self.skip_facets), list(self.only_facets)
        d["scanner_housing"] = list(self.scanner_housing)
        return d

    @property
    def scan_speed_mm_s(self) -> float:
        """Scanner speed along a line: one profile every step."""
        return self.step_mm * self.rate_hz

    @property
    def theta_t_rad(self) -> float:
        """The direction-angle threshold theta_T in radians."""
        return math.radians(self.theta_t_deg)


def _housing_tuple(value: object) -> tuple[float, ...]:
    """The housing's numbers as floats (or ``()``), with a message that says what is wrong: 9 (the
    box), or 10 + 10 per tool shape (the clearance, then kind, size, centre of each)."""
    try:
        numbers = tuple(float(v) for v in (value or ()))  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ParameterError(f"scanner_housing must be 9 numbers (size x y z, centre x y z mm, rx ry rz deg), "
                             f"got {value!r}") from None
    n = len(numbers)
    shapes_ok = all(numbers[k] in (0.0, 1.0) and min(numbers[k + 1:k + 3]) > 0.0 for k in range(10, n, 10))
    if numbers and (not (n == 9 or (n >= 10 and n % 10 == 0)) or not all(math.isfinite(v) for v in numbers)
                    or min(numbers[:3]) <= 0.0 or (n > 9 and (numbers[9] < 0.0 or not shapes_ok))):  # fmt: skip
        raise ParameterError(f"scanner_housing must be empty (the shipped scanner) or 9 finite numbers with "
                             f"positive edge lengths first (size x y z, centre x y z mm, rx ry rz deg), then "
                             f"optionally the clearance (mm) and 10 per tool shape (kind 0 box / 1 cylinder, "
                             f"size 3, centre 6), got {value!r}")
    return numbers


def _facet_tuple(name: str, value: object) -> tuple[int, ...]:
    """``value`` (any iterable of facet indices) as a sorted tuple of unique ints >= 0."""
    try:
        items = [int(v) for v in value]  # type: ignore[union-attr]
        if any(isinstance(v, bool) or float(v) != int(v) for v in value):  # type: ignore[union-attr]
            raise ValueError
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a list of facet indices (whole numbers), got {value!r}") from None
    if any(v < 0 for v in items):
        raise ParameterError(f"{name} must hold facet indices >= 0, got {min(items)}")
    return tuple(sorted(set(items)))
