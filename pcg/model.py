"""Plain data passed into and out of the pipeline (no I/O, no validation libraries).

Units: every length is in the unit of the wall coordinates (the examples use cm); s is the
arc-length parameter over the walls in order, in [0, L]. Limbs are indexed 0, 1, 2 inside the
package; the result reports them 1-based as the contract requires.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

ProgressCallback = Callable[[str, float], None]
"""Called as ``progress(stage, fraction)``; raising from it (e.g. Cancelled) stops the run."""

Mode = int | Literal["auto"]


@dataclass(frozen=True)
class PlanOptions:
    """Tunables of the pipeline; the defaults are what the CLI and service use.

    min_segment_fraction : the smallest footpad tolerance (segment width) of a moved limb in the
        automatic mode, as a fraction of the robot radius.
    arrangement : ``"lazy"`` searches the sub-cube graph implicitly (same exchange counts as the
        paper's graph); ``"full"`` builds the paper's whole arrangement and networkx graph.
    max_subcubes, max_graph_edges : the full arrangement refuses to build more sub-cubes, or a
        graph with more edges, than this (compatible sub-cubes form cliques).
    max_grid_boxes : the automatic mode refuses to refine past this many boxes.
    certify : ``"bound"`` (default) attaches a lower bound to a gait within as much time again
        as planning took, and tries for a proof when no gait is found; ``"optimal"`` refines
        the outer cover until the bound meets the gait or a limit is hit; ``"off"`` skips it
        (then a plan without a gait is ``"undecided"``, never ``"no_path"``).
    max_cover_boxes : the outer cover refuses to refine past this many boxes (an estimate made
        from its cell pairs before it is built).
    time_budget : seconds the whole plan may take (None: no limit); certification stops
        refining before it would run past it.
    max_states : the literal mode's implicit search stops after this many states.
    solver_max_iter : iteration cap of the cube programs' solver (None: the solver's default);
        a program that does not converge counts as a solver failure.
    workers : processes to solve cells on: 0 = one per CPU, 1 = in this process. A pool is only
        used for tunnels with enough candidate wall triples to pay for it (pcg.parallel), and
        never when ``plan`` is given a mapper (that then gets ``workers`` * 4 work units).
    """

    min_segment_fraction: float = 0.01
    arrangement: Literal["lazy", "full"] = "lazy"
    max_subcubes: int = 1_000_000
    max_graph_edges: int = 5_000_000
    max_grid_boxes: int = 6_000_000
    workers: int = 0
    certify: Literal["bound", "optimal", "off"] = "bound"
    max_cover_boxes: int = 12_000_000
    time_budget: float | None = None
    max_states: int = 2_000_000
    solver_max_iter: int | None = None


@dataclass(frozen=True)
class PlanInput:
    """A planning problem; ``walls`` (n, 2, 2): wall i runs from walls[i, 0] to walls[i, 1]."""

    walls: np.ndarray
    friction: float
    robot_radius: float
    start: np.ndarray  # (3,) s-coordinates of limbs 1..3
    target: np.ndarray  # (3,)
    cubes_per_cell: Mode = "auto"
    options: PlanOptions = field(default_factory=PlanOptions)


@dataclass(frozen=True)
class Step:
    """One 3-limb posture of the gait.

    footholds : (3,) s of each limb; points : (3, 2) the footholds in the plane;
    walls : (3,) 1-based wall of each limb; moved_limb : 1-based limb placed to reach this
    posture (None for the start); segments : (3, 2) per limb the [lo, hi] interval in s within
    which its footpad may lie.
    """

    footholds: np.ndarray
    points: np.ndarray
    walls: tuple[int, int, int]
    moved_limb: int | None
    segments: np.ndarray


@dataclass(frozen=True)
class ConvexSetRecord:
    """One non-empty gait-feasible convex set of a cell, for the archive.

    walls : (3,) 0-based wall of each limb; orientation : 0-based limb that cannot be lifted;
    A, b : the linear constraints A s <= b (s global, strict friction inequalities with their
    margin); lower, upper : the cell bounds; robot_radius : the reach constraint's radius.
    """

    walls: tuple[int, int, int]
    orientation: int
    A: np.ndarray
    b: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass
class Boxes:
    """Stacked axis-aligned boxes: lower/upper (N, 3), owning set index (N,), orientation (N,).

    ``liftable`` (N, 3) says which limbs may be lifted from (or placed into) every posture of the
    box: the two limbs other than the orientation for the paper's cubes. ``walls`` (N, 3) is the
    0-based wall of each limb. Grid boxes of the automatic mode may lie in several sets: their
    set_index is -1, and their orientation is -1 when all three limbs are liftable.
    """

    lower: np.ndarray
    upper: np.ndarray
    set_index: np.ndarray
    orientation: np.ndarray
    liftable: np.ndarray
    walls: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.lower.shape[0])


@dataclass
class GraphRecord:
    """The sub-cube graph the search used: nodes as Boxes (set_index = parent cube) and edges
    (E, 2) node index pairs with the moved limb (E,). Nodes -1 and -2 stand for S and T."""

    nodes: Boxes
    edges: np.ndarray
    edge_limb: np.ndarray
    implicit: bool = False


@dataclass
class Stats:
    cells: int = 0
    convex_sets: int = 0
    cubes: int = 0
    subcubes: int = 0
    graph_nodes: int = 0
    graph_edges: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    mode: str = ""
    detail: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Certificate:
    """A found gait's proven lower bound: no gait of the model has fewer than ``lower_bound``
    exchanges; ``optimal`` when the gait meets it; ``resolution`` the cover's cell size."""

    lower_bound: int
    optimal: bool
    resolution: float


@dataclass(frozen=True)
class Proof:
    """Why no gait exists: the outer cover with cells of at most ``resolution`` (``boxes`` in
    all) disconnects S from T. reached_walls : 1-based walls its region reachable from S
    touches; lower/upper (K, 3) and walls (K, 3, 0-based) : that region's boxes."""

    kind: Literal["disconnected"]
    resolution: float
    boxes: int
    reached_walls: tuple[int, ...]
    lower: np.ndarray
    upper: np.ndarray
    walls: np.ndarray


@dataclass(frozen=True)
class Undecided:
    """Neither a gait nor a proof within the budget: ``reason`` names the budget or failure
    ("time_budget", "box_budget", "state_limit", "solver_failure", "cubes", "tolerance",
    "certify_off"), ``lower_bound`` the best bound known (None: none), ``message`` what a
    larger budget would do."""

    reason: str
    lower_bound: int | None
    message: str


Status = Literal["found", "no_path", "undecided"]


@dataclass
class PlanOutput:
    status: Status
    steps: list[Step]
    stats: Stats
    diagnosis: dict[str, object] | None = None
    sets: list[ConvexSetRecord] = field(default_factory=list)
    cubes: Boxes | None = None
    graph: GraphRecord | None = None
    certificate: Certificate | None = None
    proof: Proof | None = None
    undecided: Undecided | None = None

    @property
    def exchanges(self) -> int | None:
        return len(self.steps) - 1 if self.steps else None
