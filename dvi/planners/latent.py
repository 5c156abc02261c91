"""The paper's planner: shortest paths over the latent graph, re-checked against today's obstacles.

One query (`LatentGraphPlanner.plan`):

1. *mask* -- today's obstacles (spheres, optionally swept over `sweep_s` s along their
   velocity) inflated by `margin`; goal nodes = nodes whose catch point lies within
   `goal_radius` of the target (widened up to `goal_radius_max`); start edges = the
   `start_k` nearest nodes in joint space. Nodes are masked lazily: the compiled A*
   runs the sphere model on a node when it pops it (`dvi.graph.kernels`).
2. *search* -- multi-source multi-goal A* over the graph's weights (latent distance;
   heuristic = latent distance to the nearest goal node, admissible).
3. *edges* -- lazy edge checks: the path's segments are checked exactly (meshes, 0.01
   rad); a blocked edge is removed and the search repeated, up to `max_rounds`. If the
   search runs dry, nodes the sphere model could not clear get exact checks once
   (*exact*) and the search goes on.
4. *goal* -- damped least-squares IK from the goal node to the target point, checked.
5. *shortcut* -- done with the lazy edge checks (3): from each kept waypoint the
   farthest free straight jump is taken, so skipped edges are never checked.
6. *validate* -- the final waypoints are re-checked against the meshes at `resolution`.
7. *timing* -- `dvi.world.timing.time_parameterize`: rest-to-rest straight segments
   within the datasheet limits (less `LIMIT_SAFETY`), sampled every `dt` s; the dense samples lie on the validated
   segments.

A colliding path is never returned as a success: any failure gives
`PlanResult.failure` with the reason.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from dvi.data.schema import Graph, read_graph
from dvi.errors import InputError
from dvi.graph import kernels as K
from dvi.planners.base import Goal, PlanCall, PlanResult
from dvi.world.checker import CollisionChecker
from dvi.world.limits import Q_MAX, Q_MIN
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld, shared_world
from dvi.world.timing import time_parameterize

EDGE_COSTS = ("graph", "joint")
EXACT_CHUNK = 64  # nodes settled on the meshes between budget checks
# A budgeted search round stops after this many expansions per second of budget left (at least
# MIN_EXPANSIONS): below the rate a round reaches on the 20k graph (docs/evaluation.md), so a round that
# finds nothing ends within about its budget instead of expanding the whole graph.
EXPANSIONS_PER_S = 1e5
MIN_EXPANSIONS = 500


@dataclass(frozen=True)
class LatentGraphOptions:
    """Options of `LatentGraphPlanner` (lengths m, angles rad, times s).

    goal_radius / goal_radius_max: catch-point distance of goal nodes to the target, widened
    (doubling) until `min_goal_nodes` are found; start_k: joint-space neighbours tried as start
    edges; margin: clearance demanded from every obstacle; sweep_s: mask each obstacle's swept
    volume over this horizon (0 = as it is now); max_rounds: search rounds (lazy edge checks);
    edge_cost: "graph" (distance in the graph's space, the paper) or "joint" (joint-space length);
    shortcut_checks: segment checks spent on shortcutting; resolution: segment check step;
    dt: sample step of the returned trajectory; validate: re-check the final path;
    direct_first: try IK from the start and one straight segment before searching the graph;
    h_weight: heuristic inflation of the A* (1 = shortest path in the graph; the default 2 = weighted
    A*, a route at most twice the shortest, found with far fewer expansions, which bounds the slow tail
    of mask + search on large graphs; `benchmarks/plan.py --h-weight` measures it).
    time_budget_s: time (by the planner's clock) after which no new search round starts and the call fails (None: no
    limit), like OMPL's planning budget: lazy edge checks of long joint-space edges can take seconds;
    each round then expands at most `EXPANSIONS_PER_S` x the budget left, and the meshes settle the
    nodes the spheres could not clear in chunks between budget checks.
    exact_checks: settle segment and node checks on the meshes where the sphere model is unsure (False:
    the sphere model alone, conservative; for routes that are re-checked in time anyway).
    """

    goal_radius: float = 0.05
    goal_radius_max: float = 0.15
    min_goal_nodes: int = 4
    start_k: int = 8
    margin: float = 0.01
    sweep_s: float = 0.0
    max_rounds: int = 40
    max_expansions: int = 10_000_000
    edge_cost: str = "graph"
    shortcut_checks: int = 24
    resolution: float = 0.01
    ik_iterations: int = 100
    dt: float = 0.01
    validate: bool = True
    exact_fallback: bool = True
    direct_first: bool = True
    h_weight: float = 2.0
    time_budget_s: float | None = None
    exact_checks: bool = True

    def __post_init__(self) -> None:
        if self.edge_cost not in EDGE_COSTS:
            raise InputError(f"edge_cost must be one of {', '.join(EDGE_COSTS)}, got {self.edge_cost!r}")
        for name in ("goal_radius", "goal_radius_max", "resolution", "dt"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.margin < 0 or self.sweep_s < 0:
            raise InputError("margin and sweep_s must be >= 0")
        if self.start_k < 1 or self.max_rounds < 1:
            raise InputError("start_k and max_rounds must be >= 1")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            raise InputError(f"time_budget_s must be > 0 s (or None), got {self.time_budget_s}")


class LatentGraphPlanner:
    """Shortest paths over a `dvi.graph/1` graph, masked against the obstacles of each query.

    `clock` (s) times every call (`plan_ms`, `timings`) and its `time_budget_s`; a `deadline` is a value of it.
    """

    name = "latent-graph"
    spacetime = False  # a joint-space `Planner`: the obstacles as they are handed over

    def __init__(
        self,
        graph: Graph,
        options: LatentGraphOptions = LatentGraphOptions(),
        world: PandaWorld | None = None,
        name: str = "latent-graph",
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.name = name
        self.clock = clock
        self.graph = graph
        self.options = options
        n = graph.n_nodes
        self.indptr = np.ascontiguousarray(graph.indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(graph.indices, dtype=np.int64)
        self.q = np.ascontiguousarray(graph.q, dtype=np.float64)
        self.ee = np.asarray(graph.ee, dtype=np.float64)
        joint = np.asarray(graph.joint_length, dtype=np.float64)
        if options.edge_cost == "joint":
            self.weights = np.ascontiguousarray(joint)
            self.x = self.q
            self.scale = 1.0  # cost units per rad of joint travel
        else:
            self.weights = np.ascontiguousarray(graph.weights, dtype=np.float64)
            self.x = np.ascontiguousarray(graph.x, dtype=np.float64)
            self.scale = float(np.median(self.weights) / max(np.median(joint), 1e-9)) if len(joint) else 1.0
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(self.indptr))
        key = rows * n + self.indices
        order = np.argsort(key, kind="stable")
        rev_key = self.indices * n + rows
        pos = np.searchsorted(key[order], rev_key)
        pos = np.minimum(pos, len(key) - 1) if len(key) else pos
        found = key[order][pos] == rev_key if len(key) else np.zeros(0, bool)
        self.reverse = np.where(found, order[pos], -1)  # index of the edge v -> u, -1 if absent
        self.q_tree = cKDTree(self.q)
        self.ee_tree = cKDTree(self.ee)
        self.tables = K.robot_tables()
        self.world = world or shared_world()

    @classmethod
    def from_file(
        cls,
        graph_path,
        options: LatentGraphOptions = LatentGraphOptions(),
        world=None,
        name="latent-graph",
        clock: Callable[[], float] = time.perf_counter,
    ):
        """The planner over a `dvi.graph/1` file (an `ArtifactError` for a wrong or stale file)."""
        return cls(read_graph(graph_path), options, world, name, clock)

    # ------------------------------------------------------------------ helpers

    def _ms(self, t0: float) -> float:
        """Milliseconds by `self.clock` since its reading t0."""
        return (self.clock() - t0) * 1e3

    def checker(self, obstacles: Obstacles) -> CollisionChecker:
        """Exact checker for this query: the obstacles now, plus samples of their sweep if `sweep_s` > 0."""
        c, r, v = obstacles.centres, obstacles.radii, obstacles.velocities
        if self.options.sweep_s > 0 and obstacles.moving:
            travel = np.linalg.norm(v, axis=1).max() * self.options.sweep_s
            steps = int(min(20, np.ceil(travel / max(0.5 * r.min(), 1e-3))))
            ts = np.linspace(0.0, self.options.sweep_s, steps + 1)
            c = obstacles.centres_at(ts).reshape(-1, 3)
            r = np.tile(r, len(ts))
        return CollisionChecker(c, r, margin=self.options.margin, world=self.world, exact=self.options.exact_checks)

    def goal_nodes(self, point: np.ndarray) -> tuple[np.ndarray, float]:
        """Indices of nodes whose catch point is near `point` (3,) m, and the radius used (m)."""
        o = self.options
        radius = o.goal_radius
        while True:
            idx = np.asarray(self.ee_tree.query_ball_point(point, radius), dtype=np.int64)
            if len(idx) >= o.min_goal_nodes or radius >= o.goal_radius_max:
                return np.sort(idx), radius
            radius = min(2 * radius, o.goal_radius_max)

    def node_states(self, obstacles: Obstacles) -> np.ndarray:
        """(N,) states of every node against `obstacles` (full, vectorised mask; for tests and benchmarks)."""
        a, b, r = obstacles.swept(self.options.sweep_s, self.options.margin)
        return K.states_of(self.q, a, b, r)

    def _search(self, state, edge_blocked, sources, source_cost, is_goal, goal_cost, goal_x, caps, cap: int):
        """One A* round of at most `cap` expansions."""
        p, kind, origins, s_link, s_centre, s_radius = self.tables
        return K.astar(
            self.indptr,
            self.indices,
            self.weights,
            self.x,
            self.q,
            state,
            edge_blocked,
            sources,
            source_cost,
            is_goal,
            goal_cost,
            goal_x,
            caps[0],
            caps[1],
            caps[2],
            p,
            kind,
            origins,
            s_link,
            s_centre,
            s_radius,
            Q_MIN,
            Q_MAX,
            cap,
            float(self.options.h_weight),
        )

    def _edge_index(self, u: int, v: int) -> int:
        lo, hi = self.indptr[u], self.indptr[u + 1]
        k = lo + np.searchsorted(self.indices[lo:hi], v)
        return int(k) if k < hi and self.indices[k] == v else -1

    # ------------------------------------------------------------------ the query

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles) -> PlanResult:
        """A timed collision-free path to `goal` among `obstacles` as they are (see the module docstring)."""
        t_all = self.clock()
        checker = self.checker(obstacles)
        found = self.route(q_start, goal, obstacles, checker)
        if not found.success or len(found.q) < 2:
            found.plan_ms = self._ms(t_all)
            return found
        t0 = self.clock()
        q, t = time_parameterize(found.q, dt=self.options.dt, checker=checker, resolution=self.options.resolution)
        found.timings["timing"] = self._ms(t0)
        return PlanResult(True, q, t, self._ms(t_all), found.expansions, found.reason, found.timings)

    def route(
        self,
        q_start: np.ndarray,
        goal: Goal,
        obstacles: Obstacles,
        checker: CollisionChecker | None = None,
        deadline: float = np.inf,
    ) -> PlanResult:
        """The validated waypoints (K, 7) of a route to `goal` (steps 1-6 above; `t` left zero), or a failure.
        `checker`: `self.checker(obstacles)` when the caller has built it already. `deadline`: a
        `self.clock` value that shortens `time_budget_s` (a caller's own budget; inf: none)."""
        call = PlanCall.begin(
            self.clock, q_start, goal, ("mask", "search", "edges", "exact", "goal", "validate", "timing")
        )
        t_all, q_start, point, timings, fail = call.t0, call.q_start, call.point, call.timings, call.fail
        o = self.options
        budget = o.time_budget_s
        if deadline < np.inf:
            budget = max(0.0, min(np.inf if budget is None else budget, deadline - t_all))

        t0 = self.clock()
        checker = checker if checker is not None else self.checker(obstacles)
        if not checker.config_free(q_start):
            timings["mask"] = self._ms(t0)
            return fail("the start configuration is outside the joint limits or in collision")
        if call.at_goal():
            timings["mask"] = self._ms(t0)
            return call.already()
        caps = obstacles.swept(o.sweep_s, o.margin)
        if o.direct_first:
            # The trivial query first: IK from the start and one straight segment, when it is free.
            t1 = self.clock()
            q_ik = call.goal_ik(q_start, o.ik_iterations)
            timings["goal"] += self._ms(t1)
            if q_ik is not None and checker.segment_free(q_start, q_ik, o.resolution):
                timings["mask"] = self._ms(t0) - timings["goal"]
                path = np.vstack([q_start, q_ik])
                return PlanResult(True, path, np.zeros(2), call.ms(), 0, "direct segment", timings)
        goals, _radius = self.goal_nodes(point)
        if not len(goals):
            timings["mask"] = self._ms(t0)
            return fail(f"target out of reach: no graph node's catch point lies within {o.goal_radius_max} m of it")
        n = self.graph.n_nodes
        is_goal = np.zeros(n, dtype=np.bool_)
        is_goal[goals] = True
        goal_cost = np.zeros(n)
        # Prefer goal nodes near the start in joint space: the graph's own weights do not see
        # how far the arm must turn to reach a goal posture.
        goal_cost[goals] = np.linalg.norm(self.q[goals] - q_start, axis=1) * self.scale
        goal_x = np.ascontiguousarray(self.x[goals])
        k = min(o.start_k, n)
        d, nn = self.q_tree.query(q_start, k)
        sources = np.atleast_1d(nn).astype(np.int64)
        source_cost = np.atleast_1d(d) * self.scale
        state = np.zeros(n, dtype=np.int8)
        edge_blocked = np.zeros(len(self.indices), dtype=np.bool_)
        timings["mask"] = self._ms(t0)

        expansions, exact_done, path = 0, False, None
        known: dict[tuple, bool] = {}  # checked pieces: ("s", node), ("e", edge), ("g", node) -> free
        for rounds in range(o.max_rounds):
            if budget is not None and self.clock() - t_all > budget:
                return fail(f"time budget of {budget:.3g} s spent after {rounds} search rounds", expansions)
            t0 = self.clock()
            cap = o.max_expansions
            if budget is not None:  # the compiled search cannot read a clock: it counts expansions
                left = budget - (self.clock() - t_all)
                cap = min(cap, max(MIN_EXPANSIONS, int(left * EXPANSIONS_PER_S)))
            nodes, exp = self._search(state, edge_blocked, sources, source_cost, is_goal, goal_cost, goal_x, caps, cap)
            timings["search"] += self._ms(t0)
            expansions += int(exp)
            if not len(nodes) and exp >= cap and cap < o.max_expansions:
                return fail(f"time budget of {budget:.3g} s spent in search round {rounds + 1}", expansions)
            if not len(nodes):
                if o.exact_fallback and not exact_done:
                    # Nodes the spheres could not clear: settle them on the meshes, then search again. Nearest
                    # the start and the goal postures first, in chunks, so a budget can end it part-way.
                    t0 = self.clock()
                    unsure = np.flatnonzero(state == K.UNSURE)
                    near = np.linalg.norm(self.q[unsure] - q_start, axis=1) + np.linalg.norm(
                        self.q[unsure] - self.q[goals].mean(axis=0), axis=1
                    )
                    unsure = unsure[np.argsort(near, kind="stable")]
                    freed = False
                    for chunk in np.array_split(unsure, max(1, -(-len(unsure) // EXACT_CHUNK))):
                        free = checker.configs_free(self.q[chunk])
                        state[chunk] = np.where(free, K.FREE, K.BLOCKED)
                        freed |= bool(free.any())
                        if budget is not None and self.clock() - t_all > budget:
                            break
                    exact_done = not (state == K.UNSURE).any()
                    timings["exact"] += self._ms(t0)
                    if freed or not exact_done:
                        continue
                return fail("no collision-free path in the graph reaches the target", expansions)
            g = int(nodes[-1])
            t0 = self.clock()
            if ("g", g) not in known:
                known[("ik", g)] = call.goal_ik(self.q[g], o.ik_iterations)
                known[("g", g)] = known[("ik", g)] is not None
            timings["goal"] += self._ms(t0)
            if not known[("g", g)]:
                is_goal[g] = False
                if not is_goal.any():
                    return fail("no goal node's IK refinement reaches the target", expansions)
                continue
            # The pieces of this route: start edge, graph edges, goal refinement.
            route = np.vstack([q_start, self.q[nodes], known[("ik", g)]])
            pieces = [("s", int(nodes[0]))]
            pieces += [("e", self._edge_index(int(u), int(v))) for u, v in itertools.pairwise(nodes)]
            pieces.append(("g", g, "seg"))
            t0 = self.clock()
            kept, blocked = self._check_route(route, pieces, known, checker)
            timings["edges"] += self._ms(t0)
            if blocked is None:
                path = route[kept]
                break
            kind = blocked[0]
            if kind == "s":
                source_cost[sources == blocked[1]] = np.inf
            elif kind == "e":
                edge_blocked[blocked[1]] = True
                if self.reverse[blocked[1]] >= 0:
                    edge_blocked[self.reverse[blocked[1]]] = True
            else:
                is_goal[blocked[1]] = False
                if not is_goal.any():
                    return fail("no goal node's IK refinement reaches the target free of obstacles", expansions)
        if path is None:
            return fail(f"no collision-free path after {o.max_rounds} search rounds", expansions)

        if o.validate:
            t0 = self.clock()
            free = checker.path_free(path, o.resolution)
            timings["validate"] = self._ms(t0)
            if not free:  # cannot happen when every segment above was checked; never return a colliding path
                return fail("the final path failed validation", expansions)
        return PlanResult(True, path, np.zeros(len(path)), call.ms(), expansions, "", timings)

    def _check_route(self, route: np.ndarray, pieces: list, known: dict, checker: CollisionChecker):
        """Lazy check of a route (K, 7) with greedy shortcutting.

        From each kept waypoint i, jump to the farthest waypoint a free straight segment reaches
        (halving the jump, `shortcut_checks` tries in all); a jump that passes needs none of the
        pieces it skips checked. When no jump passes, piece i (route[i] -> route[i+1]) is checked
        (cached in `known`). Returns (kept waypoint indices, None) or (indices so far, blocked piece).
        """
        res = self.options.resolution
        budget = self.options.shortcut_checks
        kept, i, last = [0], 0, len(route) - 1
        while i < last:
            j, cand = i + 1, last
            while cand > i + 1 and budget > 0:
                budget -= 1
                if checker.segment_free(route[i], route[cand], res):
                    j = cand
                    break
                cand = i + (cand - i) // 2
            if j == i + 1:
                key = pieces[i]
                if key not in known:
                    known[key] = checker.segment_free(route[i], route[i + 1], res)
                if not known[key]:
                    return kept, key
            kept.append(j)
            i = j
        return kept, None
