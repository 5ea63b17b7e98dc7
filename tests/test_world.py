"""The batched world's contract: determinism, batch = one robot at a time, input checks."""

import numpy as np
import pytest

from vsr_sim_pkg import physics
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

TERRAINS = ["flat", "hilly-1-10-0", "steppy-1-10-3", "uphill-20", "downhill-10"]


def _actuation(n_robots: int, n_voxels: int, steps: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(steps, n_robots, n_voxels))


def _trajectory(
    shape: str, sensors: str, terrains: list[str], act: np.ndarray, springs: str = "explicit"
) -> tuple:
    morphology = parse_morphology(shape)
    world = BatchWorld(
        morphology,
        parse_sensor_config(sensors, morphology),
        [build_terrain(t) for t in terrains],
        SimOptions(springs=springs),
    )
    readings, centres = [world.observations()], [world.centre.copy()]
    for a in act:
        readings.append(world.step(a))
        centres.append(world.centre.copy())
    return np.array(readings), np.array(centres), world.state.copy()


@pytest.mark.parametrize("springs", ["explicit", "soft"])
@pytest.mark.parametrize(
    ("shape", "sensors"), [("biped-4x3", "spined-touch-sighted"), ("worm-5x2", "uniform")]
)
def test_batch_is_bit_identical_to_one_robot_at_a_time(
    shape: str, sensors: str, springs: str
) -> None:
    """Five robots run the kernels' robot-innermost loops (a batch of at least
    physics.ROBOT_INNER_MIN), one robot and a batch of two their robot-by-robot loops: the same
    floats in every case."""
    assert len(TERRAINS) >= physics.ROBOT_INNER_MIN > 2
    n_vox = parse_morphology(shape).n_voxels
    act = _actuation(len(TERRAINS), n_vox, 400)
    batch_readings, batch_centres, _ = _trajectory(shape, sensors, TERRAINS, act, springs)
    pair_readings, pair_centres, _ = _trajectory(shape, sensors, TERRAINS[:2], act[:, :2], springs)
    for b, terrain in enumerate(TERRAINS):
        readings, centres, _ = _trajectory(shape, sensors, [terrain], act[:, b : b + 1], springs)
        assert np.array_equal(readings[:, 0], batch_readings[:, b]), terrain
        assert np.array_equal(centres[:, 0], batch_centres[:, b]), terrain
        if b < 2:
            assert np.array_equal(readings[:, 0], pair_readings[:, b]), terrain
            assert np.array_equal(centres[:, 0], pair_centres[:, b]), terrain


def test_same_inputs_give_the_same_trajectory() -> None:
    act = _actuation(2, 10, 300, seed=7)
    first = _trajectory("biped-4x3", "spined-touch-sighted", ["hilly-1-10-1"] * 2, act)
    second = _trajectory("biped-4x3", "spined-touch-sighted", ["hilly-1-10-1"] * 2, act)
    for a, b in zip(first, second, strict=True):
        assert np.array_equal(a, b)


def test_reset_rebuilds_the_initial_state() -> None:
    morphology = parse_morphology("biped-4x3")
    world = BatchWorld(
        morphology, parse_sensor_config("spined-touch-sighted", morphology), [build_terrain("flat")]
    )
    first = world.reset()
    state = world.state.copy()
    for _ in range(50):
        world.step(np.ones((1, 10)))
    assert np.array_equal(world.reset(), first)
    assert np.array_equal(world.state, state)
    assert world.t == 0.0 and world.steps == 0


def test_placement() -> None:
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    for name in TERRAINS:
        terrain = build_terrain(name)
        world = BatchWorld(morphology, sensors, [terrain])
        corners = world.corners[0]
        assert corners[..., 0].min() == pytest.approx(11.0)
        # the smallest gap between a voxel's bottom and the terrain under its centre is 1.0
        gaps = [
            corners[v, :2, 1].mean() - terrain.height_at(world.voxel_centre[0, v, 0])
            for v in range(morphology.n_voxels)
        ]
        assert min(gaps) == pytest.approx(1.0, abs=1e-9), name


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actuation_is_rejected(bad: float) -> None:
    morphology = parse_morphology("worm-5x2")
    world = BatchWorld(
        morphology, parse_sensor_config("uniform", morphology), [build_terrain("flat")]
    )
    act = np.zeros((1, 10))
    act[0, 3] = bad
    with pytest.raises(VsrInputError, match="actuation value"):
        world.step(act)


def test_wrong_actuation_shape_is_rejected() -> None:
    morphology = parse_morphology("worm-5x2")
    world = BatchWorld(
        morphology, parse_sensor_config("uniform", morphology), [build_terrain("flat")] * 2
    )
    with pytest.raises(VsrInputError, match=r"\(2, 10\)"):
        world.step(np.zeros((1, 10)))


def _arrays(args) -> list[np.ndarray]:
    """The arrays among a kernel's arguments, tuples flattened (as numba passes them)."""
    out = []
    for a in args:
        if isinstance(a, tuple):
            out += _arrays(a)
        elif isinstance(a, np.ndarray) and a.size:
            out.append(a)
    return out


@pytest.mark.parametrize(
    "options, sensors",
    [
        (SimOptions(), "spined-touch-sighted"),
        (SimOptions(springs="soft", touch_window_s=0.25), "uniform"),
        (SimOptions(springs="dyn4j", bodies="squares"), "spined-touch-sighted"),
    ],
)
def test_the_kernels_arrays_never_overlap(options: SimOptions, sensors: str) -> None:
    """``physics.advance``'s batch kernels and ``physics.sense`` are compiled ``noalias``
    (``jit_cache.NO_ALIAS``): an overlap among their arrays would be undefined, not merely slow.
    Every array a world passes to ``advance`` or ``sense`` is its own memory (``advance`` hands
    its batch kernels distinct rows of these)."""
    morphology = parse_morphology("biped-4x3")
    world = BatchWorld(morphology, parse_sensor_config(sensors, morphology),
                       [build_terrain("hilly-1-10-0")] * 3, options)  # fmt: skip
    state, seg, touched, model, sensing, obs_index, obs = world.kernel_arguments()
    for kernel, args in (("advance", (state, seg, touched, world.actuation, *model)),
                         ("sense", (state, seg, touched, sensing, obs_index, obs))):  # fmt: skip
        arrays = _arrays(args)
        assert len(arrays) > 15
        shared = [(i, j) for i in range(len(arrays)) for j in range(i)
                  if np.may_share_memory(arrays[i], arrays[j])]  # fmt: skip
        assert not shared, f"{kernel}: arguments {shared} share memory"


def test_the_physics_kernel_refuses_scratch_of_another_batch() -> None:
    """``advance`` writes its scratch robot by robot: scratch sized for fewer robots would be
    written past its end, so it is refused before the state changes."""
    morphology = parse_morphology("worm-5x2")
    world = BatchWorld(
        morphology, parse_sensor_config("uniform", morphology), [build_terrain("flat")] * 2
    )
    state, seg, touched, model, *_ = world.kernel_arguments()
    m = world.model
    small = physics.advance_work(m.n_bodies, m.n_members, m.spring_k.shape[0], m.rope_a.shape[0], 1)
    before = state.copy()
    with pytest.raises(ValueError, match="work is not advance_work"):
        physics.advance(state, seg, touched, np.zeros((2, 10)), *model[:-1], small)
    np.testing.assert_array_equal(state, before)


def test_the_physics_kernel_refuses_disc_room_for_box_contacts() -> None:
    """The dyn4j springs' boxes hold up to ``BOX_CONTACTS`` contacts a member: scratch with
    room for one (the discs') is refused, as scratch of another batch is."""
    morphology = parse_morphology("worm-5x2")
    world = BatchWorld(
        morphology, parse_sensor_config("uniform", morphology), [build_terrain("flat")] * 2,
        SimOptions(springs="dyn4j"),
    )  # fmt: skip
    state, seg, touched, model, *_ = world.kernel_arguments()
    m = world.model
    args = (m.n_bodies, m.n_members, m.spring_k.shape[0], m.rope_a.shape[0], 2)
    assert physics.contact_room(m.n_members, 2, True) == physics.BOX_CONTACTS * m.n_members * 2
    before = state.copy()
    with pytest.raises(ValueError, match="work is not advance_work"):
        physics.advance(state, seg, touched, np.zeros((2, 10)), *model[:-1],
                        physics.advance_work(*args, boxes=False))  # fmt: skip
    np.testing.assert_array_equal(state, before)
    physics.advance(state, seg, touched, np.zeros((2, 10)), *model[:-1],
                    physics.advance_work(*args, boxes=True))  # fmt: skip
    assert not np.array_equal(state, before)  # the room the world allocates is accepted


def test_the_physics_kernel_refuses_scratch_without_room_for_the_welds() -> None:
    """The squares model's passes keep each weld's geometry for the substep in the scratch: one
    without room for the welds (``n_welds`` left out) is refused before the state changes."""
    morphology = parse_morphology("worm-5x2")
    world = BatchWorld(
        morphology, parse_sensor_config("uniform", morphology), [build_terrain("flat")],
        SimOptions(springs="dyn4j", bodies="squares"),
    )  # fmt: skip
    state, seg, touched, model, *_ = world.kernel_arguments()
    m = world.model
    args = (m.n_bodies, m.n_members, m.spring_k.shape[0], m.rope_a.shape[0], 1,
            m.joint_list.shape[0] // 2, m.diagonal_a.shape[0], True)  # fmt: skip
    assert m.weld_a.shape[0] > 1
    before = state.copy()
    with pytest.raises(ValueError, match="work is not advance_work"):
        physics.advance(state, seg, touched, np.zeros((1, 10)), *model[:-1],
                        physics.advance_work(*args))  # fmt: skip
    np.testing.assert_array_equal(state, before)
    physics.advance(state, seg, touched, np.zeros((1, 10)), *model[:-1],
                    physics.advance_work(*args, n_welds=m.weld_a.shape[0]))  # fmt: skip
    assert not np.array_equal(state, before)


def test_actuation_is_clipped_to_the_unit_interval() -> None:
    morphology = parse_morphology("box-2x2")
    sensors = parse_sensor_config("uniform", morphology)
    worlds = [BatchWorld(morphology, sensors, [build_terrain("flat")]) for _ in range(2)]
    for _ in range(100):
        worlds[0].step(np.full((1, 4), 5.0))
        worlds[1].step(np.full((1, 4), 1.0))
    assert np.array_equal(worlds[0].state, worlds[1].state)


def test_bad_options_are_rejected() -> None:
    with pytest.raises(VsrInputError, match="substeps"):
        SimOptions(substeps=0)
    with pytest.raises(VsrInputError, match="vision angles"):
        SimOptions(vision_angles="sideways")
    with pytest.raises(VsrInputError, match="touch_window_s"):
        SimOptions(touch_window_s=float("nan"))


def test_touch_window_switch_averages_touch() -> None:
    morphology = parse_morphology("box-1x1")
    sensors = parse_sensor_config("uniform-touch", morphology)
    world = BatchWorld(
        morphology, sensors, [build_terrain("flat")], SimOptions(touch_window_s=0.25)
    )
    readings = [world.step(np.zeros((1, 1)))[0, 0] for _ in range(120)]
    # the box falls 1 m (about 27 steps), then rests: the averaged touch ramps up over 15 steps
    ramp = [r for r in readings if 0.0 < r < 1.0]
    assert len(ramp) >= 10 and readings[-1] == 1.0


def test_vectorizable_tanh_matches_libm() -> None:
    import math

    from vsr_sim_pkg.numerics import tanh as _tanh

    xs = np.concatenate([np.linspace(-30, 30, 20001), np.geomspace(1e-12, 1, 200)])
    worst = max(abs(_tanh(float(x)) - math.tanh(float(x))) for x in np.concatenate([xs, -xs]))
    assert worst <= 4.5e-16


def test_tanh_scales_by_exact_powers_of_two() -> None:
    """The exponent-bits 2^k that lets tanh's loops vectorize is the exact power for every k
    a double can hold (a wrong bit pattern here would shift every activation by a factor)."""
    from numba import njit

    from vsr_sim_pkg.numerics import _exp2_integral

    @njit
    def powers(ks):
        out = np.empty_like(ks)
        for i in range(ks.size):
            out[i] = _exp2_integral(ks[i])
        return out

    ks = np.arange(-1022, 1024, dtype=np.float64)
    assert np.array_equal(powers(ks), np.ldexp(1.0, ks.astype(np.int64)))
