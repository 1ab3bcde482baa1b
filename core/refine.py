"""The interface of a refinement strategy.

A strategy looks at one spurious counterexample and names leaves to split. The
loop applies the plan in order (each named leaf must be a leaf when its turn
comes, so a plan may split a leaf and then some of its children). A strategy
may also declare the counterexample real (``real=True``) when it can prove that
no refinement will ever free the hit, for example a leaf SOLID down to Max-res.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .abstraction import Abstraction, Leaf
from .counterexample import Counterexample
from .geometry import Stencil


@dataclass
class RefineContext:
    abstraction: Abstraction
    counterexample: Counterexample
    stencil: Stencil
    #: the model tests spheres exactly (per-row lists): "touches" means the exact test, not the probes
    exact: bool = False

    def touched_solid_leaves(self, pose: int | None = None) -> list[Leaf]:
        """SOLID leaves the sphere touches at ``pose`` (default: the violating pose)."""
        p = self.counterexample.pose if pose is None else pose
        if self.exact:
            from .touched import solid_leaves_at
            return solid_leaves_at(self.stencil, self.abstraction, p)
        vox = self.stencil.touched(p)
        return [leaf for leaf in self.abstraction.leaves_of(vox) if self.abstraction.value(leaf)]

    def touched_voxels(self, pose: int | None = None) -> np.ndarray:
        """(n, 3) Max-res voxels the sphere touches at ``pose`` (default: the violating pose)."""
        p = self.counterexample.pose if pose is None else pose
        if self.exact:
            from .touched import voxels_at
            return voxels_at(self.stencil, p)
        return self.stencil.touched(p)


@dataclass
class RefinePlan:
    leaves: list[Leaf] = field(default_factory=list)
    real: bool = False  # the strategy proved the counterexample real: stop UNSAFE
    why: str = ""


class Refiner:
    """Subclass, set ``name``, implement :meth:`plan`, register through ``register_refiners``."""

    name: ClassVar[str]
    description: ClassVar[str] = ""

    def plan(self, ctx: RefineContext) -> RefinePlan:
        raise NotImplementedError
