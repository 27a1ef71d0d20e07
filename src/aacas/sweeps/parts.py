"""A sweep's result before it is an xarray Dataset: numpy arrays and attributes.

:func:`aacas.sweeps.sweep.run_sweeps` makes the parts where the sweep runs and
assembles them into the Dataset (:meth:`DatasetParts.dataset`). The parts need
neither xarray nor the engine and pickle cheaply, so a process that has only
simulated (``aacas reproduce``) can hand them to another that writes the
outputs, and import xarray only there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from aacas.core.schema import AGENT_DIM, VARIABLES, Outcome, variable_attrs

if TYPE_CHECKING:
    import xarray as xr

#: The per-agent result variable (dims: the sweep's, then ``agent``).
PER_AGENT = "agent_min_separation"

#: One labelled array: its dims, values and attributes.
Labelled = tuple[tuple[str, ...], np.ndarray, dict[str, Any]]


@dataclass
class DatasetParts:
    """The coordinates, variables and attributes of a sweep's Dataset, in their order.

    Attributes:
        coords: coordinate name -> (dims, values, attributes).
        attrs: the Dataset's attributes.
        variables: result variable name -> (dims, values); their attributes are the
            schema's (:func:`describe`).
        per_agent: the per-agent variable's (dims, values) and the ``agent`` labels,
            when it is there.
    """

    coords: dict[str, Labelled]
    attrs: dict[str, Any]
    variables: dict[str, tuple[tuple[str, ...], np.ndarray]] = field(default_factory=dict)
    per_agent: tuple[tuple[str, ...], np.ndarray, np.ndarray] | None = None

    def dataset(self) -> xr.Dataset:
        """The Dataset: coordinates, attributes, variables, ``collided`` and the agent dim."""
        import xarray as xr

        coords = {
            name: xr.DataArray(values, dims=list(dims), attrs=attrs)
            for name, (dims, values, attrs) in self.coords.items()
        }
        ds = xr.Dataset(coords=coords)
        ds.attrs.update(self.attrs)
        if not self.variables:
            return ds
        for name, (dims, values) in self.variables.items():
            ds[name] = (dims, values)
        ds["collided"] = ds["outcome"] == int(Outcome.COLLISION)
        if self.per_agent is not None:
            dims, values, names = self.per_agent
            ds[PER_AGENT] = (dims, values)
            ds = ds.assign_coords({AGENT_DIM: names})
        describe(ds)
        return ds

    def values(self, name: str) -> np.ndarray:
        """A result variable's values (``collided`` from ``outcome``), without xarray."""
        if name == "collided":
            return np.asarray(self.variables["outcome"][1] == int(Outcome.COLLISION))
        return self.variables[name][1]

    def dims(self, name: str) -> tuple[str, ...]:
        """A result variable's dims (``collided``'s are ``outcome``'s)."""
        return self.variables["outcome" if name == "collided" else name][0]


def describe(ds: xr.Dataset) -> None:
    """Set the result variables' CF attributes (long names, units, flags)."""
    for name in VARIABLES:
        if name in ds:
            ds[name].attrs.update(variable_attrs(name))


__all__ = ["PER_AGENT", "DatasetParts", "describe"]
