"""What observables hand to the store and the summary: named quantities with units,
standard errors and sample counts, and summary rows for the terminal."""
from dataclasses import dataclass

import numpy as np


@dataclass
class Quantity:
    """One stored estimate. `stderr` has the shape of `data` (or is None for exact
    quantities such as coordinates); `method` says how the error was obtained."""

    data: np.ndarray
    units: str
    description: str
    stderr: np.ndarray | None = None
    n_samples: int | None = None
    method: str = ""


@dataclass
class Row:
    """A line of the summary table: an estimate, its error and what to compare it with."""

    label: str
    value: float
    stderr: float = float("nan")
    reference: float = float("nan")
    note: str = ""
    exact: bool = False      # the reference is the exact expectation of this estimate


@dataclass
class Section:
    """An observable's results: quantities (stored as datasets), attributes and rows."""

    name: str
    quantities: dict
    attrs: dict
    rows: list
