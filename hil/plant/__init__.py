"""The emulated world's physics: arm (Eq 2-53), brushless motors, resolvers, hard stops."""

from hil.plant.model import Plant, PlantState

__all__ = ["Plant", "PlantState"]
