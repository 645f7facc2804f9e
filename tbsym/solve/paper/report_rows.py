"""The report's rows and sections: one number or trend of the paper beside the toolkit's, with its verdict."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from tbsym.solve.paper.report_studies import Study

MATCHES, DIFFERS, HOLDS, FAILS, MISSING = "matches", "differs", "holds", "does not hold", "not computed"


@dataclass
class Row:
    """One number or trend: what the paper says, what the toolkit gives, the verdict, a note;
    ``values`` the raw numbers (for JSON)."""

    quantity: str
    paper: str
    toolkit: str
    verdict: str
    note: str = ""
    values: dict = field(default_factory=dict)


@dataclass
class Section:
    """A group of rows from one study; ``figures`` (caption, path) pairs."""

    title: str
    kind: str
    study: Study | None
    rows: list[Row]
    figures: list[tuple[str, Path]] = field(default_factory=list)
    rule: str = ""


def label_ve(ve: float) -> str:
    return "∞" if math.isinf(ve) else f"{ve:g}"
