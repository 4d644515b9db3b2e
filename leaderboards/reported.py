"""Numbers the source paper reports (its Table 1, "Comparison of our method with HOI-Diff and
CHOIS across quantitative metrics"). They were measured by the paper's authors on their own
prompts and are shown beside our measurements, never mixed with them."""

from __future__ import annotations

from dataclasses import dataclass

SOURCE = "ZeroHOI paper, Table 1 (reported, not measured here)"


@dataclass(frozen=True)
class ReportedRow:
    method: str
    values: dict[str, float]


REPORTED_ROWS = (
    ReportedRow("HOI-Diff", {"FS": 3.50, "IV": 0.40, "CP": 78.4}),
    ReportedRow("CHOIS", {"FS": 5.23, "IV": 0.85, "CP": 96.6}),
    ReportedRow("ZeroHOI (w/o physics tracking)", {"FS": 1.87, "IV": 0.35, "CP": 89.3}),
    ReportedRow("ZeroHOI", {"FS": 1.12, "IV": 0.15, "CP": 98.6}),
)
REPORTED_METRICS = ("FS", "IV", "CP")
REPORTED_HIGHER_IS_BETTER = {"FS": False, "IV": False, "CP": True}
