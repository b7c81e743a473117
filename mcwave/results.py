"""What observables hand to the store and the summary: named quantities with units,
dimensions, standard errors and sample counts, and summary rows for the terminal."""
from dataclasses import dataclass, field

import numpy as np

# The scene has no units of its own: lengths are in the unit of model.dx, loads in the unit
# of load.*. A quantity measured in them has units "1" (UDUNITS knows no arbitrary unit)
# and says which of these it is in `scene_units`.
SCENE_UNITS = ("length", "1/length", "stress", "stress^2", "force/length", "force")


@dataclass
class Quantity:
    """One stored estimate. `units` is a UDUNITS string ("1": a pure number, or a number
    in the scene's own units, named by `scene_units`, one of SCENE_UNITS). `dims` names
    each axis of `data` (the store's dimensions: "depth", "x", ...; () for a scalar, which
    is stored 0-d); a one-dimensional quantity named after its own axis is that axis's
    coordinate. `stderr` has the shape of `data` (or is None for exact quantities such as
    coordinates); `method` says how the error was obtained."""

    data: np.ndarray
    units: str
    description: str
    stderr: np.ndarray | None = None
    n_samples: int | None = None
    method: str = ""
    dims: tuple = None
    scene_units: str = ""

    def __post_init__(self):
        ndim = np.ndim(self.data)
        if self.dims is None and ndim == 0:
            self.dims = ()
        if self.dims is None or len(self.dims) != ndim:
            raise ValueError(f"Quantity {self.description!r}: dims {self.dims!r} do not name its {ndim} axes")
        self.dims = tuple(self.dims)
        if self.scene_units and self.scene_units not in SCENE_UNITS:
            raise ValueError(f"Quantity {self.description!r}: scene_units {self.scene_units!r} not in {SCENE_UNITS}")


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
    """An observable's results: quantities (stored as datasets), attributes and rows.
    `coords` names the quantities that are coordinates without being an axis of their own
    (z beside depth); `tally_dims` names the axes of its tallies after the group axis, by
    tally name (Observable.tally_dims)."""

    name: str
    quantities: dict
    attrs: dict
    rows: list
    coords: tuple = ()
    tally_dims: dict = field(default_factory=dict)
