"""The compiled in-process episode loop against the step-by-step loop, bit for bit.

``run_episode`` runs a centralized controller's whole episode in compiled code (the controller
inside, pruning in Python between two calls); ``compiled=False`` is the reference loop, one
Python round trip per step. Everything a run reports must be the same floats: the centres at
every step, the final state of every body, the readings, the actuation, the effective θ and
masks after pruning, the signal statistics and the pruning time.
"""

from __future__ import annotations

import numpy as np
import pytest

from vsr_controller_pkg.controllers import build_controller, controller_params
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
from vsr_evolution_pkg.evolution.evaluation import PopulationEvaluator
from vsr_sim_pkg.episode import CompiledController, run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

MORPHOLOGY = parse_morphology("biped-4x3")
SENSORS = parse_sensor_config("spined-touch-sighted", MORPHOLOGY)
SEEDS = [3, 11, 29]


def _theta(batch: int, layers: int = 1, seed: int = 0) -> np.ndarray:
    p = controller_params("centralized", MORPHOLOGY, SENSORS, layers)
    return np.random.default_rng(seed).uniform(-1, 1, (batch, p))


def _episode(compiled: bool, prune: str | None, *, duration: float = 3.0, t_prune: float = 1.0,
             seeds: list[int] = SEEDS, options: SimOptions | None = None, layers: int = 1,
             theta: np.ndarray | None = None, **switches):  # fmt: skip
    theta = _theta(len(seeds), layers) if theta is None else theta
    events: list[float] = []
    controller = build_controller(
        "centralized", MORPHOLOGY, SENSORS, layers, 2, theta, prune=prune, t_prune_s=t_prune,
        seed=seeds, on_prune=events.append, **switches,
    )  # fmt: skip
    terrains = [build_terrain("hilly-1-10-rnd", seed=s) for s in seeds]
    world = BatchWorld(MORPHOLOGY, SENSORS, terrains, options)
    result = run_episode(world, controller, duration, compiled=compiled)
    return result, controller, world, events


def _assert_same_run(a, b) -> None:
    (ra, ca, wa, ea), (rb, cb, wb, eb) = a, b
    np.testing.assert_array_equal(ra.t, rb.t)
    np.testing.assert_array_equal(ra.centre, rb.centre)
    np.testing.assert_array_equal(wa.state, wb.state)
    np.testing.assert_array_equal(wa.observations(), wb.observations())
    np.testing.assert_array_equal(wa.actuation, wb.actuation)
    assert (wa.t, wa.steps) == (wb.t, wb.steps)
    assert ca.pruned_at_s == cb.pruned_at_s and ea == eb
    np.testing.assert_array_equal(ca.net.effective_theta, cb.net.effective_theta)
    np.testing.assert_array_equal(ca.masks, cb.masks)
    np.testing.assert_array_equal(ca.net.mlp.source_table, cb.net.mlp.source_table)
    assert ca.net.n_observed == cb.net.n_observed
    if ca.prune_spec is not None and ca.prune_spec.data_driven:
        for x, y in zip(ca.net.signal_statistics(), cb.net.signal_statistics(), strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "prune",
    [
        None,
        "weight:0.5",
        "signal-mean:0.3:layer",
        "abs-signal-mean:0.5:neuron",
        "signal-variance:0.4",
        "signal-variance:0.6:neuron",
        "random:0.7:layer",
    ],
)
def test_compiled_and_stepped_episodes_are_the_same_floats(prune: str | None) -> None:
    compiled = _episode(True, prune)
    _assert_same_run(_episode(False, prune), compiled)
    if prune is not None:
        assert compiled[1].pruned_at_s == pytest.approx(1.0)
        assert compiled[1].net.active_connections.max() < compiled[1].net.total_connections


@pytest.mark.parametrize(
    ("prune", "t_prune", "layers", "switches"),
    [
        ("weight:0.5", 0.0, 1, {}),  # pruned at the first controller call
        ("abs-signal-mean:0.5", 2.99, 2, {"tanh_inputs": True}),  # two hidden layers
        ("signal-variance:0.5:neuron", 1.5, 0, {"rounding": "round"}),
        ("signal-variance:0.5", 1.0, 1, {"compensate_variance": False}),
        ("random:0.5", 10.0, 1, {}),  # after the end: never pruned
    ],
)
def test_the_same_floats_with_every_switch(prune, t_prune, layers, switches) -> None:
    runs = [_episode(c, prune, t_prune=t_prune, layers=layers, **switches) for c in (False, True)]
    _assert_same_run(*runs)


def test_a_robot_alone_is_its_row_of_the_batch() -> None:
    theta = _theta(len(SEEDS))
    batch = _episode(True, "abs-signal-mean:0.5", theta=theta)
    for b, seed in enumerate(SEEDS):
        alone = _episode(True, "abs-signal-mean:0.5", seeds=[seed], theta=theta[b : b + 1])
        np.testing.assert_array_equal(alone[0].centre[:, 0], batch[0].centre[:, b])
        np.testing.assert_array_equal(alone[1].masks[0], batch[1].masks[b])


def test_an_impossible_schedule_is_the_same_error_on_both_paths() -> None:
    messages = []
    for compiled in (False, True):
        with pytest.raises(VsrInputError) as err:
            _episode(compiled, "signal-mean:0.5", t_prune=0.0)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "before any control step" in messages[0]


REPRUNING = {
    "tanh_inputs": True,
    "rounding": "round",
    "reprune_every_step": True,
    "compensate_variance": False,
}  # fmt: skip  (the 2d-vsr-sim profile's)


@pytest.mark.parametrize(
    ("prune", "compensate"),
    [
        ("signal-mean:0.5", False),
        ("signal-variance:0.3:neuron", False),
        ("signal-mean:0.4:layer", False),
        ("signal-variance:0.3:neuron", True),  # compensated: re-pruned in Python at each step
    ],
)
def test_re_pruning_every_step_is_the_same_floats(prune: str, compensate: bool) -> None:
    """2D-VSR-Sim's re-pruning before every step after t_p: the compiled loop re-prunes by
    itself (or returns at each step where the pruning compensates), and its run is the stepped
    one's, statistics included."""
    switches = REPRUNING | {"compensate_variance": compensate}
    runs = [_episode(c, prune, **switches) for c in (False, True)]
    _assert_same_run(*runs)
    net = runs[1][1].net
    once = _episode(True, prune, **(switches | {"reprune_every_step": False}))[1].net
    assert net.reprune_every_step
    assert (net.active_connections <= once.active_connections).all()
    assert (net.active_connections < once.active_connections).any()  # it did prune again


def test_one_robot_re_pruning_is_the_same_floats() -> None:
    """One robot's network reads its transposed weights (:func:`.kernels.weight_slot`): the
    compiled loop's re-pruning zeroes them there too, as the stepped path's new θ does."""
    runs = [_episode(c, "signal-mean:0.5", seeds=SEEDS[:1], theta=_theta(1), **REPRUNING)
            for c in (False, True)]  # fmt: skip
    _assert_same_run(*runs)
    net = runs[1][1].net
    assert net.mlp.batch_size == 1 and net.active_connections[0] < net.total_connections // 2


def test_distributed_re_pruning_is_the_same_floats() -> None:
    layout = parse_sensor_config("spined-touch-sighted", MORPHOLOGY)
    p = controller_params("hetero-distributed", MORPHOLOGY, layout, 1, 2)
    theta = np.random.default_rng(5).uniform(-1, 1, (len(SEEDS), p))
    runs = []
    for compiled in (False, True):
        controller = build_controller("hetero-distributed", MORPHOLOGY, layout, 1, 2, theta,
                                      prune="signal-mean:0.5:neuron", t_prune_s=1.0, seed=SEEDS,
                                      **REPRUNING)  # fmt: skip
        terrains = [build_terrain("hilly-1-10-rnd", seed=s) for s in SEEDS]
        world = BatchWorld(MORPHOLOGY, layout, terrains)
        runs.append((run_episode(world, controller, 3.0, compiled=compiled), controller))
    (ra, ca), (rb, cb) = runs
    np.testing.assert_array_equal(ra.centre, rb.centre)
    for x, y in zip(ca.voxel_masks(), cb.voxel_masks(), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(("options", "switches"), [(SimOptions(sensor_noise_sigma=0.01), {})])
def test_what_the_compiled_loop_cannot_do_runs_step_by_step(options, switches) -> None:
    theta = _theta(1)
    controller = build_controller("centralized", MORPHOLOGY, SENSORS, 1, 2, theta,
                                  prune="abs-signal-mean:0.5", **switches)  # fmt: skip
    assert isinstance(controller, CompiledController)
    world = BatchWorld(MORPHOLOGY, SENSORS, [build_terrain("flat")], options)
    world.reset()
    centres = np.zeros((10, 1, 2))
    assert controller.run_compiled(world, 9, centres) is False
    assert world.steps == 0 and not centres.any()  # declined before doing anything
    runs = [
        _episode(c, "abs-signal-mean:0.5", seeds=[5], theta=theta, options=options, **switches)
        for c in (False, True)
    ]
    _assert_same_run(*runs)


@pytest.mark.parametrize(
    ("architecture", "sensors", "prune", "nc"),
    [
        ("homo-distributed", "uniform", "abs-signal-mean:0.5", 2),
        ("homo-distributed", "uniform", None, 1),
        ("hetero-distributed", "spined-touch-sighted", "signal-variance:0.4:neuron", 2),
        ("hetero-distributed", "uniform", "random:0.5:layer", 0),
    ],
)
def test_distributed_controllers_give_the_same_floats(architecture, sensors, prune, nc) -> None:
    """Voxel networks in groups of one topology, the channels delayed one step."""
    layout = parse_sensor_config(sensors, MORPHOLOGY)
    p = controller_params(architecture, MORPHOLOGY, layout, 1, nc)
    theta = np.random.default_rng(5).uniform(-1, 1, (len(SEEDS), p))
    runs = []
    for compiled in (False, True):
        controller = build_controller(architecture, MORPHOLOGY, layout, 1, nc, theta,
                                      prune=prune, t_prune_s=1.0, seed=SEEDS)  # fmt: skip
        terrains = [build_terrain("hilly-1-10-rnd", seed=s) for s in SEEDS]
        world = BatchWorld(MORPHOLOGY, layout, terrains)
        runs.append((run_episode(world, controller, 3.0, compiled=compiled), controller, world))
    (ra, ca, wa), (rb, cb, wb) = runs
    np.testing.assert_array_equal(ra.centre, rb.centre)
    np.testing.assert_array_equal(wa.state, wb.state)
    np.testing.assert_array_equal(wa.actuation, wb.actuation)
    np.testing.assert_array_equal(ca.signals, cb.signals)
    for x, y in zip(ca.voxel_masks(), cb.voxel_masks(), strict=True):
        np.testing.assert_array_equal(x, y)
    assert ca.pruned_at_s == cb.pruned_at_s
    if nc:
        assert np.any(ca.signals != 0.0)


def test_the_in_place_signal_update_runs_step_by_step() -> None:
    layout = parse_sensor_config("uniform", MORPHOLOGY)
    p = controller_params("homo-distributed", MORPHOLOGY, layout, 1, 2)
    controller = build_controller("homo-distributed", MORPHOLOGY, layout, 1, 2, np.zeros(p),
                                  signal_update="in-place")  # fmt: skip
    world = BatchWorld(MORPHOLOGY, layout, [build_terrain("flat")])
    world.reset()
    assert controller.run_compiled(world, 5, np.zeros((6, 1, 2))) is False


@pytest.mark.parametrize("threads", [2, 3])
def test_threads_give_the_same_evaluation_as_one(threads: int) -> None:
    spec = EpisodeSpec(controller="centralized", terrain="hilly-1-10-rnd", duration_s=3.0,
                       t_start_s=1.0, prune="abs-signal-mean:0.5", t_prune_s=1.5)  # fmt: skip
    one = PopulationEvaluator(spec, threads=1)
    thetas = np.random.default_rng(7).uniform(-1, 1, (7, one.n_params))
    seeds = [101, 7, 13, 999, 4, 58, 2]
    expected = one.evaluate(thetas, seeds)
    got = PopulationEvaluator(spec, threads=threads).evaluate(thetas, seeds)
    for field in ("fitness", "vx_pre", "vx_post"):
        np.testing.assert_array_equal(getattr(got, field), getattr(expected, field))
    assert got.terrains == expected.terrains and got.seeds == expected.seeds


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, 1000])
def test_bad_thread_counts_are_refused(threads) -> None:
    spec = EpisodeSpec(controller="centralized")
    with pytest.raises(VsrInputError, match="bad threads"):
        PopulationEvaluator(spec, threads=threads)


@pytest.mark.parametrize("controller", ["constant:0.5", "sinusoid:1.5:0.7"])
def test_open_loop_controllers_give_the_same_floats(controller: str) -> None:
    """Their actuation is computed before the episode, by the same calls, then stepped."""
    from vsr_controller_pkg.open_loop import parse_open_loop

    runs = []
    for compiled in (False, True):
        terrains = [build_terrain("hilly-1-10-rnd", seed=s) for s in SEEDS]
        world = BatchWorld(MORPHOLOGY, SENSORS, terrains)
        ctrl = parse_open_loop(controller, MORPHOLOGY)
        assert isinstance(ctrl, CompiledController)
        runs.append((run_episode(world, ctrl, 3.0, compiled=compiled), world))
    (ra, wa), (rb, wb) = runs
    np.testing.assert_array_equal(ra.centre, rb.centre)
    np.testing.assert_array_equal(wa.state, wb.state)
    np.testing.assert_array_equal(wa.actuation, wb.actuation)
    np.testing.assert_array_equal(wa.observations(), wb.observations())


@pytest.mark.parametrize(
    "controller", ["constant:-0.25", "sinusoid:1.5:0.7", "sinusoid:2:1.5707963267948966"]
)
def test_an_open_loop_schedule_is_the_calls_it_replaces(controller: str) -> None:
    """The whole episode's actuation at once: every step's row is what the call at t_k returns,
    bit for bit, for every robot (a 60 s episode's 3600 times)."""
    from vsr_controller_pkg.open_loop import parse_open_loop
    from vsr_sim_pkg.world import control_time, control_times

    ctrl = parse_open_loop(controller, MORPHOLOGY)
    times = control_times(3601)
    assert [float(t) for t in times[[0, 1, 59, 3600]]] == [
        control_time(k) for k in (0, 1, 59, 3600)
    ]
    schedule = ctrl.schedule(times[1:], 3)
    assert schedule.shape == (3600, 3, MORPHOLOGY.n_voxels)
    no_readings = np.empty((3, 0))
    for k in range(1, 3601):
        np.testing.assert_array_equal(schedule[k - 1], ctrl(float(times[k]), no_readings))


def test_hot_path_kernels_are_compiled_without_reference_counting():
    """The kernels every step runs carry ``jit_cache.NO_REFCOUNTS`` (without it one robot's
    ``physics.advance`` took a third longer), and numba honours the option: a kernel that
    allocates under it does not compile, so the option is not silently ignored."""
    from numba import njit

    from vsr_controller_pkg import kernels
    from vsr_sim_pkg import jit_cache, physics, stepping

    hot = [physics.advance, physics._island_passes, physics._island_order,
           physics._welds_begin, physics._diagonal_contacts, stepping.scheduled_run,
           kernels.episode_run, kernels.control, kernels.mlp_forward, kernels.reprune_step,
           kernels.welford_update, kernels.connection_welford]  # fmt: skip
    counting = [k.py_func.__name__ for k in hot if k.targetoptions.get("_nrt") is not False]
    assert not counting, f"hot-path kernels compiled with reference counting: {counting}"

    def allocate(n):
        return np.zeros(n).sum()

    assert njit(allocate)(3) == 0.0  # with the counting it compiles
    with pytest.raises(Exception, match="nopython"):
        njit(**jit_cache.NO_REFCOUNTS)(allocate)(3)


def test_the_spring_loops_are_compiled_with_arguments_that_do_not_overlap():
    """The springs', joints' and MLP's batch kernels carry ``jit_cache.NO_ALIAS`` (without it their
    loops over robots ran scalar below 24-32 robots: a 16-robot soft-spring step took twice as
    long), and
    numba honours the option registered for it: a kernel compiled with it declares its array
    arguments ``noalias`` in its LLVM IR, one compiled without it does not. A numba that drops
    the flag fails here instead of running slower unseen."""
    import re

    from numba import njit

    from vsr_controller_pkg import kernels as kernels_
    from vsr_sim_pkg import jit_cache, physics

    assert jit_cache.NO_ALIAS, "this numba has no noalias flag to register"
    kernels = [physics._explicit_springs_batch, physics._soft_joints_begin_batch,
               physics._soft_joints_pass_batch, physics.sense, kernels_.mlp_forward]  # fmt: skip
    unmarked = [k.py_func.__name__ for k in kernels
                if k.targetoptions.get(jit_cache.NO_ALIAS_OPTION) is not True]  # fmt: skip
    assert not unmarked, f"batch kernels without NO_ALIAS: {unmarked}"

    def scale(out, a, c):
        for i in range(out.shape[0]):
            out[i] = a[i] * c

    def noalias_args(options: dict) -> int:
        kernel = njit(**options, **jit_cache.NO_REFCOUNTS)(scale)
        kernel(np.zeros(3), np.ones(3), 2.0)
        ir = next(iter(kernel.inspect_llvm().values()))
        name = re.escape(kernel.overloads[kernel.signatures[0]].fndesc.mangled_name)
        header = re.search(rf"define [^\n]*@\"?{name}\"?\(([^\n]*)\)", ir)
        assert header, "the kernel's own function is not in its IR"
        return header.group(1).count("noalias")

    plain, marked = noalias_args({}), noalias_args(jit_cache.NO_ALIAS)
    assert marked >= plain + 2, f"noalias attributes: {plain} without the option, {marked} with"


def test_every_kernel_states_whether_it_counts_references():
    """numba compiles a kernel that leaves the option unset with the setting of whichever kernel
    first needs it: on a cold cache the episode loop (no counts) compiled the pruning's selection
    without counts, which failed, and ``physics.sense`` without them, which was slower. So every
    kernel that is not inlined states ``NO_REFCOUNTS`` or ``WITH_REFCOUNTS``; and a counting
    kernel first compiled from one without counts keeps its own setting."""
    import importlib
    import pkgutil

    from numba import njit
    from numba.core.registry import CPUDispatcher

    import vsr_controller_pkg
    import vsr_evolution_pkg
    import vsr_sim_pkg
    from vsr_sim_pkg import jit_cache

    unstated, kernels_seen = [], 0
    for package in (vsr_sim_pkg, vsr_controller_pkg, vsr_evolution_pkg):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if ".graph" in info.name or info.name.endswith("_node"):
                continue  # the ROS adapters (they import rclpy) hold no kernels
            module = importlib.import_module(info.name)
            for name, obj in vars(module).items():
                if not isinstance(obj, CPUDispatcher) or obj.py_func.__module__ != info.name:
                    continue
                kernels_seen += 1
                options = obj.targetoptions
                if options.get("inline", "never") != "always" and "_nrt" not in options:
                    unstated.append(f"{info.name}.{name}")
    assert kernels_seen > 40
    assert not unstated, f"kernels that leave reference counting to their first caller: {unstated}"

    def allocate(n):
        return np.zeros(n).sum()

    counting = njit(**jit_cache.WITH_REFCOUNTS)(allocate)

    def outer(n):
        return counting(n)

    assert njit(**jit_cache.NO_REFCOUNTS)(outer)(3) == 0.0
    inheriting = njit(allocate)

    def outer_inheriting(n):
        return inheriting(n)

    with pytest.raises(Exception, match="nopython"):  # what the explicit option prevents
        njit(**jit_cache.NO_REFCOUNTS)(outer_inheriting)(3)
