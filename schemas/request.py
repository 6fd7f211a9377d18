"""The plan request: the same JSON document for the CLI and for ``POST /v1/jobs``.

Every model forbids unknown fields and every number must be finite, so that a typo or a NaN is
reported with the path of the field instead of being silently ignored.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidatorFunctionWrapHandler,
    field_validator,
)
from pydantic_core import PydanticCustomError

from pcg.bounds import MAX_COORDINATE, MAX_FRICTION, MAX_ROBOT_RADIUS

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A finite JSON number (integer or float); strings, booleans, NaN and infinities are rejected."""

Coordinate = Annotated[
    float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORDINATE, le=MAX_COORDINATE)
]
"""A finite wall coordinate of magnitude at most 1e9 (schemas.limits has every bound)."""

Point = tuple[Coordinate, Coordinate]
"""A point ``[x, y]`` in the plane, in the length unit of the request."""

Posture = tuple[Finite, Finite, Finite]
"""A 3-limb posture ``[s1, s2, s3]``: the arc-length coordinate of each limb's foothold."""

WallNumber = Annotated[int, Field(strict=True, ge=1)]
"""A 1-based wall number (walls are numbered from 1 in the order listed)."""

PostureWalls = tuple[WallNumber, WallNumber, WallNumber]
"""The wall of each limb's foothold ``[w1, w2, w3]`` (1-based)."""

CubesPerCell = Annotated[int, Field(strict=True, gt=0)] | Literal["auto"]

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class Wall(BaseModel):
    """A directed wall segment; the tunnel's free space lies on its left (start -> end)."""

    model_config = _STRICT

    start: Point = Field(description="First end point [x, y].", examples=[[-40, 300]])
    end: Point = Field(description="Second end point [x, y].", examples=[[-40, 0]])


class Tunnel(BaseModel):
    """The walls in the order the arc-length parameter s runs over them (numbered from 1)."""

    model_config = _STRICT

    walls: list[Wall] = Field(min_length=2, description="The walls W1..Wn in order.")


class PlanRequest(BaseModel):
    """A planning problem: tunnel, friction, robot size, start and target postures."""

    model_config = ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        json_schema_extra={
            "examples": [
                {
                    "tunnel": {
                        "walls": [
                            {"start": [-40, 300], "end": [-40, 0]},
                            {"start": [40, 0], "end": [40, 300]},
                        ]
                    },
                    "friction": 0.5,
                    "robot_radius": 60.0,
                    "start": [280, 310, 330],
                    "target": [30, 560, 580],
                    "cubes_per_cell": "auto",
                }
            ]
        },
    )

    tunnel: Tunnel
    friction: Finite = Field(
        gt=0, le=MAX_FRICTION, description="Lower bound on the Coulomb friction coefficient."
    )
    robot_radius: Finite = Field(
        gt=0, le=MAX_ROBOT_RADIUS, description="Length of a fully stretched limb."
    )
    start: Posture = Field(description="Start posture [s1, s2, s3] (arc length of each limb).")
    target: Posture = Field(description="Target posture [s1, s2, s3].")
    start_walls: PostureWalls | None = Field(
        default=None,
        description="Extension: the wall (1-based) each start foothold stands on, for an s at "
        "a vertex shared by two walls; each must hold its limb's s. Default: the later of the "
        "two walls (an s where two walls that do not join meet must name one).",
    )
    target_walls: PostureWalls | None = Field(
        default=None,
        description="Extension: the wall (1-based) each target foothold must be reached on, as "
        "start_walls for the target.",
    )
    cubes_per_cell: CubesPerCell = Field(
        default="auto",
        description='Maximal cubes per convex set (the paper\'s p), or "auto" to let the planner '
        "refine its approximation until it finds a gait or proves there is none.",
    )
    min_segment_fraction: Finite = Field(
        default=0.01,
        gt=0,
        le=0.5,
        description="Extension: smallest footpad tolerance of a moved limb in the automatic "
        "mode, as a fraction of the robot radius.",
    )
    arrangement: Literal["lazy", "full"] = Field(
        default="lazy",
        description='Extension: "lazy" searches the sub-cube graph implicitly; "full" builds '
        "the paper's whole arrangement (slow, bounded by a size limit).",
    )

    certify: Literal["bound", "optimal", "off"] = Field(
        default="bound",
        description='Extension: "bound" attaches a proven lower bound to a gait (refining about '
        "as far as the planner's own work, the same on every run) and tries to prove that no "
        'gait exists when none is found; "optimal" refines until the bound meets the gait or a '
        'limit is hit; "off" skips it (a plan without a gait is then "undecided", never '
        '"no_path").',
    )

    @field_validator("cubes_per_cell", mode="wrap")
    @classmethod
    def _one_message(cls, value: object, handler: ValidatorFunctionWrapHandler) -> object:
        # The union would report one error per branch; one sentence is clearer.
        try:
            return handler(value)
        except ValidationError:
            raise PydanticCustomError(
                "cubes_per_cell",
                'must be a positive integer or "auto", got {value}',
                {"value": repr(value)[:40]},
            ) from None
