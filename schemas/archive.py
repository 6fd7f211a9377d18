"""Pydantic models of the archive's JSON messages, one per ``/pcg/*`` topic.

They are the one description of what :mod:`service.archive.tables` and
:mod:`service.archive.writer` write: the JSON schemas stored in every archive
(``service.archive.schemas.JSON_SCHEMAS``) are generated from them. ``/pcg/request`` is
:class:`schemas.request.PlanRequest` itself. Walls and limbs are numbered from 1; sub-cube graph
nodes -1 and -2 are the start S and the target T; lengths and s are in the request's unit.

Tables (cubes, graph nodes and edges) come column by column: entry i of every column of a block
is table row ``first + i``.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field
from pydantic.json_schema import JsonDict, SkipJsonSchema

from schemas.result import PlanStep

WallNumber = Annotated[int, Field(ge=1)]
Limb = Annotated[int, Field(ge=1, le=3)]
Triple = tuple[float, float, float]
Walls3 = tuple[WallNumber, WallNumber, WallNumber]
Count = Annotated[int, Field(ge=0)]

_FORBID = ConfigDict(extra="forbid")


def _no_default(schema: JsonDict) -> None:
    # An optional field is left out of the message, never null: its schema has no default.
    schema.pop("default", None)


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


# --- /pcg/cells -------------------------------------------------------------------------------


class ConvexSet(BaseModel):
    """One gait-feasible convex set of a cell."""

    model_config = _FORBID

    set: Count = Field(description="0-based index of the convex set (cubes refer to it).")
    orientation: Limb = Field(
        description="The limb shared by both equilibria: it cannot be lifted (the set's "
        "orientation vector)."
    )
    A: list[Triple] = Field(description="Rows of the linear constraints A s <= b (friction).")
    b: list[float] = Field(description="Right-hand sides of A s <= b.")
    reach_radius: float = Field(gt=0, description="The robot radius R.")


class CellMessage(BaseModel):
    """One non-empty cell I_i x I_j x I_k of contact c-space with its gait-feasible convex
    sets. A posture s lies in a set iff lower <= s <= upper, A s <= b, and its three footholds
    fit in a disc of radius reach_radius."""

    model_config = ConfigDict(extra="forbid", title="pcg.Cell")

    index: Count = Field(description="0-based cell number.")
    walls: Walls3 = Field(description="Wall of limbs 1, 2, 3.")
    lower: Triple = Field(description="Lower cell bound in s per limb.")
    upper: Triple = Field(description="Upper cell bound in s per limb.")
    sets: list[ConvexSet] = Field(min_length=1)


# --- tables: /pcg/cubes and /pcg/subcube_graph ------------------------------------------------


class _Block(BaseModel):
    """A block of table rows, column by column."""

    model_config = _FORBID

    first: Count = Field(description="0-based index of the block's first row.")
    count: Count = Field(description="Rows in this block (the length of each column).")


class _BoxBlock(_Block):
    """A block of boxes in contact c-space."""

    lower: list[Triple] = Field(description="Lower corner (s1, s2, s3) of each box.")
    upper: list[Triple] = Field(description="Upper corner (s1, s2, s3) of each box.")
    orientation: list[Annotated[int, Field(ge=0, le=3)]] = Field(
        description="The limb that cannot be lifted (the orientation vector); 0 when there is "
        "none (a box in several sets, or a start/target state)."
    )
    liftable: list[tuple[bool, bool, bool]] = Field(
        description="Per limb: may it be lifted from (or placed into) every posture of the box."
    )


class CubeBlock(_BoxBlock):
    """A block of maximal cubes."""

    set: list[Annotated[int, Field(ge=-1)]] = Field(
        description="Owning convex set (the set field of /pcg/cells); -1 when the planner does "
        "not number its boxes by set (see note)."
    )
    cell: list[Walls3] = Field(description="Walls of the owning cell.")


class CubeBatch(BaseModel):
    """A block of the maximal cubes (axis-aligned boxes in contact c-space) inside the convex
    sets. Cube first + i has corners lower[i], upper[i]."""

    model_config = ConfigDict(extra="forbid", title="pcg.CubeBatch")

    part: Count = Field(description="0-based index of this part.")
    parts: int = Field(
        ge=1, description="Number of parts the cube table is split into (each under 1 MiB)."
    )
    total: Count = Field(description="Number of cubes in all parts.")
    note: str | SkipJsonSchema[None] = Field(
        default=None, description="Why set is -1, when it is.", json_schema_extra=_no_default
    )
    cubes: CubeBlock


class NodeBlock(_BoxBlock):
    """A block of sub-cubes (graph nodes)."""

    cube: list[Annotated[int, Field(ge=-1)]] = Field(
        description="Parent cube (index into /pcg/cubes); -1 for none."
    )


class EdgeBlock(_Block):
    """A block of edges: an edge lifts one limb and places it again."""

    a: list[Annotated[int, Field(ge=-2)]] = Field(description="First node.")
    b: list[Annotated[int, Field(ge=-2)]] = Field(description="Second node.")
    limb: list[Limb] = Field(description="The limb lifted and placed again.")


class PlannerCounts(BaseModel):
    """The plan's stats: graph_nodes may count S and T, or only the states the search
    reached."""

    model_config = _FORBID

    subcubes: Count
    graph_nodes: Count
    graph_edges: Count


class StartTerminal(BaseModel):
    """The start S: a posture, not a sub-cube."""

    model_config = _FORBID

    node: Literal[-1]
    posture: Triple


class TargetTerminal(BaseModel):
    """The target T: a posture, not a sub-cube."""

    model_config = _FORBID

    node: Literal[-2]
    posture: Triple


class Terminals(BaseModel):
    """The start S (node -1) and the target T (node -2)."""

    model_config = _FORBID

    S: StartTerminal
    T: TargetTerminal


class SubcubeGraphPart(BaseModel):
    """One part of the sub-cube graph the search used: a block of nodes (sub-cubes) or of edges.
    Parts come nodes first, then edges; the other block of a part is empty. Node -1 is S, -2
    T."""

    model_config = ConfigDict(extra="forbid", title="pcg.SubcubeGraphPart")

    part: Count = Field(description="0-based index of this part.")
    parts: int = Field(
        ge=1, description="Number of parts the graph is split into (each under 1 MiB)."
    )
    implicit: bool = Field(
        description="The search explored the graph lazily: nodes and edges are those it "
        "created, not the whole arrangement."
    )
    note: str | SkipJsonSchema[None] = Field(
        default=None,
        description="Without a graph, or for an implicit graph: what the tables hold.",
        json_schema_extra=_no_default,
    )
    total_nodes: Count
    total_edges: Count
    planner_counts: PlannerCounts | SkipJsonSchema[None] = Field(
        default=None, json_schema_extra=_no_default
    )
    terminals: Terminals
    nodes: NodeBlock
    edges: EdgeBlock


# --- /pcg/gait --------------------------------------------------------------------------------


class GaitStep(PlanStep):
    """One 3-limb posture of the plan, logged at t = index seconds: ``result.steps[index]``
    plus ``index`` and ``step_count``."""

    model_config = ConfigDict(extra="forbid", title="pcg.GaitStep")

    index: Count = Field(description="0 = the start posture, step_count - 1 = the target.")
    step_count: int = Field(ge=1, description="Steps in the plan.")
