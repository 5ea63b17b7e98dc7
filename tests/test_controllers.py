"""Neural controllers (paper §3.2, docs/simulator.md §8): sizes, batching, communication,
pruning."""

from itertools import pairwise

import numpy as np
import pytest

from vsr_controller_pkg.controllers import (
    ARCHITECTURES,
    DIRECTIONS,
    CentralizedController,
    DistributedController,
    build_controller,
    controller_params,
    controller_topologies,
    voxel_seed,
)
from vsr_controller_pkg.mlp import MLP, n_params, topology
from vsr_controller_pkg.pruning import PruneSpec, PruningStateError
from vsr_sim_pkg.episode import run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.recording import Recorder
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld

BIPED = parse_morphology("biped-4x3")
STS = parse_sensor_config("spined-touch-sighted", BIPED)
UNIFORM = parse_sensor_config("uniform", BIPED)
SENSORS = {"centralized": STS, "homo-distributed": UNIFORM, "hetero-distributed": STS}


def random_theta(architecture, morphology, sensors, n_layers, n_c, batch, seed=0):
    p = controller_params(architecture, morphology, sensors, n_layers, n_c)
    return np.random.default_rng(seed).uniform(-1, 1, (batch, p))


def readings_sequence(n_steps, batch, n_readings, seed=0):
    """Periodic, sensor-like readings in [0, 1] (distinct per robot and reading)."""
    rng = np.random.default_rng(seed)
    freq = rng.uniform(0.3, 2.0, (batch, n_readings))
    phase = rng.uniform(0, 2 * np.pi, (batch, n_readings))
    t = np.arange(1, n_steps + 1)[:, None, None] / 60.0
    return 0.5 + 0.45 * np.sin(2 * np.pi * freq * t + phase)


def drive(controller, xs):
    return np.stack([controller((k + 1) / 60.0, x) for k, x in enumerate(xs)])


# ------------------------------------------------------------------------------------- sizes
def test_worked_example_of_section_3_2_1() -> None:
    """Figure 2: a 3x1 VSR, two sensors per voxel, one hidden layer of 5 neurons: p = 53."""
    worm = parse_morphology("worm-3x1")
    layout = parse_sensor_config("uniform-area-touch", worm)
    assert layout.n_readings == 6 and worm.n_voxels == 3
    assert n_params((layout.n_readings, 5, worm.n_voxels)) == (6 + 1) * 5 + (5 + 1) * 3 == 53
    # The paper's own networks have hidden layers as wide as the input: 6-6-3.
    assert controller_params("centralized", worm, layout, 1) == (6 + 1) * 6 + (6 + 1) * 3


@pytest.mark.parametrize("n_layers", [0, 1, 2])
@pytest.mark.parametrize("n_c", [0, 1, 2, 3])
def test_parameter_counts_every_architecture_and_topology(n_layers: int, n_c: int) -> None:
    def mlp(n_in, n_out):  # hidden layers as wide as the input
        return (n_in + 1) * n_in * n_layers + (n_in + 1) * n_out

    assert controller_params("centralized", BIPED, STS, n_layers, n_c) == mlp(35, 10)
    # uniform: velocity (2) + touch + area = 4 readings per voxel, plus 4·n_c signals.
    assert controller_params("homo-distributed", BIPED, UNIFORM, n_layers, n_c) == mlp(
        4 + 4 * n_c, 1 + 4 * n_c
    )
    expected = sum(mlp(r + 4 * n_c, 1 + 4 * n_c) for r in STS.readings_per_voxel)
    assert controller_params("hetero-distributed", BIPED, STS, n_layers, n_c) == expected
    assert controller_params("hetero-distributed", BIPED, UNIFORM, n_layers, n_c) == 10 * mlp(
        4 + 4 * n_c, 1 + 4 * n_c
    )
    # Names work as well as objects.
    assert controller_params("centralized", "biped-4x3", "spined-touch-sighted", n_layers) == mlp(
        35, 10
    )


def test_paper_sizes() -> None:
    assert controller_topologies("centralized", BIPED, STS, 1) == ((35, 35, 10),)
    assert controller_params("centralized", BIPED, STS, 1) == 1620
    assert controller_topologies("homo-distributed", BIPED, UNIFORM, 1, 2) == ((12, 12, 9),)
    sizes = controller_topologies("hetero-distributed", BIPED, STS, 0, 2)
    assert len(sizes) == 10 and sizes[0] == topology(STS.readings_per_voxel[0] + 8, 9, 0)


@pytest.mark.parametrize(
    ("call", "fragment"),
    [
        (lambda: controller_params("distributed", BIPED, STS, 1), "'distributed'"),
        (lambda: controller_params("hetero-distributed", BIPED, STS, 1, -1), "-1"),
        (lambda: controller_params("centralized", BIPED, STS, -2), "-2"),
        (lambda: controller_params("homo-distributed", BIPED, STS, 1), "spined-touch-sighted"),
        (lambda: build_controller("centralized", BIPED, STS, 1, 2, np.zeros(1619)), "1620"),
        (lambda: build_controller("hetero-distributed", BIPED, STS, 1, -1, np.zeros(5)), "-1"),
        (lambda: build_controller("homo-distributed", BIPED, STS, 1, 2, np.zeros(273)), "uniform"),
        (lambda: build_controller("ring", BIPED, STS, 1, 2, np.zeros(3)), "'ring'"),
        (
            lambda: build_controller(
                "homo-distributed", BIPED, UNIFORM, 1, 2, np.zeros(273), signal_update="sideways"
            ),
            "sideways",
        ),
        (
            lambda: build_controller(
                "centralized", BIPED, STS, 1, 2, np.zeros(1620), prune="weight:2"
            ),
            "2",
        ),
        (
            lambda: build_controller("centralized", BIPED, STS, 1, 2, np.full(1620, np.nan)),
            "finite",
        ),
    ],
)
def test_bad_input_is_a_vsr_input_error(call, fragment: str) -> None:
    with pytest.raises(VsrInputError) as info:
        call()
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_readings_shape_is_checked() -> None:
    c = build_controller("centralized", BIPED, STS, 0, 2, np.zeros((2, 360)))
    with pytest.raises(VsrInputError, match=r"\[2, 35\]"):
        c(0.1, np.zeros((1, 35)))


# ---------------------------------------------------------------------------------- batching
@pytest.mark.parametrize("architecture", ARCHITECTURES)
@pytest.mark.parametrize("signal_update", ["delayed", "in-place"])
def test_batch_and_single_robot_are_bit_identical(architecture: str, signal_update: str) -> None:
    sensors = SENSORS[architecture]
    batch, steps = 4, 40
    theta = random_theta(architecture, BIPED, sensors, 1, 2, batch, seed=1)
    xs = readings_sequence(steps, batch, sensors.n_readings)
    seeds = [3, 5, 7, 11]
    for spec in ("abs-signal-mean:0.4:neuron", "random:0.3"):
        kw = dict(prune=spec, t_prune_s=20 / 60, signal_update=signal_update)
        together = drive(
            build_controller(architecture, BIPED, sensors, 1, 2, theta, seed=seeds, **kw), xs
        )
        for b in range(batch):
            alone = drive(
                build_controller(architecture, BIPED, sensors, 1, 2, theta[b], seed=seeds[b], **kw),
                xs[:, b : b + 1],
            )
            np.testing.assert_array_equal(together[:, b : b + 1], alone)


# ----------------------------------------------------------------------------- communication
def _neuron(theta: np.ndarray, out: int, bias: float = 0.0, **weights: float) -> None:
    """Set output neuron ``out`` of a 0-hidden-layer voxel network with inputs r, N, E, S, W."""
    names = ["r", *DIRECTIONS]
    n_in = len(names)
    theta[out * (n_in + 1)] = bias
    for name, w in weights.items():
        theta[out * (n_in + 1) + 1 + names.index(name)] = w


OUT = {"a": 0, "N": 1, "E": 2, "S": 3, "W": 4}  # n_c = 1: [a, o_N, o_E, o_S, o_W]


def _pair(shape: str, first: dict, second: dict, signal_update: str = "delayed"):
    """A hetero controller of two voxels with 1 reading each, n_c = 1, no hidden layer."""
    morph = parse_morphology(shape)
    layout = parse_sensor_config("uniform-area", morph)
    assert controller_params("hetero-distributed", morph, layout, 0, 1) == 2 * 30
    theta = np.zeros(60)
    for v, neurons in enumerate((first, second)):
        for out, (bias, weights) in neurons.items():
            _neuron(theta[v * 30 : (v + 1) * 30], OUT[out], bias, **weights)
    return build_controller(
        "hetero-distributed", morph, layout, 0, 1, theta, signal_update=signal_update
    )


def test_signals_are_delayed_by_exactly_one_step() -> None:
    # Worm 2x1: voxel 1 is voxel 0's E neighbour, so it reads voxel 0's o_E in its i_W block.
    c = _pair("worm-2x1", {"E": (0.0, {"r": 1.0}), "W": (-0.5, {})}, {"a": (0.0, {"W": 1.0})})
    r0 = np.linspace(-1, 1, 12)
    acts = np.array([c(k / 60, np.array([[x, 0.3]]))[0] for k, x in enumerate(r0, start=1)])
    expected = np.tanh(np.tanh(np.concatenate([[0.0], r0[:-1]])))  # initial signal 0
    np.testing.assert_allclose(acts[:, 1], expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(acts[:, 0], 0.0)
    np.testing.assert_allclose(c.signals[0, 0], [0, np.tanh(r0[-1]), 0, np.tanh(-0.5)][:4])


def test_in_place_update_sees_the_current_step() -> None:
    c = _pair("worm-2x1", {"E": (0.0, {"r": 1.0})}, {"a": (0.0, {"W": 1.0})}, "in-place")
    r0 = np.linspace(-1, 1, 12)
    acts = np.array([c(k / 60, np.array([[x, 0.3]]))[0] for k, x in enumerate(r0, start=1)])
    np.testing.assert_allclose(acts[:, 1], np.tanh(np.tanh(r0)), rtol=0, atol=1e-15)


def test_in_place_reads_higher_voxels_one_step_late() -> None:
    # Voxel 1 → voxel 0 goes against the update order (voxel 0 is updated first): still delayed.
    c = _pair("worm-2x1", {"a": (0.0, {"E": 1.0})}, {"W": (0.0, {"r": 1.0})}, "in-place")
    r1 = np.linspace(-1, 1, 8)
    acts = np.array([c(k / 60, np.array([[0.0, x]]))[0] for k, x in enumerate(r1, start=1)])
    expected = np.tanh(np.tanh(np.concatenate([[0.0], r1[:-1]])))
    np.testing.assert_allclose(acts[:, 0], expected, rtol=0, atol=1e-15)


def test_vertical_neighbours_and_missing_neighbours_give_zeros() -> None:
    # Grid "1-1": voxel 0 at the bottom, voxel 1 on top (its N neighbour). Voxel 1 sends a
    # constant on every side; voxel 0 only receives it from N (i_N), the other sides are empty.
    send_all = {d: (1.0, {}) for d in DIRECTIONS}
    c = _pair("1-1", {"a": (0.0, {"E": 1.0, "S": 1.0, "W": 1.0}), "N": (0.0, {"N": 1.0})}, send_all)
    for k in range(1, 5):
        a = c(k / 60, np.array([[0.2, 0.7]]))
    np.testing.assert_array_equal(a[0, 0], 0.0)  # E, S, W of voxel 0: no neighbour, zeros
    # voxel 0's o_N = tanh(i_N) = tanh(voxel 1's o_S) = tanh(tanh(1)) once the signal arrived.
    np.testing.assert_allclose(c.signals[0, 0, 0], np.tanh(np.tanh(1.0)))
    np.testing.assert_array_equal(c.signals[0, 0, 1:], 0.0)


def _reference_distributed(sizes, thetas, layout, morph, xs, n_c, in_place):
    """Voxel by voxel with one single-robot MLP each, as 2D-VSR-Sim's loop would do it."""
    nets = [MLP(s, t) for s, t in zip(sizes, thetas, strict=True)]
    v = morph.n_voxels
    signals = np.zeros((v, 4 * n_c))
    out = []
    for x in xs:
        prev = signals.copy()
        acts = np.zeros(v)
        for i in range(v):
            source = signals if in_place else prev
            comm = []
            for direction in DIRECTIONS:
                j = morph.neighbour(i, direction)
                opp = DIRECTIONS.index({"N": "S", "E": "W", "S": "N", "W": "E"}[direction])
                comm.append(np.zeros(n_c) if j < 0 else source[j, opp * n_c : (opp + 1) * n_c])
            o = layout.offsets[i]
            inp = np.concatenate([x[o : o + layout.readings_per_voxel[i]], *comm])
            y = nets[i].forward(inp[None])[0]
            acts[i] = y[0]
            signals[i] = y[1:]
        out.append(acts)
    return np.array(out)


@pytest.mark.parametrize("signal_update", ["delayed", "in-place"])
@pytest.mark.parametrize("architecture", ["homo-distributed", "hetero-distributed"])
def test_distributed_matches_a_voxel_by_voxel_reference(architecture, signal_update) -> None:
    sensors = SENSORS[architecture]
    n_c = 2
    theta = random_theta(architecture, BIPED, sensors, 1, n_c, 1, seed=4)[0]
    sizes = controller_topologies(architecture, BIPED, sensors, 1, n_c)
    if architecture == "homo-distributed":
        sizes, thetas = sizes * 10, [theta] * 10
    else:
        starts = np.cumsum([0, *(n_params(s) for s in sizes)])
        thetas = [theta[a:b] for a, b in pairwise(starts)]
    xs = readings_sequence(25, 1, sensors.n_readings, seed=2)[:, 0]
    c = build_controller(architecture, BIPED, sensors, 1, n_c, theta, signal_update=signal_update)
    got = drive(c, xs[:, None])[:, 0]
    want = _reference_distributed(
        sizes, thetas, sensors, BIPED, xs, n_c, signal_update == "in-place"
    )
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    other = "delayed" if signal_update == "in-place" else "in-place"
    c2 = build_controller(architecture, BIPED, sensors, 1, n_c, theta, signal_update=other)
    assert not np.allclose(drive(c2, xs[:, None])[:, 0], got)  # the switch matters


# ----------------------------------------------------------------------------------- pruning
def test_homo_clones_keep_their_own_pruning_statistics() -> None:
    theta = random_theta("homo-distributed", BIPED, UNIFORM, 1, 2, 1, seed=5)[0]
    xs = readings_sequence(30, 1, UNIFORM.n_readings, seed=6)
    c = build_controller(
        "homo-distributed",
        BIPED,
        UNIFORM,
        1,
        2,
        theta,
        prune="signal-variance:0.5",
        t_prune_s=15 / 60,
    )
    drive(c, xs)
    masks = c.voxel_masks()
    assert len(masks) == 10 and masks[0].shape == (1, 273)
    assert len({m.tobytes() for m in masks}) > 1  # different experiences, different pruning
    assert all(m.sum() == 273 - 136 for m in masks)  # each clone pruned ⌊273·0.5⌋ on its own
    # The weight criterion depends on θ only, so every clone is pruned the same way.
    w = build_controller(
        "homo-distributed", BIPED, UNIFORM, 1, 2, theta, prune="weight:0.5", t_prune_s=15 / 60
    )
    drive(w, xs)
    assert len({m.tobytes() for m in w.voxel_masks()}) == 1


def test_random_pruning_is_reproducible_from_the_seed() -> None:
    for architecture in ARCHITECTURES:
        sensors = SENSORS[architecture]
        theta = random_theta(architecture, BIPED, sensors, 1, 2, 1)[0]
        xs = readings_sequence(5, 1, sensors.n_readings)

        def masks(seed, architecture=architecture, sensors=sensors, theta=theta, xs=xs):
            c = build_controller(
                architecture,
                BIPED,
                sensors,
                1,
                2,
                theta,
                prune="random:0.5",
                t_prune_s=2 / 60,
                seed=seed,
            )
            drive(c, xs)
            return [n.mask for n in c.networks]

        a, b, other = masks(3), masks(3), masks(4)
        assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
        assert not all(np.array_equal(x, y) for x, y in zip(a, other, strict=True))
    # Voxels draw from their own derived seeds: the homo clones are pruned differently.
    assert len({voxel_seed(3, v) for v in range(10)}) == 10
    c = build_controller(
        "homo-distributed", BIPED, UNIFORM, 0, 2, np.ones(117), prune="random:0.5", t_prune_s=0.0
    )
    c(1 / 60, np.zeros((1, 40)))
    assert len({m.tobytes() for m in c.voxel_masks()}) == 10


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_efficiency_figures(architecture: str) -> None:
    sensors = SENSORS[architecture]
    theta = random_theta(architecture, BIPED, sensors, 1, 2, 2)
    c = build_controller(
        architecture, BIPED, sensors, 1, 2, theta, prune="weight:0.25", t_prune_s=3 / 60
    )
    p = c.n_params
    dense = 10 * p if architecture == "homo-distributed" else p
    assert c.total_connections == c.dense_multiply_adds == dense
    np.testing.assert_array_equal(c.active_connections, [dense, dense])
    drive(c, readings_sequence(4, 2, sensors.n_readings))
    expected = sum(
        (n_params(s) - int(np.floor(n_params(s) * 0.25 + 1e-9))) * rows
        for s, rows in zip([n.sizes for n in c.networks], c._rows_per_robot, strict=True)
    )
    np.testing.assert_array_equal(c.active_connections, [expected, expected])
    assert np.all(c.multiply_adds <= c.active_connections)  # weight pruning zeroes, adds nothing
    assert c.efficiency(1)["active_connections"] < c.efficiency(1)["total_connections"]
    assert c.pruned and c.pruned_at_s == pytest.approx(3 / 60)


def test_pruning_timing_prune_once_and_reset() -> None:
    events = []
    c = build_controller(
        "centralized",
        BIPED,
        STS,
        1,
        2,
        random_theta("centralized", BIPED, STS, 1, 2, 1)[0],
        prune="abs-signal-mean:0.5",
        t_prune_s=0.2,
        on_prune=events.append,
    )
    assert isinstance(c, CentralizedController)
    xs = readings_sequence(30, 1, 35)
    drive(c, xs)
    # 12 steps of 1/60 s accumulate to 0.2 within rounding: the slack prunes exactly there.
    assert events == [pytest.approx(0.2)]
    assert c.net.n_observed == 11  # statistics cover the steps before t_p
    with pytest.raises(PruningStateError, match="already"):
        c.prune()
    c.reset()
    assert not c.pruned and int(c.active_connections[0]) == 1620
    unpruned = build_controller("centralized", BIPED, STS, 1, 2, c.theta[0])
    np.testing.assert_array_equal(drive(c, xs[:5]), drive(unpruned, xs[:5]))


def test_data_driven_pruning_before_any_step_is_a_clear_error() -> None:
    c = build_controller(
        "centralized", BIPED, STS, 0, 2, np.zeros(360), prune="signal-mean:0.5", t_prune_s=0.0
    )
    with pytest.raises(VsrInputError, match="t_p = 0 s"):
        c(1 / 60, np.zeros((1, 35)))
    manual = build_controller("centralized", BIPED, STS, 0, 2, np.zeros(360))
    with pytest.raises(PruningStateError, match="no pruning"):
        manual.prune()


def test_manual_pruning_without_a_schedule() -> None:
    theta = random_theta("hetero-distributed", BIPED, STS, 0, 1, 1)[0]
    c = build_controller(
        "hetero-distributed",
        BIPED,
        STS,
        0,
        1,
        theta,
        prune=PruneSpec("weight", 0.5, "neuron"),
        t_prune_s=None,
    )
    assert isinstance(c, DistributedController)
    drive(c, readings_sequence(100, 1, 35))
    assert not c.pruned  # no t_p: only an explicit call prunes (the ROS service)
    c.prune(1.0)
    assert c.pruned_at_s == 1.0 and int(c.active_connections[0]) < c.total_connections


class _Log:
    """Wrap a controller and keep every actuation it returns."""

    def __init__(self, controller):
        self.controller, self.times, self.actuations = controller, [], []

    def __call__(self, t_s, readings):
        a = self.controller(t_s, readings)
        self.times.append(t_s)
        self.actuations.append(a.copy())
        return a


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_pruned_controller_equals_its_unpruned_twin_before_t_p(architecture: str) -> None:
    morph = parse_morphology("worm-3x1")
    sensors = parse_sensor_config(
        "uniform" if architecture == "homo-distributed" else "spined-touch-sighted", morph
    )
    theta = random_theta(architecture, morph, sensors, 1, 2, 1, seed=9)[0]
    t_p = 0.5
    runs = {}
    for name, prune in (("pruned", "signal-variance:0.5"), ("twin", None)):
        world = BatchWorld(morph, sensors, [build_terrain("flat")])
        recorder = Recorder(world)
        log = _Log(
            build_controller(
                architecture,
                morph,
                sensors,
                1,
                2,
                theta,
                prune=prune,
                t_prune_s=t_p,
                on_prune=lambda t, r=recorder: r.event("pruning"),
            )
        )
        result = run_episode(world, log, 1.0, recorder=recorder)
        runs[name] = (np.array(log.times), np.concatenate(log.actuations), result, recorder)
    t, pruned, res_p, rec = runs["pruned"]
    _, twin, res_t, rec_twin = runs["twin"]
    before = t < t_p - 1e-9
    np.testing.assert_array_equal(pruned[before], twin[before])
    assert not np.allclose(pruned[~before], twin[~before])
    k = int(np.argmax(~before))  # the first control step at or after t_p
    np.testing.assert_array_equal(res_p.centre[: k + 2], res_t.centre[: k + 2])
    assert [name for _, name in rec.events] == ["pruning"] and rec_twin.events == []
    assert rec.events[0][0] == pytest.approx(t_p)


def test_2d_vsr_sim_pruning_switches_pass_through() -> None:
    theta = random_theta("homo-distributed", BIPED, UNIFORM, 0, 1, 1)[0]
    events = []
    c = build_controller(
        "homo-distributed",
        BIPED,
        UNIFORM,
        0,
        1,
        theta,
        prune="signal-mean:0.5",
        t_prune_s=2 / 60,
        on_prune=events.append,
        reprune_every_step=True,
        rounding="round",
    )
    xs = readings_sequence(30, 1, UNIFORM.n_readings)
    drive(c, xs[:2])
    once = int(c.active_connections[0])
    drive(c, xs[2:])
    # Re-pruning every step after t_p, with statistics that keep changing, removes more
    # connections (cumulatively); the pruning event is reported once.
    assert int(c.active_connections[0]) < once and len(events) == 1
    assert all(n.rounding == "round" and n.reprune_every_step for n in c.networks)


def test_non_finite_readings_are_refused() -> None:
    """Statistics and pruning are never computed on NaN: the controller refuses the step."""
    from vsr_controller_pkg.controllers import build_controller, controller_params
    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.sensors import parse_sensor_config

    m = parse_morphology("biped-4x3")
    s = parse_sensor_config("spined-touch-sighted", m)
    theta = np.zeros(controller_params("centralized", m, s, 1))
    c = build_controller("centralized", m, s, 1, 2, theta, prune="abs-signal-mean:0.5")
    readings = np.full((1, s.n_readings), 0.5)
    readings[0, 3] = np.nan
    with pytest.raises(VsrInputError, match="must be finite"):
        c(1 / 60, readings)
    assert c.networks[0].n_observed == 0
