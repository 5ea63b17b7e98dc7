"""The dyn4j springs (``SimOptions(springs="dyn4j")``): 2D-VSR-Sim's voxel as dyn4j 3.3 solves
it: 18 joints a voxel, each as stiff as dyn4j's ``DistanceJoint`` makes it from the joint's
effective mass at every step, and corner squares that meet the terrain as boxes.

What they are checked against: dyn4j's formula written out here from the bodies' masses and
lever arms (not from the kernel), box contacts on a step's edge, 2D-VSR-Sim's flat heights
(§9, tighter than the other models meet them) and every reference ensemble quantity, matched
or missed as measured (README, "Physics model").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsr_controller_pkg.open_loop import parse_open_loop
from vsr_evolution_pkg.evolution.ensembles import run_ensemble
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
from vsr_sim_pkg import physics
from vsr_sim_pkg.episode import run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.voxel_model import VoxelParams, build_robot_model
from vsr_sim_pkg.world import BatchWorld, SimOptions

DYN4J = SimOptions(springs="dyn4j")
N_RUNS = 30


def test_a_voxel_has_2d_vsr_sims_18_joints() -> None:
    """8 side joints (two a side), 8 side-cross ones (a corner to the facing square's far
    corner, sqrt(1.2² + 0.6²) at rest), 2 central diagonals; the anchors' offsets from their
    squares' centres: (±0.6, ±0.6) on the sides, 0 on the diagonals."""
    one = parse_morphology("1")
    plain = build_robot_model(one)
    full = build_robot_model(one, side_cross=True)
    assert (len(plain.spring_k), len(full.spring_k)) == (10, 18)
    cross = full.spring_len[plain.n_paired_springs : plain.n_paired_springs + 8]
    np.testing.assert_allclose(cross[:, 1], math.sqrt(1.2**2 + 0.6**2))
    np.testing.assert_allclose(np.abs(full.spring_off_a[:16, 2:]), 0.6)
    np.testing.assert_array_equal(full.spring_off_a[16:, 2:], 0.0)
    # the side springs and the diagonals are the same in both, in the same places
    np.testing.assert_array_equal(full.spring_len[:8], plain.spring_len[:8])
    np.testing.assert_array_equal(full.spring_len[16:], plain.spring_len[8:])
    with pytest.raises(VsrInputError, match=r"'squares' needs springs 'soft' or 'dyn4j'"):
        SimOptions(bodies="squares")
    assert SimOptions(springs="dyn4j", bodies="squares").substeps == 1


def _dyn4j_joint(ra: np.ndarray, rb: np.ndarray, n: np.ndarray, stretch: float, h: float):
    """dyn4j 3.3's ``DistanceJoint.initializeConstraints`` for two corner squares: (γ, bias)."""
    p = VoxelParams()
    inertia = p.corner_mass_kg * 2 * p.mass_side_m**2 / 12  # a square about its centre
    cross_a = ra[0] * n[1] - ra[1] * n[0]
    cross_b = rb[0] * n[1] - rb[1] * n[0]
    m = 1 / (2 / p.corner_mass_kg + (cross_a**2 + cross_b**2) / inertia)
    w = 2 * math.pi * p.spring_hz
    k, d = m * w * w, 2 * m * p.spring_damping_ratio * w
    gamma = 1 / (h * (d + h * k))
    return gamma, stretch * h * k * gamma


@pytest.mark.parametrize("angle", [0.0, 0.3, -1.1])
def test_each_joints_stiffness_is_dyn4js_from_its_effective_mass(angle: float) -> None:
    """One voxel's squares (the squares model: each its own body), turned by ``angle``; every
    joint's γ and bias from the kernel equal dyn4j's, computed from the lever arms here."""
    model = build_robot_model(parse_morphology("1"), side_cross=True, squares=True)
    n_spr = len(model.spring_k)
    h = 1 / 60
    px = model.body_rest_pos[:, :1].copy() + 0.05 * np.arange(4)[:, None]  # not at rest
    py = model.body_rest_pos[:, 1:].copy()
    rc = np.full((4, 1), math.cos(angle))
    rs = np.full((4, 1), math.sin(angle))
    rest = model.spring_len[:, 1:2].copy()
    gammas = {}
    for lever, springs in ((0.75 / 0.6**2, "dyn4j"), (0.0, "soft")):
        out = [np.zeros((n_spr, 1)) for _ in range(7)]
        for sp in range(n_spr):
            ia, ib = model.spring_body_a[sp], model.spring_body_b[sp]
            physics._joint_geometry(
                px, py, rc, rs, ia, ib, 0, sp,
                (*model.spring_off_a[sp, :2], *model.spring_off_b[sp, :2]),
                (*model.spring_off_a[sp, 2:], *model.spring_off_b[sp, 2:]), rest,
                h, model.spring_k[sp], model.spring_c[sp], lever,
                model.body_inv_mass[ia], model.body_inv_inertia[ia], model.body_inv_mass[ib],
                model.body_inv_inertia[ib], *out,
            )  # fmt: skip
            rot = np.array(
                [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
            )
            ra, rb = rot @ model.spring_off_a[sp, 2:], rot @ model.spring_off_b[sp, 2:]
            a = np.array([px[ia, 0], py[ia, 0]]) + rot @ model.spring_off_a[sp, :2]
            b = np.array([px[ib, 0], py[ib, 0]]) + rot @ model.spring_off_b[sp, :2]
            length = float(np.linalg.norm(b - a))
            gamma, bias = _dyn4j_joint(ra, rb, (b - a) / length, length - rest[sp, 0], h)
            if springs == "soft":  # the nominal stiffness: dyn4j's for a joint between centres
                gamma, bias = _dyn4j_joint(0 * ra, 0 * rb, (b - a) / length,
                                           length - rest[sp, 0], h)  # fmt: skip
            np.testing.assert_allclose(out[4][sp, 0], gamma, rtol=1e-12, err_msg=f"{springs} {sp}")
            np.testing.assert_allclose(out[5][sp, 0], bias, rtol=1e-9, atol=1e-15)
        gammas[springs] = out[4][:, 0]
    # a side joint, anchored at its squares' corners, is softer (0.4 of the nominal k when the
    # squares are square to it: γ ≈ 2.5×); a central diagonal, anchored at their centres, is not
    assert 2.0 < gammas["dyn4j"][0] / gammas["soft"][0] < 3.0
    np.testing.assert_array_equal(gammas["dyn4j"][16:], gammas["soft"][16:])


def _square_contacts(tx: list, ty: list, centre: tuple, angle: float) -> list:
    """The box contacts of one unrotated-at-rest corner square (half-side 0.6) of a body
    centred on it, turned by ``angle``: (lever x, lever y, gap, normal x, normal y) each."""
    tx, ty = np.array(tx, dtype=float), np.array(ty, dtype=float)
    hi = len(tx) - 1
    w_i = np.zeros((5, physics.BOX_CONTACTS), dtype=np.int64)
    w = np.zeros((11, physics.BOX_CONTACTS))
    zero = np.zeros((1, 1))
    s = physics._locate(tx, 0, hi, 0, centre[0])
    n = physics._box_contacts(
        tx, ty, 0, hi, s, 0, 0, 0, centre[0], centre[1], 0.0, 0.0, math.cos(angle),
        math.sin(angle), 0.6, 0.25, w_i, w, 0, np.ones(1), np.ones(1), zero, zero, zero,
        1 / 60, 0.2, 2.0, 1.0, 0.1,
    )  # fmt: skip
    rows = (physics.CF_QX, physics.CF_QY, physics.CF_NX, physics.CF_NY)
    gaps = [-(w[physics.CF_TARGET, q] * (1 / 60) / 0.2) for q in range(n)]  # penetrations here
    return [(w[rows[0], q], w[rows[1], q], gaps[q], w[rows[2], q], w[rows[3], q]) for q in range(n)]


def test_a_square_meets_the_terrain_as_a_box() -> None:
    """Flat: an unrotated square 1 cm deep rests on its two lower corners; turned by 0.3 rad,
    on its lowest one. On a step's edge (the square 0.2 m past it, its left half over the
    drop): its lower right corner on the step's top, and the step's edge against its bottom
    face, both along the vertical (a disc would roll off the edge)."""
    flat = _square_contacts([0.0, 100.0], [0.0, 0.0], (50.0, 0.59), 0.0)
    assert sorted(round(q[0], 9) for q in flat) == [-0.6, 0.6]
    for _qx, qy, gap, nx, ny in flat:
        assert (qy, nx, ny) == pytest.approx((-0.6, 0.0, 1.0)) and gap == pytest.approx(-0.01)
    low = 0.6 * (math.cos(0.3) + math.sin(0.3)) - 0.01  # the lowest corner 1 cm deep
    (turned,) = _square_contacts([0.0, 100.0], [0.0, 0.0], (50.0, low), 0.3)
    assert turned[2:] == pytest.approx((-0.01, 0.0, 1.0))
    step = _square_contacts([0.0, 10.0, 10.0, 20.0], [0.0, 0.0, 1.0, 1.0], (10.2, 1.59), 0.0)
    levers = sorted((round(q[0], 9), round(q[1], 9)) for q in step)
    assert levers == [(-0.2, -0.59), (0.6, -0.6)], step  # the edge, the right corner
    for _qx, _qy, gap, nx, ny in step:
        assert (gap, nx, ny) == pytest.approx((-0.01, 0.0, 1.0))


@pytest.mark.parametrize(("f", "y10"), [(0.0, 10.020), (1.0, 9.417), (-1.0, 10.601)])
def test_the_flat_biped_stands_at_2d_vsr_sims_heights(f: float, y10: float) -> None:
    """2D-VSR-Sim's biped-4x3 on flat under constant f, centre y at 10 s (§9): within 0.03 m
    (measured 10.031, 9.420, 10.583; the soft and explicit springs' 10.056 and 9.373 are
    outside); x stays at its start."""
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    world = BatchWorld(morphology, sensors, [build_terrain("flat")], DYN4J)
    result = run_episode(world, parse_open_loop(f"constant:{f}", morphology), 10.0)
    x, y = result.centre[-1, 0]
    assert abs(y - y10) < 0.03, (f, y)
    assert abs(x - 17.0) < 0.05, (f, x)


def test_a_batch_is_its_robots_alone_bit_for_bit() -> None:
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    terrains = ["flat", "hilly-1-10-0", "steppy-1-10-0", "flat", "hilly-1-10-1"]
    controller = parse_open_loop("sinusoid:1.5:0.7", morphology)
    batch = BatchWorld(morphology, sensors, [build_terrain(t) for t in terrains], DYN4J)
    together = run_episode(batch, controller, 3.0)
    for b, name in enumerate(terrains[:3]):
        alone = BatchWorld(morphology, sensors, [build_terrain(name)], DYN4J)
        single = run_episode(alone, controller, 3.0)
        np.testing.assert_array_equal(together.centre[:, b], single.centre[:, 0], name)
    stepped = run_episode(batch, controller, 3.0, compiled=False)
    np.testing.assert_array_equal(stepped.centre, together.centre)


def _ensemble(shape: str, controller: str, terrain: str, duration: float, substeps: int,
              bodies: str) -> dict:  # fmt: skip
    spec = EpisodeSpec(morphology=shape, terrain=terrain, duration_s=duration,
                       controller=controller, t_start_s=5.0, springs="dyn4j",
                       substeps=substeps, bodies=bodies)  # fmt: skip
    return run_ensemble(spec, N_RUNS, perturb_m=1e-7, at_s=[10.0], threads=1)


def _within(stat: dict, mean: float, sd: float) -> bool:
    """As ``test_soft_springs._matches``: one 2D-VSR-Sim sd, and two standard errors."""
    return abs(stat["mean"] - mean) <= sd + 2.0 * math.sqrt((sd**2 + stat["sd"] ** 2) / N_RUNS)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("bodies", "substeps", "missed"),
    [
        ("vertices", 1, {"1 Hz y(10)", "steppy x(10)", "steppy y(10)"}),
        ("vertices", 4, set()),
        ("squares", 4, set()),
    ],
)
def test_the_reference_means_the_dyn4j_springs_match(
    bodies: str, substeps: int, missed: set
) -> None:
    """Every reference quantity, matched or not, as measured (README, "Physics model"). At
    dyn4j's step: the worms' v_x and x at 10 s and the 2 Hz worm's height are matched (1.24 and
    0.14 against 1.113 ± 0.188 and 0.122 ± 0.220), the 1 Hz worm's height (9.09 against
    8.512 ± 0.201) and the steppy biped (17.11, 5.02 against 17.486 ± 0.123, 4.993 ± 0.008)
    not. At 4 substeps all eight, with the 2 Hz worm's spread of the same order; in the
    squares model (dyn4j's island order) both worms' spreads. A change that moves any of them
    fails here, and the README's table must then say so."""
    fast = _ensemble("worm-5x2", f"sinusoid:2:{math.pi / 2}", "flat", 20.0, substeps, bodies)
    slow = _ensemble("worm-5x2", f"sinusoid:1:{math.pi / 4}", "flat", 20.0, substeps, bodies)
    biped = _ensemble("biped-4x3", "constant:0", "steppy-1-10-0", 10.0, substeps, bodies)
    assert (fast["springs"], fast["substeps"]) == ("dyn4j", substeps)
    at10 = {name: out["centre_at"]["10"] for name, out in (("2", fast), ("1", slow), ("b", biped))}
    matched = {
        "2 Hz v_x": _within(fast["vx"], 1.113, 0.188),
        "2 Hz x(10)": _within(at10["2"]["x"], 28.863, 1.597),
        "2 Hz y(10)": _within(at10["2"]["y"], 8.840, 0.533),
        "1 Hz v_x": _within(slow["vx"], 0.122, 0.220),
        "1 Hz x(10)": _within(at10["1"]["x"], 21.645, 2.708),
        "1 Hz y(10)": _within(at10["1"]["y"], 8.512, 0.201),
        "steppy x(10)": _within(at10["b"]["x"], 17.486, 0.123),
        "steppy y(10)": _within(at10["b"]["y"], 4.993, 0.008),
    }
    assert {name for name, ok in matched.items() if not ok} == missed, (fast, slow, biped)
    if substeps == 4:
        assert fast["vx"]["sd"] > 0.188 / 3  # a spread of 2D-VSR-Sim's order
    if bodies == "squares":
        assert slow["vx"]["sd"] > 0.220 / 3
