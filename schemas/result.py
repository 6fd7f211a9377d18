"""The plan result: what ``pcg plan`` prints and ``GET /v1/jobs/{id}/plan`` returns."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Limb = Annotated[int, Field(ge=1, le=3)]
WallNumber = Annotated[int, Field(ge=1)]
Interval = tuple[float, float]


class PlanStep(BaseModel):
    """One 3-limb posture of the gait; limbs and walls are numbered from 1."""

    model_config = ConfigDict(extra="forbid")

    footholds: tuple[float, float, float] = Field(description="s of each limb.")
    points: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = Field(
        description="The footholds in the plane, [x, y] per limb."
    )
    walls: tuple[WallNumber, WallNumber, WallNumber] = Field(description="Wall of each limb.")
    moved_limb: Limb | None = Field(
        description="The limb placed to reach this posture (null for the start posture)."
    )
    segments: tuple[Interval, Interval, Interval] = Field(
        description="Per limb the [lo, hi] interval in s within which its footpad may lie; "
        "every posture in the box of the three is feasible."
    )


class PlanStats(BaseModel):
    """Sizes and timings of the pipeline's stages; the planner may add fields."""

    model_config = ConfigDict(extra="allow")

    cells: int = Field(ge=0, description="Non-empty cells of contact c-space.")
    convex_sets: int = Field(default=0, ge=0, description="Non-empty gait-feasible convex sets.")
    cubes: int = Field(ge=0, description="Maximal cubes placed in the convex sets.")
    subcubes: int = Field(ge=0, description="Sub-cubes of the partition.")
    graph_nodes: int = Field(ge=0)
    graph_edges: int = Field(ge=0)
    seconds: dict[str, float] = Field(description="Wall-clock seconds per stage.")
    mode: str = Field(default="", description="How the cubes per cell were chosen.")
    detail: dict[str, Any] = Field(default_factory=dict, description="Stage-specific details.")


class Certificate(BaseModel):
    """With status found: a proven lower bound on the exchanges of every gait."""

    model_config = ConfigDict(extra="forbid")

    lower_bound: int = Field(
        ge=0, description="No gait of the model has fewer exchanges (proven by the outer cover)."
    )
    optimal: bool = Field(description="The gait's exchanges equal the lower bound.")
    resolution: float = Field(ge=0, description="Cell size of the outer cover that proved it.")


class Proof(BaseModel):
    """With status no_path: why no gait exists."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["disconnected"] = Field(
        description="The outer cover of the feasible postures disconnects start from target."
    )
    resolution: float = Field(gt=0, description="Cell size of that outer cover.")
    boxes: int = Field(ge=0, description="Boxes in that outer cover.")
    reached_walls: list[WallNumber] = Field(
        description="Walls touched by the cover's region reachable from the start: the design "
        "is blocked where this region ends."
    )


class Undecided(BaseModel):
    """With status undecided: neither a gait nor a proof was found within the budget."""

    model_config = ConfigDict(extra="forbid")

    reason: Literal[
        "time_budget",
        "box_budget",
        "state_limit",
        "solver_failure",
        "cubes",
        "tolerance",
        "certify_off",
    ] = Field(description="The budget that ran out, or what failed.")
    lower_bound: int | None = Field(
        ge=0, description="The best proven lower bound on the exchanges, null if none."
    )
    message: str = Field(description="What happened and what a larger budget would do.")


class Diagnosis(BaseModel):
    """With status no_path or undecided: how far the planner's reachable postures got."""

    model_config = ConfigDict(extra="allow")

    reached_walls: list[WallNumber]
    never_reached_walls: list[WallNumber]
    target_walls_not_reached: list[WallNumber]
    closest_distance: float | None
    closest_posture: list[float | None]
    finer_may_help: bool = Field(description="A finer approximation or larger budget may help.")
    message: str


class PlanResult(BaseModel):
    """A gait with the fewest foothold exchanges (relative to the cubes) and its proven lower
    bound; or a proof that no gait exists; or an honest "undecided"."""

    model_config = ConfigDict(extra="forbid")

    status: Literal["found", "no_path", "undecided"]
    exchanges: int | None = Field(
        ge=0, description="Number of steps - 1; null when there is no path."
    )
    steps: list[PlanStep] = Field(
        description="steps[0] is the start posture, the last step the target; empty if no path."
    )
    stats: PlanStats
    diagnosis: Diagnosis | None = Field(
        default=None,
        description="With status no_path or undecided: why the search did not reach the target.",
    )
    certificate: Certificate | None = Field(
        default=None, description="With status found (unless certify is off): the lower bound."
    )
    proof: Proof | None = Field(default=None, description="With status no_path: the proof.")
    undecided: Undecided | None = Field(
        default=None, description="With status undecided: the reason."
    )
