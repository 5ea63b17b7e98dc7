"""Fidelity profiles: the paper's text or the paper's code (2D-VSR-Sim v1.9.x), in one name.

The paper describes its method in words; its figures were made with 2D-VSR-Sim, whose code
differs from the words in six places (docs/simulator.md §8), and it solves the voxels' springs
as dyn4j's soft joints at 1/60 s, whose numerical damping shapes its gaits (docs/simulator.md
§2; the text names no solver). Each difference is a switch of the
simulator (:class:`~vsr_sim_pkg.world.SimOptions`) or of the pruned networks
(:class:`vsr_controller_pkg.pruning.PrunableMLP`); a profile sets all of them at once, so that a
run is "as described" or "as 2D-VSR-Sim ran it" and never a mix nobody meant:

============================  ========================  ===================================
switch                        ``described``             ``2d-vsr-sim``
============================  ========================  ===================================
vision rays                   ±45°, ±22.5°, 0°          ±36°, ±18°, 0°
touch reading                 0/1 at this step          mean over the last 0.25 s
MLP inputs                    as read                   through tanh first
pruned per partition          ⌊|h|·ρ⌋                   round(|h|·ρ)
re-pruning after t_p          none (once, at t_p)       before every step, cumulatively
signal-variance compensation  mean signal into bias     none (2D-VSR-Sim's adds 0)
voxel springs                 explicit, 2 substeps      dyn4j's soft joints, h = 1/60 s
============================  ========================  ===================================

Both zero a pruned bias (2D-VSR-Sim's ``k != 0`` guard). The profile is recorded wherever a run
is: genome files, run configurations, bag metadata and the nodes' ``fidelity`` parameter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vsr_sim_pkg.errors import VsrInputError

if TYPE_CHECKING:  # the simulator is imported on use: the CLI reads the profile names at start
    from vsr_sim_pkg.world import SimOptions

__all__ = ["BODY_MODELS", "DEFAULT", "FIDELITIES", "PROFILES", "SPRING_MODELS", "Fidelity",
           "fidelity"]  # fmt: skip

#: How the voxels' springs can be solved (:data:`vsr_sim_pkg.world.SPRINGS`; named here, where
#: the CLI reads them without loading the simulator).
SPRING_MODELS = ("explicit", "soft", "dyn4j")
#: How the corner squares are bodies (:data:`vsr_sim_pkg.world.BODIES`, named here for the CLI
#: too): the welded squares of a grid vertex as one rigid body, or every square its own body as
#: in 2D-VSR-Sim, solved in dyn4j's island order (soft springs only). Not a profile's switch.
BODY_MODELS = ("vertices", "squares")


@dataclass(frozen=True)
class Fidelity:
    """One profile: the value of every switch where the paper's code and text differ."""

    name: str
    vision_angles: str
    touch_window_s: float
    tanh_inputs: bool
    rounding: str
    reprune_every_step: bool
    compensate_variance: bool
    springs: str

    def sim_options(
        self, substeps: int | None = None, springs: str | None = None, **numerical: Any
    ) -> SimOptions:
        """The simulator's options under this profile (``substeps`` None: the springs' default
        step; ``springs`` None: the profile's)."""
        from vsr_sim_pkg.world import SimOptions

        numerical["springs"] = self.springs if springs is None else springs
        return SimOptions(vision_angles=self.vision_angles, touch_window_s=self.touch_window_s,
                          substeps=substeps, **numerical)  # fmt: skip

    def network_options(self) -> dict[str, Any]:
        """The keyword switches of the controllers' networks
        (:func:`vsr_controller_pkg.controllers.build_controller`)."""
        return {
            "tanh_inputs": self.tanh_inputs,
            "rounding": self.rounding,
            "reprune_every_step": self.reprune_every_step,
            "compensate_variance": self.compensate_variance,
        }


PROFILES: dict[str, Fidelity] = {
    "described": Fidelity("described", "paper", 0.0, False, "floor", False, True, "explicit"),
    "2d-vsr-sim": Fidelity("2d-vsr-sim", "2d-vsr-sim", 0.25, True, "round", True, False, "soft"),
}
#: The profile names, in the order ``--help`` lists them.
FIDELITIES = tuple(PROFILES)
#: The profile of single runs (``vsr simulate``, ``vsr evolve``, the nodes) unless told.
DEFAULT = "described"


def fidelity(name: str | Fidelity | None = None) -> Fidelity:
    """The profile called ``name`` (None: :data:`DEFAULT`); a clear error for any other name."""
    if isinstance(name, Fidelity):
        return name
    if name is None:
        name = DEFAULT
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise VsrInputError(
            f"unknown fidelity {name!r}: allowed are {', '.join(FIDELITIES)} (described: the "
            "paper's text; 2d-vsr-sim: the paper's code)"
        ) from None
