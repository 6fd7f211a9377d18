"""Pydantic models of archive messages; their JSON schemas are generated from these models."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

WallNumber = Annotated[int, Field(ge=1)]
Triple = tuple[float, float, float]


class ProofMessage(BaseModel):
    """The ``/pcg/proof`` message: the outer cover's region reachable from the start, whose
    disconnection from the target proves that no gait exists."""

    model_config = ConfigDict(extra="forbid", title="pcg.Proof")

    kind: str = Field(description='Always "disconnected".')
    resolution: float = Field(gt=0, description="Largest cell length of the outer cover.")
    boxes: int = Field(ge=0, description="Boxes in the whole outer cover.")
    reached_walls: list[WallNumber] = Field(
        description="Walls the reachable region touches; the design is blocked past them."
    )
    never_reached_walls: list[WallNumber]
    reached_boxes: int = Field(ge=0, description="Boxes of the reachable region.")
    lower: list[Triple] = Field(description="Lower corners (s) of the region's boxes listed.")
    upper: list[Triple] = Field(description="Upper corners (s) of the region's boxes listed.")
    walls: list[tuple[WallNumber, WallNumber, WallNumber]] = Field(
        description="Wall of each limb for each box listed."
    )
    truncated: bool = Field(description="Only the first boxes of the region are listed.")
