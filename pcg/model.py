"""Plain data passed into and out of the pipeline (no I/O, no validation libraries).

Units: every length is in the unit of the wall coordinates (the examples use cm); s is the
arc-length parameter over the walls in order, in [0, L]. Limbs are indexed 0, 1, 2 inside the
package; the result reports them 1-based as the contract requires.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import numpy as np

    # pcg.search builds on this module
    from .search import BoxPath

ProgressCallback = Callable[[str, float], None]
"""Called as ``progress(stage, fraction)``; raising from it (e.g. Cancelled) stops the run."""

Mode = int | Literal["auto"]


@dataclass(frozen=True)
class PlanOptions:
    """Tunables of the pipeline; the defaults are what the CLI and service use.

    Attributes
    ----------
    min_segment_fraction : float
        The smallest footpad tolerance (segment width) of a moved limb in the automatic mode,
        as a fraction of the robot radius, in (0, 0.5].
    arrangement : {"lazy", "full"}
        ``"lazy"`` searches the sub-cube graph implicitly (same exchange counts as the paper's
        graph); ``"full"`` builds the paper's whole arrangement and networkx graph.
    max_subcubes, max_graph_edges : int
        The full arrangement refuses to build more sub-cubes, or a graph with more edges, than
        this (compatible sub-cubes form cliques).
    max_grid_boxes : int
        The automatic mode refuses to refine past this many boxes. The honest limit is memory:
        a level costs about 160 bytes a box at its peak (the search: 75 for the boxes, int32
        cells and float64 intervals, 65 for the search's arrays; the level kept for the output
        holds 85 through certification), and only one level of this size is held at a time
        (a phase's level that may still be chosen is built again rather than kept). 10 million
        keep a plan at about 1.7 GB of resident memory, below 2 GB, and hold the 600-wall
        benchmark tunnel's first level (8.6 million boxes at cells of R/6), so it plans by
        default.
    workers : int
        Processes a caller's mapper solves the cells on. ``plan`` itself never starts
        processes: without a mapper it solves every cell in its own process and ignores this;
        with one, it splits the cells into ``4 * workers`` work units (values below 1 count as
        1). Callers read it as a request before they choose a mapper: the command line
        (``service.local_fanout``) takes 0 as one process per CPU, forked only for tunnels with
        enough candidate wall triples to pay for it, and 1 as its own process alone.
    certify : {"bound", "optimal", "off"}
        ``"bound"`` attaches a lower bound to a gait, refining the outer cover about as far as
        the planner's own work (counted in boxes: the same bound on every run), and tries for
        a proof when no gait is found; ``"optimal"`` refines the outer
        cover until the bound meets the gait or a limit is hit; ``"off"`` skips it (then a plan
        without a gait is ``"undecided"``, never ``"no_path"``).
    max_cover_boxes : int
        The outer cover refuses to refine past this many boxes (an estimate made from its cell
        pairs before it is built).
    time_budget : float or None
        Seconds the whole plan may take (None: no limit). The automatic mode does not start a
        grid level, or a finer-tolerance retry, that would likely run past it (the rule is in
        pcg.gridclock; ``stats.detail["grid_stopped"]`` says when it stopped one), and
        certification stops refining before it would run past it. A plan stopped without a
        gait or a proof is "undecided" with reason "time_budget". A level still running when
        the time is up is abandoned (it checks the clock as it goes), so a plan ends within
        about a chunk of a level's work, and the certification's cheapest level, of its budget.
    max_states : int
        The literal mode's implicit search stops after this many states.
    solver_max_iter : int or None
        Iteration cap of the cube programs' solver (None: the solver's default); a program
        that does not converge counts as a solver failure.
    """

    min_segment_fraction: float = 0.01
    arrangement: Literal["lazy", "full"] = "lazy"
    max_subcubes: int = 1_000_000
    max_graph_edges: int = 5_000_000
    max_grid_boxes: int = 10_000_000
    workers: int = 0
    certify: Literal["bound", "optimal", "off"] = "bound"
    max_cover_boxes: int = 12_000_000
    time_budget: float | None = None
    max_states: int = 2_000_000
    solver_max_iter: int | None = None


@dataclass(frozen=True)
class PlanInput:
    """A planning problem.

    Attributes
    ----------
    walls : ndarray, shape (n, 2, 2)
        Wall i runs from ``walls[i, 0]`` to ``walls[i, 1]`` (x, y), with free space on its
        left; s runs over the walls in this order.
    friction : float
        Coulomb friction coefficient mu at every contact, > 0.
    robot_radius : float
        R: the three footholds of a posture must fit in a disc of this radius.
    start, target : ndarray, shape (3,)
        s of limbs 1, 2, 3 in the start and target postures.
    cubes_per_cell : int or "auto"
        The paper's p cubes per convex set, or the automatic mode (the default).
    options : PlanOptions
        Everything else.
    start_walls, target_walls : (3,) ints or None
        The 1-based wall (as in the contract) each limb's start / target foothold stands on;
        each must hold that limb's s. None: the wall whose interval holds s, the later of two
        walls meeting at a vertex (an s where two walls that do not join meet is refused).
    """

    walls: np.ndarray
    friction: float
    robot_radius: float
    start: np.ndarray
    target: np.ndarray
    cubes_per_cell: Mode = "auto"
    options: PlanOptions = field(default_factory=PlanOptions)
    start_walls: tuple[int, int, int] | None = None
    target_walls: tuple[int, int, int] | None = None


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


@dataclass(frozen=True)
class GaitSearch:
    """What the search of one mode (the paper's cubes, or the automatic mode's grid) found.

    path : the gait as a sequence of states (None: T was not reached). boxes : the cubes or grid
    boxes searched (N of them). used_sets : indices of the feasible sets those boxes came from.
    graph : the graph as searched (None when nothing was searched). box_walls : (N, 3) the
    0-based wall of each limb in each box. reached : indices of the boxes the search reached.
    """

    path: BoxPath | None
    boxes: Boxes
    used_sets: list[int]
    graph: GraphRecord | None
    box_walls: np.ndarray
    reached: np.ndarray


@dataclass
class Stats:
    """Counts and timings of one plan: cells and convex sets used, cubes (or grid boxes),
    sub-cubes, graph nodes and edges; ``seconds`` per stage (and "total"); ``mode`` the
    cubes_per_cell used; ``detail`` everything else a stage reports (workers, grid levels,
    cover levels, ...)."""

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
    """A found gait's proven lower bound.

    Attributes
    ----------
    lower_bound : int
        No gait of the model has fewer exchanges than this.
    optimal : bool
        Whether the gait found meets the bound (it is a shortest gait).
    resolution : float
        Cell size of the outer cover that proved the bound.
    """

    lower_bound: int
    optimal: bool
    resolution: float


@dataclass(frozen=True)
class Proof:
    """Why no gait exists: an outer cover of every feasible posture disconnects S from T.

    Attributes
    ----------
    kind : "disconnected"
        The kind of proof.
    resolution : float
        The cover's cells are at most this long.
    boxes : int
        Boxes in the whole cover.
    reached_walls : tuple of int
        1-based walls that the cover's region reachable from S touches.
    lower, upper : ndarray, shape (K, 3)
        The boxes of that region, in s.
    walls : ndarray, shape (K, 3)
        The 0-based wall of each limb in each of those boxes.
    """

    kind: Literal["disconnected"]
    resolution: float
    boxes: int
    reached_walls: tuple[int, ...]
    lower: np.ndarray
    upper: np.ndarray
    walls: np.ndarray


@dataclass(frozen=True)
class Undecided:
    """Neither a gait nor a proof within the budget.

    Attributes
    ----------
    reason : str
        The budget or failure that stopped the plan: "time_budget", "box_budget",
        "state_limit", "solver_failure", "cubes", "tolerance" or "certify_off".
    lower_bound : int or None
        The best lower bound known on the exchanges of any gait (None: none).
    message : str
        What happened and what a larger budget would do, for a user.
    """

    reason: str
    lower_bound: int | None
    message: str


Status = Literal["found", "no_path", "undecided"]


@dataclass(frozen=True)
class Diagnosis:
    """Why a plan has no gait, and how far it got (walls are 1-based).

    Attributes
    ----------
    reached_walls, never_reached_walls : list of int
        The walls the reachable postures touch, and the others.
    target_walls_not_reached : list of int
        The target's walls among those never reached.
    closest_distance : float
        The largest coordinate gap (in s) between the target and the reachable posture
        closest to it in contact c-space.
    closest_posture : list of float
        That posture (s1, s2, s3).
    finer_may_help : bool
        Whether a finer approximation (or a larger budget) could still find a gait.
    message : str
        All of that in a sentence, with the advice.
    """

    reached_walls: list[int]
    never_reached_walls: list[int]
    target_walls_not_reached: list[int]
    closest_distance: float
    closest_posture: list[float]
    finer_may_help: bool
    message: str


@dataclass
class PlanOutput:
    """The plan and every artefact of the run.

    Attributes
    ----------
    status : {"found", "no_path", "undecided"}
        A gait was found; no gait exists (with a ``proof``); or neither could be shown within
        the budget (with the ``undecided`` reason).
    steps : list of Step
        The gait's postures from start to target (empty without a gait).
    stats : Stats
        Counts and timings.
    diagnosis : Diagnosis or None
        Without a gait: walls reached and never reached, the closest posture reached, whether
        a finer approximation may help, and a message.
    sets : list of ConvexSetRecord
        The gait-feasible convex sets the search used.
    cubes : Boxes or None
        The cubes (or grid boxes) searched.
    graph : GraphRecord or None
        The graph as searched.
    certificate : Certificate or None
        With a gait (and ``certify`` not "off"): its proven lower bound.
    proof : Proof or None
        For status "no_path": why no gait exists.
    undecided : Undecided or None
        For status "undecided": why.
    """

    status: Status
    steps: list[Step]
    stats: Stats
    diagnosis: Diagnosis | None = None
    sets: list[ConvexSetRecord] = field(default_factory=list)
    cubes: Boxes | None = None
    graph: GraphRecord | None = None
    certificate: Certificate | None = None
    proof: Proof | None = None
    undecided: Undecided | None = None

    @property
    def exchanges(self) -> int | None:
        """Limb exchanges of the gait (steps - 1), None without a gait."""
        return len(self.steps) - 1 if self.steps else None
