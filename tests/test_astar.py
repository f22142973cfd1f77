"""A* over the effect library: optimality against brute force, bounds, budget, depth, inputs;
every search test runs on both engines (the numba kernel and the plain numpy search), and the two
return the same plans on random libraries, starts and goals."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from planning_oracle import brute_force

from symjax.config import PlanConfig
from symjax.planning import PlanParams, execute_prediction, plan

START = np.array([0.7, 0.0, 0.02])
BASE = PlanParams.from_config(PlanConfig())


def params_with(**changes) -> PlanParams:
    """The default config's planner settings with `changes`."""
    return dataclasses.replace(BASE, **changes)


# A cell this fine merges only the same point reached in different orders, so the grid cannot
# cost A* optimality and its cost must equal brute force to round-off.
EXACT = params_with(d_max=3, grid=1e-7)


@pytest.fixture(params=["numba", "numpy"])
def engine(request):
    """The table search under test, passed to every `plan` of the test."""
    return request.param


def random_library(rng: np.random.Generator, A: int, T: int, scale: float = 0.15) -> np.ndarray:
    """Random effects [A, T, 3]: xy within ±scale, small z."""
    lib = rng.uniform(-scale, scale, size=(A, T, 3))
    lib[..., 2] *= 0.2
    return lib


def check_consistent(res, lib, start, goal, params: PlanParams) -> None:
    """The result's positions are the library chained over its steps, inside the bounds."""
    assert len(res.steps) <= params.d_max
    np.testing.assert_array_equal(res.positions, execute_prediction(lib, start, res.steps))
    assert np.all(res.positions >= params.low) and np.all(res.positions <= params.high)
    assert res.distance == pytest.approx(np.linalg.norm(res.positions[-1] - goal), abs=1e-12)
    assert res.reached == (res.distance <= params.epsilon)
    assert all(params.min_t <= t <= lib.shape[1] for _, t in res.steps)


def test_matches_brute_force(engine):
    rng = np.random.default_rng(0)
    n_reached = 0
    for trial in range(30):
        A, T = int(rng.integers(3, 5)), 3
        lib = random_library(rng, A, T)
        allowed = rng.random(A) < 0.8
        allowed[rng.integers(A)] = True
        idx = np.flatnonzero(allowed)
        if trial < 24:  # a sum of library entries: reachable unless the way leaves the bounds
            k = int(rng.integers(1, 4))
            goal = START + sum(lib[rng.choice(idx), rng.integers(T)] for _ in range(k))
        else:
            goal = START + rng.uniform(-0.3, 0.3, 3) * np.array([1, 1, 0.1])
        fast = plan(lib, allowed, START, goal, EXACT, engine=engine)
        ref = brute_force(lib, allowed, START, goal, EXACT)
        assert fast.reached == ref.reached, (trial, fast.message, ref.message)
        if ref.reached:
            n_reached += 1
            assert fast.cost == pytest.approx(ref.cost, abs=1e-9), trial
        assert all(allowed[a] for a, _ in fast.steps)
        check_consistent(fast, lib, START, goal, EXACT)
        check_consistent(ref, lib, START, goal, EXACT)
    assert n_reached >= 20


def test_default_grid_never_beats_brute_force(engine):
    rng = np.random.default_rng(1)
    params = params_with(d_max=3)
    for _ in range(10):
        lib = random_library(rng, 4, 3)
        allowed = np.ones(4, bool)
        goal = START + lib[rng.integers(4), rng.integers(3)] + lib[rng.integers(4), 2]
        fast, ref = (
            plan(lib, allowed, START, goal, params, engine=engine),
            brute_force(lib, allowed, START, goal, params),
        )
        assert fast.reached and ref.reached
        assert fast.cost >= ref.cost - 1e-9


def test_engines_match_brute_force_up_to_the_grid():
    """Both engines reach the same goals at the same cost; that is the brute-force cost where
    cells are fine (libraries of straight moves with many near-equal partial executions, 2 mm
    cells), and on random libraries with 1-2 cm cells, where a successor inside the goal ball
    shares its cell with a cheaper one outside it (which must not replace it), they never beat
    brute force and lose at most a cell diagonal to it: points of a cell count as one, and a
    node is skipped when its cell and depth were expanded at no larger f (`astar.plan`)."""
    rng = np.random.default_rng(11)
    cases = []
    for _ in range(12):
        d = rng.normal(size=(6, 3)) * [1.0, 1.0, 0.02]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        lib = 0.2 * d[:, None, :] * np.linspace(0, 1, 9)[1:, None]  # [6, 8, 3] straight moves
        goal = START + lib[rng.integers(6), rng.integers(8)] + lib[rng.integers(6), 7]
        cases.append((lib, goal, params_with(d_max=3, grid=0.002, epsilon=0.01)))
    for grid in (0.01, 0.02):
        for seed in range(40):
            r = np.random.default_rng(seed)
            lib = r.uniform(-0.15, 0.15, size=(5, 4, 3)) * [1.0, 1.0, 0.05]
            goal = START + lib[r.integers(5), r.integers(4)] + lib[r.integers(5), r.integers(4)]
            goal = goal + lib[r.integers(5), 3]
            cases.append((lib, goal, params_with(d_max=3, grid=grid, epsilon=0.01)))
    exact = n_reached = 0
    for lib, g, p in cases:
        res = [plan(lib, np.ones(len(lib), bool), START, g, p, e) for e in ("numpy", "numba")]
        ref = brute_force(lib, np.ones(len(lib), bool), START, g, p)
        assert [r.reached for r in res] == [ref.reached] * 2
        assert res[0].cost == res[1].cost and res[0].steps == res[1].steps
        if ref.reached:
            n_reached += 1
            cost = res[0].cost
            assert ref.cost - 1e-9 <= cost <= ref.cost + np.sqrt(3) * p.grid
            if p.grid < 0.01:
                assert cost == pytest.approx(ref.cost, abs=1e-9)
            exact += abs(cost - ref.cost) <= 1e-9
    assert n_reached >= 60
    assert exact >= 0.9 * n_reached


def test_transitions_merge_moves_within_half_a_cell():
    """Rows whose effects share a grid/2 cell become one (the cheapest); distinct ones stay."""
    from symjax.planning.domain import transitions

    lib = np.zeros((2, 3, 3))
    lib[0] = [[0.1000, 0, 0], [0.1004, 0, 0], [0.2, 0, 0]]  # t=1 and t=2 within 0.4 mm
    lib[1] = [[0.1001, 0, 0], [0.0, 0.1, 0], [0.0, 0.2, 0]]  # a1 t=1 joins them
    tr = transitions(lib, np.ones(2, bool), params_with(grid=0.01))
    assert len(tr.cost) == 4
    merged = np.flatnonzero(np.isclose(tr.effects[:, 0], 0.1, atol=1e-3) & (tr.effects[:, 1] == 0))
    assert len(merged) == 1 and (tr.action[merged[0]], tr.t[merged[0]]) == (0, 1)  # cheapest
    fine = transitions(lib, np.ones(2, bool), params_with(grid=1e-7))
    assert len(fine.cost) == 6


def test_start_within_epsilon_is_empty_plan(engine):
    lib = random_library(np.random.default_rng(2), 3, 3)
    res = plan(lib, np.ones(3, bool), START, START + [0.01, 0, 0], BASE, engine)
    assert res.reached and res.steps == [] and res.cost == 0.0 and res.positions.shape == (1, 3)


def test_unreachable_goal_returns_closest_plan(engine):
    lib = np.array([[[0.1, 0.0, 0.0]], [[0.0, 0.1, 0.0]]])  # two unit moves, T = 1
    params = params_with(d_max=2)
    goal = START + [0.4, 0.3, 0.0]
    res = plan(lib, np.ones(2, bool), START, goal, params, engine=engine)
    assert not res.reached and len(res.steps) == 2
    assert res.distance == pytest.approx(np.linalg.norm([0.2, 0.3]))
    assert res.distance < np.linalg.norm(goal - START)
    assert "goal not reached" in res.message and "2 steps" in res.message
    check_consistent(res, lib, START, goal, params)
    ref = brute_force(lib, np.ones(2, bool), START, goal, params)
    assert ref.distance == pytest.approx(res.distance)


def test_depth_bound(engine):
    lib = np.array([[[-0.1, 0.0, 0.0]]])
    goal = START + [-0.3, 0.0, 0.0]
    short = plan(
        lib, np.ones(1, bool), START, goal, params_with(d_max=2, epsilon=0.01), engine=engine
    )
    assert not short.reached and short.steps == [(0, 1)] * 2
    assert short.distance == pytest.approx(0.1)
    ok = plan(lib, np.ones(1, bool), START, goal, params_with(d_max=3, epsilon=0.01), engine=engine)
    assert ok.reached and ok.steps == [(0, 1)] * 3
    assert ok.cost == pytest.approx(3 * (0.1 + 0.02))
    assert "reached in 3 steps" in ok.message


def test_budget(engine):
    rng = np.random.default_rng(3)
    lib = random_library(rng, 8, 10)
    goal = START + [0.21, -0.33, 0.0]
    params = params_with(
        epsilon=1e-4, max_expansions=3
    )  # an exact hit is (almost surely) impossible
    res = plan(lib, np.ones(8, bool), START, goal, params, engine=engine)
    assert not res.reached and res.expansions <= 3 and "budget" in res.message
    assert 1 <= len(res.steps) <= params.d_max
    check_consistent(res, lib, START, goal, params)
    res = plan(
        lib,
        np.ones(8, bool),
        START,
        goal,
        dataclasses.replace(params, max_expansions=50),
        engine=engine,
    )
    assert res.expansions <= 50


def test_bounds_prune_the_only_way(engine):
    # a then b or b then a both end at the goal, but either first step leaves x in [0.35, 0.95]
    lib = np.array([[[0.2, 0.1, 0.0]], [[-0.6, 0.1, 0.0]]])
    start = np.array([0.9, 0.0, 0.02])
    goal = start + lib[0, 0] + lib[1, 0]
    res = plan(lib, np.ones(2, bool), start, goal, params_with(d_max=2), engine=engine)
    assert not res.reached and "every allowed action leaves the planning bounds" in res.message
    assert res.steps == [] and res.positions.shape == (1, 3)
    assert not brute_force(lib, np.ones(2, bool), start, goal, params_with(d_max=2)).reached
    wide = params_with(d_max=2, bounds_x=(0.0, 1.5))
    res = plan(lib, np.ones(2, bool), start, goal, wide, engine=engine)
    assert res.reached and sorted(a for a, _ in res.steps) == [0, 1]


def _path_points(lib, start, steps):
    """Every predicted object position along a plan's steps [(z_a, t)]: [n, 3]."""
    pts, p = [], np.asarray(start, float)
    for a, t in steps:
        pts.append(p + lib[a, :t])
        p = p + lib[a, t - 1]
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def test_obstacles_are_gone_around_and_their_plans_never_enter_them(engine):
    T = 10
    lib = np.zeros((3, T, 3))
    ramp = np.linspace(0.03, 0.3, T)[:, None]
    lib[0] = ramp * [1.0, 0.0, 0.0]  # 30 cm along +x
    lib[1] = ramp / 3 * [0.0, 1.0, 0.0]  # 10 cm along +y
    lib[2] = ramp / 3 * [0.0, -1.0, 0.0]  # 10 cm along -y
    start = START - [0.1, 0.0, 0.0]
    goal = start + [0.3, 0.0, 0.0]
    free = plan(lib, np.ones(3, bool), start, goal, params_with(epsilon=0.005), engine=engine)
    assert free.reached and free.steps == [(0, T)]
    box = (0.73, -0.03, -0.1, 0.77, 0.03, 0.1)  # across the straight way
    params = params_with(epsilon=0.005, obstacles=(box,))
    res = plan(lib, np.ones(3, bool), start, goal, params, engine=engine)
    assert res.reached and len(res.steps) == 3 and res.cost > free.cost
    assert sorted(a for a, _ in res.steps) == [0, 1, 2]
    pts = _path_points(lib, start, res.steps)
    lo, hi = np.array(box[:3]), np.array(box[3:])
    assert not np.any(np.all((pts >= lo) & (pts <= hi), axis=1))
    # a goal behind a wall with no way around: the closest end stops before the wall
    wall = (0.73, -0.5, -0.1, 0.77, 0.5, 0.1)
    stuck = plan(
        lib, np.ones(3, bool), start, goal, params_with(epsilon=0.005, obstacles=(wall,)), engine
    )
    assert not stuck.reached
    assert np.all(_path_points(lib, start, stuck.steps)[:, 0] < wall[0])
    with pytest.raises(ValueError, match="obstacle"):
        params_with(obstacles=((1.0, 0.0, 0.0, 0.5, 1.0, 1.0),))


def test_a_start_inside_an_obstacle_may_leave_it_but_not_come_back(engine):
    # an object beside the target, inside its clearance: the moves out of the box stay
    # possible (once, every move was refused from such a start and the test ended there)
    T = 10
    lib = np.zeros((3, T, 3))
    ramp = np.linspace(0.02, 0.2, T)[:, None]
    lib[0] = ramp * [1.0, 0.0, 0.0]  # 20 cm along +x: out of the box
    xs = [0.02, 0.04, 0.06, 0.08, 0.10, 0.08, 0.05, 0.02, 0.0, -0.02]
    lib[1, :, 0] = xs  # out of the box and back in
    lib[2] = ramp / 4 * [0.0, 1.0, 0.0]  # 5 cm along +y: stays inside
    box = tuple(START - [0.03, 0.1, 0.1]) + tuple(START + [0.03, 0.1, 0.1])
    params = params_with(epsilon=0.005, obstacles=(box,))
    out = plan(lib, np.ones(3, bool), START, START + lib[0, -1], params, engine=engine)
    assert out.reached and out.steps == [(0, T)]
    inside = plan(lib, np.ones(3, bool), START, START + lib[2, -1], params, engine=engine)
    assert inside.reached and [a for a, _ in inside.steps] == [2]
    tr_free = plan(lib, np.array([False, True, False]), START, START + lib[1, -1],
                   params_with(epsilon=0.005, d_max=1), engine=engine)  # fmt: skip
    assert tr_free.reached  # without the box the out-and-back move reaches its end
    tr_box = plan(lib, np.array([False, True, False]), START, START + lib[1, -1],
                  params_with(epsilon=0.005, d_max=1, obstacles=(box,)), engine=engine)  # fmt: skip
    assert not tr_box.reached  # with it, coming back in is refused
    for res in (out, inside):
        ref = brute_force(lib, np.ones(3, bool), START, res.positions[-1], params)
        assert ref.reached and ref.cost == pytest.approx(res.cost, abs=1e-9)


def test_obstacle_plans_match_brute_force_on_random_libraries(engine):
    rng = np.random.default_rng(7)
    for _ in range(12):
        lib = random_library(rng, 4, 3)
        goal = START + lib[rng.integers(4), 2] + lib[rng.integers(4), 2]
        mid = START + 0.5 * (goal - START)
        box = tuple(mid - [0.02, 0.02, 0.05]) + tuple(mid + [0.02, 0.02, 0.05])
        params = dataclasses.replace(EXACT, d_max=2, obstacles=(box,))
        res = plan(lib, np.ones(4, bool), START, goal, params, engine=engine)
        lo, hi = np.array(box[:3]), np.array(box[3:])
        pts = _path_points(lib, START, res.steps)
        assert not np.any(np.all((pts >= lo) & (pts <= hi), axis=1))
        ref = brute_force(lib, np.ones(4, bool), START, goal, params)
        assert res.reached == ref.reached
        if ref.reached:
            assert res.cost == pytest.approx(ref.cost, abs=1e-9)


def test_goal_segment_accepts_any_height_along_it_and_matches_brute_force(engine):
    lib = np.zeros((2, 1, 3))
    lib[0, 0] = [0.2, 0.0, 0.09]  # carries 9 cm up
    lib[1, 0] = [0.2, 0.0, 0.0]
    goal = START + [0.2, 0.0, 0.07]
    ball = plan(lib, np.ones(2, bool), START, goal, params_with(epsilon=0.01), engine=engine)
    assert not ball.reached  # 2 and 7 cm off in z
    seg = plan(
        lib,
        np.ones(2, bool),
        START,
        goal,
        params_with(epsilon=0.01, goal_span=0.045),
        engine=engine,
    )
    assert seg.reached and seg.steps == [(0, 1)] and seg.distance == pytest.approx(0.0)
    rng = np.random.default_rng(11)
    for _ in range(12):
        lib = random_library(rng, 4, 3)
        lib[..., 2] *= 5
        goal = START + lib[rng.integers(4), 2] + [0.0, 0.0, rng.uniform(-0.1, 0.1)]
        params = dataclasses.replace(EXACT, d_max=2, goal_span=0.04)
        res = plan(lib, np.ones(4, bool), START, goal, params, engine=engine)
        ref = brute_force(lib, np.ones(4, bool), START, goal, params)
        assert res.reached == ref.reached
        if ref.reached:
            assert res.cost == pytest.approx(ref.cost, abs=1e-9)
        end = res.positions[-1] - goal
        dz = max(0.0, abs(end[2]) - 0.04)
        assert res.distance == pytest.approx(np.sqrt(end[0] ** 2 + end[1] ** 2 + dz**2))


def test_disallowed_actions_never_used(engine):
    lib = np.array([[[0.2, 0.0, 0.0]], [[0.1, 0.0, 0.0]]])  # a0 in one step, a1 in two
    goal = START + [0.2, 0.0, 0.0]
    assert plan(lib, np.array([True, True]), START, goal, BASE, engine).steps == [(0, 1)]
    assert plan(lib, np.array([False, True]), START, goal, BASE, engine).steps == [(1, 1), (1, 1)]
    rng = np.random.default_rng(4)
    lib = random_library(rng, 6, 5)
    allowed = np.array([True, False, True, False, False, True])
    for _ in range(10):
        goal = START + rng.uniform(-0.3, 0.3, 3) * np.array([1, 1, 0.1])
        res = plan(lib, allowed, START, goal, BASE, engine)
        assert all(allowed[a] for a, _ in res.steps)


def test_partial_execution(engine):
    T = 10
    lib = np.zeros((2, T, 3))
    lib[0] = np.linspace(0.02, 0.2, T)[:, None] * [1.0, 0.0, 0.0]  # a straight 20 cm push
    lib[1] = [0.0, 0.2, 0.0]
    goal = START + [0.1, 0.0, 0.0]  # half of the push
    res = plan(lib, np.ones(2, bool), START, goal, params_with(epsilon=0.005), engine=engine)
    assert res.reached and res.steps == [(0, 5)]
    assert res.positions[-1] == pytest.approx(goal)
    late = plan(
        lib, np.ones(2, bool), START, goal, params_with(epsilon=0.005, min_t=6), engine=engine
    )
    assert not late.reached and all(t >= 6 for _, t in late.steps)


def test_input_validation(engine):
    lib, ok = np.zeros((2, 3, 3)), np.ones(2, bool)
    lib[0, :, 0] = 0.1
    cases = [
        (dict(library=np.zeros((2, 3))), "shape"),
        (dict(library=np.zeros((2, 3, 2))), "shape"),
        (dict(library=np.where(lib == 0.1, np.nan, lib)), "non-finite"),
        (dict(allowed=np.ones(3, bool)), "allowed"),
        (dict(allowed=np.array([0, 2])), "allowed"),
        (dict(allowed=np.zeros(2, bool)), "no allowed action"),
        (dict(start=[0.7, 0.0]), "start"),
        (dict(goal=[0.7, np.nan, 0.0]), "goal"),
        (dict(start=[0.1, 0.0, 0.0]), "outside the planning bounds"),
        (dict(params=params_with(min_t=4)), "min_t"),
    ]
    base = dict(library=lib, allowed=ok, start=START, goal=START + [0.2, 0, 0], params=BASE)
    for change, match in cases:
        with pytest.raises(ValueError, match=match):
            plan(**{**base, **change}, engine=engine)
    with pytest.raises(ValueError, match="grid"):
        params_with(grid=0.0)
    with pytest.raises(ValueError, match="bounds_x"):
        params_with(bounds_x=(1.0, 0.5))


def test_from_config():
    """Every shared setting comes from the config, the planner-only ones from the call."""
    cfg = dataclasses.replace(PlanConfig(), d_max=3, epsilon=0.01, bounds_x=[0.3, 1.0])
    p = PlanParams.from_config(cfg)
    assert (p.d_max, p.epsilon, p.bounds_x, p.grid) == (3, 0.01, (0.3, 1.0), cfg.grid)
    assert (p.max_expansions, p.bounds_y, p.min_t) == (cfg.max_expansions, cfg.bounds_y, 1)
    assert (p.goal_span, p.obstacles) == (0.0, ())
    box = (0.5, -0.1, -1.0, 0.6, 0.1, 0.1)
    task2 = PlanParams.from_config(cfg, goal_span=0.045, obstacles=(box,))
    assert (task2.goal_span, task2.obstacles, task2.d_max) == (0.045, (box,), 3)
    with pytest.raises(TypeError):
        PlanParams(d_max=4)  # no defaults of its own for the config's settings


def test_no_jax_import():
    code = "import sys, symjax.planning.astar, symjax.planning; assert 'jax' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_paper_sized_library_plans(engine):
    """32 actions x 50 control points of smooth 20 cm moves: a two-step goal is reached (this
    takes tens of ms; no timing assertion)."""
    rng = np.random.default_rng(5)
    A, T = 32, 50
    direction = rng.normal(size=(A, 3)) * [1.0, 1.0, 0.1]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    lib = 0.2 * direction[:, None, :] * np.linspace(0, 1, T + 1)[1:, None]
    goal = START + lib[3, 30] + lib[17, 40]
    res = plan(lib, np.ones(A, bool), START, goal, BASE, engine)
    assert res.reached and 1 <= len(res.steps) <= 2
    assert res.expansions < 2000
    check_consistent(res, lib, START, goal, BASE)


def test_transitions_cache_follows_the_values():
    """Transitions are cached per library memory, mask and parameters, but a library changed in
    place gets new ones, and a different mask or grid its own."""
    from symjax.planning.domain import transitions

    lib = np.zeros((2, 3, 3))
    lib[0, :, 0] = [0.05, 0.1, 0.15]
    lib[1, :, 1] = [0.05, 0.1, 0.15]
    both = np.ones(2, bool)
    first = transitions(lib, both, BASE)
    assert transitions(lib, both, BASE) is first
    assert len(transitions(lib, np.array([True, False]), BASE).cost) == 3
    lib[1, :, 1] = 0.0  # now a1 never moves: one row for its three points
    changed = transitions(lib, both, BASE)
    assert changed is not first and len(changed.cost) == 4 and len(first.cost) == 6
    assert not changed.effects.flags.writeable
    assert len(transitions(lib, both, params_with(grid=1.0)).cost) == 1


def test_compiled_search_refills_its_heads():
    """A long search uses up heads of 16 successors: it selects the next heads and finds the
    plan the numpy search finds (a grid fine enough for exact costs)."""
    rng = np.random.default_rng(4)
    lib = random_library(rng, 8, 10)
    goal = START + lib[1, 4] + lib[5, 9] + lib[2, 7]
    params = params_with(d_max=3, grid=1e-7, epsilon=0.003)
    res = plan(lib, np.ones(8, bool), START, goal, params, "numba")
    assert res.expansions > 512
    ref = plan(lib, np.ones(8, bool), START, goal, params, "numpy")
    assert res.reached and (res.steps, res.cost, res.expansions) == (
        ref.steps,
        ref.cost,
        ref.expansions,
    )
    check_consistent(res, lib, START, goal, params)


def test_gauge_facets_bound_every_move():
    """a · e_m <= cost_m for every facet and row (random libraries, a planar one, zero moves of
    zero cost), so the gauge heuristic is admissible and consistent."""
    from symjax.planning.domain import gauge_facets, transitions

    rng = np.random.default_rng(7)
    planar = random_library(rng, 3, 4)
    planar[..., 2] = 0.0  # pushes only: qhull sees a flat set, the fixed directions serve
    still = random_library(rng, 2, 3)
    still[0] = 0.0
    # facets not through the origin: many where the moves surround it, one for three moves
    cases = [(random_library(rng, 5, 6), 0.02, 20), (planar, 0.02, 8), (still, 0.0, 1)]
    for lib, c, n_facets in cases:
        tr = transitions(lib, np.ones(len(lib), bool), params_with(action_cost=c, grid=1e-7))
        a = gauge_facets(tr.effects, tr.cost)
        assert len(a) >= n_facets
        assert np.all(a @ tr.effects.T <= tr.cost[None] + 0.0)


def test_gauge_heuristic_is_tight_for_axis_moves_and_saves_expansions(engine):
    """Moves of 2.5 cm along ±x and ±y: a goal 15 cm x 30 cm away costs the L1 path (18 moves:
    the goal ball is smaller than a move), which the distance bound underestimates by a third
    and the gauge gives exactly; every search finds that cost, the gauge ones with a fifth
    fewer expansions."""
    from symjax.planning.domain import check_start_goal, search_facets, transitions

    lib = np.zeros((4, 1, 3))
    lib[0, 0, 0] = lib[1, 0, 1] = 0.025
    lib[2, 0, 0] = lib[3, 0, 1] = -0.025
    goal = START + [0.15, 0.3, 0.0]
    params = params_with(d_max=19, epsilon=1e-3, grid=1e-3)
    w = 0.025 + params.action_cost  # a move's cost
    tr = transitions(lib, np.ones(4, bool), params)
    p0, g = check_start_goal(START, goal, params)
    a, a_eps = search_facets(tr, p0, g, params)
    bound = float(np.max(a @ (g - p0) - a_eps))
    assert bound == pytest.approx(18 * w - 1e-3 * np.sqrt(2) * w / 0.025)
    res = {k: plan(lib, np.ones(4, bool), START, goal, dataclasses.replace(params, gauge_facets=k),
                   engine=engine) for k in (0, 8, 1000)}  # fmt: skip
    for r in res.values():
        assert r.reached and r.cost == pytest.approx(18 * w, abs=1e-9)
    assert res[8].expansions < 0.85 * res[0].expansions
    assert res[1000].expansions == res[8].expansions


def test_the_engine_is_a_parameter_checked_before_searching(monkeypatch):
    """Engine "auto" runs the kernel (numba is a dependency) and, without numba, the numpy
    search; an unknown engine is refused."""
    from symjax.planning import compiled, resolve_engine

    rng = np.random.default_rng(4)
    lib = random_library(rng, 4, 5)
    goal = START + lib[1, 4] + lib[2, 3]
    allowed, params = np.ones(4, bool), params_with(d_max=3, epsilon=0.003)
    kernel, calls = compiled.astar_table, []
    monkeypatch.setattr(compiled, "astar_table", lambda *a: calls.append(1) or kernel(*a))
    runs = {e: plan(lib, allowed, START, goal, params, e) for e in ("auto", "numba", "numpy")}
    assert len(calls) == 2  # auto and numba
    assert all(r.reached for r in runs.values())
    assert resolve_engine("auto") == "numba" and resolve_engine("numpy") == "numpy"
    with pytest.raises(ValueError, match="unknown planner engine 'cuda'"):
        plan(lib, allowed, START, goal, params, "cuda")
    monkeypatch.setitem(sys.modules, "symjax.planning.compiled", None)  # numba not installed
    assert resolve_engine("auto") == "numpy"
    assert plan(lib, allowed, START, goal, params).steps == runs["numpy"].steps
    assert len(calls) == 2
    with pytest.raises(ImportError):
        plan(lib, allowed, START, goal, params, "numba")


def random_case(seed: int, max_a: int = 10, max_t: int = 12):
    """A random library, mask, start, goal and settings: Task 1 goals (sums of library moves, or
    anywhere in the bounds), Task 2 goals (a segment over a target block that is an obstacle),
    budgets that run out and ones that do not."""
    r = np.random.default_rng(seed)
    A, T = int(r.integers(2, max_a + 1)), int(r.integers(1, max_t + 1))
    lib = r.uniform(-0.15, 0.15, (A, T, 3)) * [1.0, 1.0, r.choice([0.05, 0.3])]
    allowed = r.random(A) < 0.8
    allowed[r.integers(A)] = True
    start = np.array([r.uniform(0.4, 0.9), r.uniform(-0.3, 0.3), 0.02])
    p = params_with(
        d_max=int(r.integers(1, 5)),
        grid=float(r.choice([0.005, 0.01, 0.02])),
        max_expansions=int(r.choice([3, 20, 100, 500, 2000])),
        epsilon=float(r.choice([0.01, 0.02])),
        action_cost=float(r.choice([0.0, 0.02])),
        min_t=int(r.integers(1, T + 1)),
        gauge_facets=int(r.choice([0, 8])),
    )
    kind = seed % 3
    if kind == 0:
        steps = r.integers(1, 4)
        goal = start + sum(lib[r.integers(A), r.integers(p.min_t - 1, T)] for _ in range(steps))
    elif kind == 1:
        goal = np.array([r.uniform(0.35, 0.95), r.uniform(-0.35, 0.35), r.uniform(0.0, 0.15)])
    else:  # Task 2: 1-10 cm above a block, which the path must keep out of
        xy, top = np.array([r.uniform(0.4, 0.9), r.uniform(-0.3, 0.3)]), r.uniform(0.02, 0.1)
        goal = np.array([*xy, top + 0.02 + 0.055])
        box = (xy[0] - 0.05, xy[1] - 0.05, -1.0, xy[0] + 0.05, xy[1] + 0.05, top + 0.01)
        p = dataclasses.replace(p, goal_span=0.045, obstacles=(box,))
    return lib, allowed, start, goal, p


def check_engines_agree(seeds, max_a: int = 10, max_t: int = 12) -> dict:
    """Both engines return the same plan (steps, cost, positions, expansions, message) on every
    random case; returns how often each ending occurred."""
    seen = {"reached": 0, "budget": 0, "unreached": 0}
    for seed in seeds:
        lib, allowed, start, goal, p = random_case(seed, max_a, max_t)
        ref = plan(lib, allowed, start, goal, p, "numpy")
        fast = plan(lib, allowed, start, goal, p, "numba")
        assert fast.steps == ref.steps and fast.cost == ref.cost, seed
        assert (fast.reached, fast.expansions, fast.message) == (
            ref.reached,
            ref.expansions,
            ref.message,
        ), seed
        np.testing.assert_array_equal(fast.positions, ref.positions)
        key = "reached" if ref.reached else "budget" if "budget" in ref.message else "unreached"
        seen[key] += 1
    return seen


def test_engines_return_the_same_plans_on_random_cases():
    """Node for node the same search: equal plans on 240 random cases of both tasks' goals."""
    seen = check_engines_agree(range(240))
    assert seen["reached"] >= 40 and seen["budget"] >= 40 and seen["unreached"] >= 20, seen


@pytest.mark.slow
def test_engines_return_the_same_plans_on_many_larger_cases():
    """As above on 1,500 cases of libraries up to 32 actions x 24 control points."""
    seen = check_engines_agree(range(1000, 2500), max_a=32, max_t=24)
    assert seen["reached"] >= 300 and seen["budget"] >= 300, seen


def test_action_penalties_steer_the_plan_to_the_actions_that_cost_less(engine):
    # one action reaches the goal in one 20 cm step; two 10 cm steps of another reach it too
    lib = np.zeros((2, 1, 3))
    lib[0, 0] = [0.20, 0.0, 0.0]
    lib[1, 0] = [0.10, 0.0, 0.0]
    goal = START + [0.20, 0.0, 0.0]
    allowed = np.ones(2, bool)
    plain = plan(lib, allowed, START, goal, EXACT, engine)
    assert plain.steps == [(0, 1)]
    # a step of action 0 costs 0.2 m more: two of action 1 (2 x 0.02 action cost) are cheaper
    risky = plan(lib, allowed, START, goal, params_with(d_max=3, grid=1e-7,
                 action_penalty=(0.2, 0.0)), engine)  # fmt: skip
    assert risky.steps == [(1, 1), (1, 1)] and risky.reached
    assert risky.cost == pytest.approx(0.2 + 2 * BASE.action_cost)
    # penalties that are the same for every action change nothing
    even = plan(lib, allowed, START, goal, params_with(d_max=3, grid=1e-7,
                action_penalty=(0.01, 0.01)), engine)  # fmt: skip
    assert even.steps == plain.steps


def test_action_penalties_are_checked():
    with pytest.raises(ValueError, match="action_penalty >= 0"):
        params_with(action_penalty=(0.1, -0.01))
    with pytest.raises(ValueError, match="action_penalty >= 0"):
        params_with(action_penalty=(float("nan"),))
    lib = np.zeros((3, 2, 3))
    lib[..., 0] = 0.05
    with pytest.raises(ValueError, match=r"one cost per action symbol \(3\), got 2"):
        plan(lib, np.ones(3, bool), START, START + 0.1, params_with(action_penalty=(0.1, 0.1)))
