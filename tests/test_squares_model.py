"""The squares model (``SimOptions(bodies="squares")``): every corner square its own body as in
2D-VSR-Sim, the welds joints, the diagonal squares at a vertex colliding, each robot solved in
dyn4j's island order. Its structure, its refusals, its guarantees (batch independence, welds
that hold) and its ensembles' spread against 2D-VSR-Sim's (docs/simulator.md, "Reference
ensembles")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_soft_springs import N_RUNS, WORM_1HZ_VX, WORM_2HZ_VX, _ensemble, _matches

from vsr_controller_pkg.open_loop import parse_open_loop
from vsr_sim_pkg import physics
from vsr_sim_pkg.episode import run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import BODY_MODELS
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.voxel_model import build_robot_model
from vsr_sim_pkg.world import BODIES, BatchWorld, SimOptions

SQUARES = SimOptions(springs="soft", bodies="squares")


def test_the_biped_has_a_body_per_square_its_welds_and_its_diagonals() -> None:
    """biped-4x3: 40 squares; 6 horizontal and 6 vertical neighbour pairs, two welds each; the
    8 grid vertices shared by diagonal voxels (6 between the upper rows, one at each leg)."""
    model = build_robot_model(parse_morphology("biped-4x3"), squares=True)
    assert model.squares and not build_robot_model(parse_morphology("biped-4x3")).squares
    assert model.n_bodies == model.n_members == 40
    np.testing.assert_array_equal(model.member_body, np.arange(40))
    assert len(model.weld_a) == 24 and len(model.diagonal_a) == 8
    # each weld is anchored at its right or upper square's centre, 1.2 m away along an axis
    assert (
        sorted(map(tuple, np.abs(model.weld_anchor).round(12)))
        == [(0.0, 1.2)] * 12 + [(1.2, 0.0)] * 12
    )
    # a diagonal pair is two squares 1.2 m apart on both axes: touching at a corner
    gap = model.body_rest_pos[model.diagonal_b] - model.body_rest_pos[model.diagonal_a]
    np.testing.assert_allclose(np.abs(gap), 1.2)
    n_joints = len(model.spring_k) + len(model.rope_a) + len(model.weld_a)
    ids, counts = np.unique(model.joint_list, return_counts=True)
    np.testing.assert_array_equal(ids, np.arange(n_joints))
    assert (counts == 2).all()  # each joint is an edge of both its bodies
    # a body's edges in the order the joints are added: voxel 0's springs, its ropes, ...
    first = model.joint_list[model.joint_ptr[0] : model.joint_ptr[1]]
    assert first[0] < len(model.spring_k) and first[-1] >= len(model.spring_k)


def test_bad_bodies_are_refused_with_what_is_allowed() -> None:
    with pytest.raises(VsrInputError, match=r"bodies 'cubes': allowed are vertices, squares"):
        SimOptions(springs="soft", bodies="cubes")
    with pytest.raises(
        VsrInputError, match=r"'squares' needs springs 'soft' or 'dyn4j', not 'explicit'"
    ):
        SimOptions(bodies="squares")
    assert BODY_MODELS == BODIES == ("vertices", "squares")  # the CLI names them without numba
    assert SimOptions().bodies == "vertices"


def test_the_island_order_visits_every_joint_once_and_follows_the_contacts() -> None:
    """dyn4j's depth-first walk: every joint once; the first body's joints first, in the order
    added; a diagonal contact between two squares makes the walk reach the second square's
    joints earlier, so the order changes with the contacts."""
    model = build_robot_model(parse_morphology("worm-2x2"), squares=True)
    island = model.island
    n_joints = len(model.joint_list) // 2
    none = np.zeros(0, dtype=np.int64)

    def order(diagonals: list[tuple[int, int]]) -> np.ndarray:
        work = physics.advance_work(model.n_bodies, model.n_members, len(model.spring_k),
                                    len(model.rope_a), 1, n_joints,
                                    len(model.diagonal_a))  # fmt: skip
        w_isl_i = work[9]  # advance_work's island order
        for q, (a, b) in enumerate(diagonals):
            w_isl_i[6:9, q] = a, b, 0
        n_j, n_co = physics._island_order(model.n_bodies, island, 0, none, none, 0, 0,
                                          len(diagonals), w_isl_i)  # fmt: skip
        assert n_j == n_joints and n_co == len(diagonals)
        return w_isl_i[0, :n_j].copy()

    plain = order([])
    assert sorted(plain) == list(range(n_joints))
    edges = model.joint_list[model.joint_ptr[0] : model.joint_ptr[1]]
    np.testing.assert_array_equal(plain[: len(edges)], edges)
    a, b = int(model.diagonal_a[0]), int(model.diagonal_b[0])  # voxel 0's TR, voxel 3's BL
    touching = order([(a, b)] if a == 0 else [(0, b)])
    assert sorted(touching) == list(range(n_joints)) and not np.array_equal(touching, plain)


def _biped_worlds(shifts: list[float]) -> tuple:
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    ground = build_terrain("hilly-1-10-0")
    batch = BatchWorld(morphology, sensors, [ground] * len(shifts), SQUARES,
                       start_shifts_m=shifts)  # fmt: skip
    alone = [BatchWorld(morphology, sensors, [ground], SQUARES, start_shifts_m=[s]) for s in shifts]
    return morphology, batch, alone


def test_a_batch_is_its_robots_alone_and_the_welds_hold() -> None:
    """Each robot walks its own island: a batch of three is each robot alone, bit for bit, in
    the compiled and the stepped loop; after 4 s of gait the welded squares are still 1.2 m
    apart and aligned: solved iteratively, as dyn4j's, a weld yields under the gait's loads
    (1.6 cm and 2.2° at most here: without dyn4j's position passes, a Baumgarte bias
    corrects it), but it does not come apart."""
    morphology, batch, alone = _biped_worlds([0.0, 1e-7, 0.5])
    controller = parse_open_loop("sinusoid:1.5:0.7", morphology)
    together = run_episode(batch, controller, 4.0)
    for b, world in enumerate(alone):
        single = run_episode(world, controller, 4.0)
        np.testing.assert_array_equal(together.centre[:, b], single.centre[:, 0])
    stepped_world = _biped_worlds([0.0, 1e-7, 0.5])[1]
    stepped = run_episode(stepped_world, controller, 4.0, compiled=False)
    np.testing.assert_array_equal(stepped.centre, together.centre)
    m = batch.model
    px, py, c, s = (batch.state[k] for k in (physics.S_PX, physics.S_PY, physics.S_COS,
                                              physics.S_SIN))  # fmt: skip
    ax, ay = m.weld_anchor[:, 0:1], m.weld_anchor[:, 1:2]
    wa, wb = m.weld_a, m.weld_b
    drift = np.hypot(px[wb] - px[wa] - (c[wa] * ax - s[wa] * ay),
                     py[wb] - py[wa] - (s[wa] * ax + c[wa] * ay))  # fmt: skip
    assert drift.max() < 0.03, drift.max()
    twist = np.abs(np.arctan2(s[wb] * c[wa] - c[wb] * s[wa], c[wb] * c[wa] + s[wb] * s[wa]))
    assert twist.max() < 0.06, twist.max()
    assert np.isfinite(together.centre).all() and np.ptp(together.centre[:, 0, 0]) > 0.5


@pytest.mark.slow
def test_the_worms_ensembles_spread_as_in_2d_vsr_sim() -> None:
    """The island order's changes with the contacts spread the ensembles as 2D-VSR-Sim's: v_x
    0.95 ± 0.52 and -0.06 ± 0.10 (against 1.113 ± 0.188 and 0.122 ± 0.220) where the vertices
    model's fixed order gives the 1 Hz gait ± 0.034; the means stay within one 2D-VSR-Sim sd."""
    fast = _ensemble("worm-5x2", f"sinusoid:2:{math.pi / 2}", "flat", 20.0, [10.0],
                     bodies="squares")  # fmt: skip
    slow = _ensemble("worm-5x2", f"sinusoid:1:{math.pi / 4}", "flat", 20.0, [10.0],
                     bodies="squares")  # fmt: skip
    assert fast["bodies"] == "squares" and fast["n"] == N_RUNS
    assert _matches(fast["vx"], WORM_2HZ_VX) and _matches(slow["vx"], WORM_1HZ_VX), (fast, slow)
    for out, (_, sd) in ((fast, WORM_2HZ_VX), (slow, WORM_1HZ_VX)):
        assert sd / 4 < out["vx"]["sd"] < 4 * sd, out["vx"]  # a spread of the same order
    fixed = _ensemble("worm-5x2", f"sinusoid:1:{math.pi / 4}", "flat", 20.0, [10.0])
    assert fixed["vx"]["sd"] < WORM_1HZ_VX[1] / 4 < slow["vx"]["sd"]
