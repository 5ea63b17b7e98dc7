"""One episode described by its settings (the CLI's episode flags): built, run, summarized.

One implementation shared by ``vsr simulate``, ``vsr render``, ``vsr episode``, the evolution and
the nodes, so that every front end runs exactly the same episode for the same settings. The
settings are plain names and values (:data:`EPISODE_DEFAULTS`); the CLI maps its flags onto them
and the evolution node its parameters, neither through the other.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Callable, Collection, Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsr_controller_pkg.controllers import NeuralController, build_controller, controller_params
from vsr_controller_pkg.genome import (
    ControllerConfig,
    Genome,
    is_random_genome,
    load_genome,
    resolve_genome,
)
from vsr_controller_pkg.open_loop import is_open_loop, parse_open_loop
from vsr_controller_pkg.pruning import parse_prune_spec
from vsr_evolution_pkg.evolution.settings import EPISODE_DEFAULTS
from vsr_sim_pkg.episode import REPORT_TIMES_S, Controller, EpisodeResult, run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import Fidelity, fidelity
from vsr_sim_pkg.java_random import SEED_MAX
from vsr_sim_pkg.limits import (
    BYTES_PER_PARAM,
    BYTES_PER_RECORDED_STEP_VOXEL,
    BYTES_PER_ROBOT,
    DURATION_S,
    check_memory,
    check_range,
)
from vsr_sim_pkg.morphology import Morphology, parse_morphology
from vsr_sim_pkg.recording import Recorder, Recording
from vsr_sim_pkg.sensors import SensorLayout, parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.typed_values import describe_allowed, is_allowed
from vsr_sim_pkg.world import BatchWorld, SimOptions

NEURAL = ("centralized", "homo-distributed", "hetero-distributed")
#:  Start of the pre-pruning velocity window (docs/experiments.md RQ3: pre-pruning is 5–20 s of
#: life); 0 when pruning comes earlier.
PRE_PRUNING_START_S = 5.0


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines an in-process episode (the CLI's episode flags).

    ``controller`` is an open-loop spec (``constant:F``, ``sinusoid:F:P``) or a neural
    architecture; for the latter ``layers``, ``nc``, ``genome`` (a file, ``random:SEED``, or None
    for ``random:<seed>``), ``prune`` (``CRITERION:RATE[:SCOPE]`` or None) and ``t_prune_s``
    apply. ``seed`` seeds the random terrain and the random pruning criterion. ``fidelity``
    names the profile (:mod:`vsr_sim_pkg.fidelity`) of the simulator's and networks' switches.
    """

    morphology: str = "biped-4x3"
    sensors: str = "spined-touch-sighted"
    terrain: str = "flat"
    duration_s: float = 60.0
    controller: str = "sinusoid:1.0:0.5"
    t_start_s: float = 20.0
    seed: int = 0
    substeps: int | None = None
    springs: str | None = None
    bodies: str = "vertices"
    record: str | None = None
    layers: int = 1
    nc: int = 2
    genome: str | None = None
    prune: str | None = None
    t_prune_s: float = 20.0
    signal_update: str = "delayed"
    fidelity: str = EPISODE_DEFAULTS["fidelity"]

    def __post_init__(self) -> None:
        fidelity(self.fidelity)  # an unknown profile is refused before any work
        _check_controller(self.controller)
        check_range("duration", _number(self.duration_s, "duration"), DURATION_S)
        check_range("t_start", _number(self.t_start_s, "t_start"), (0.0, math.inf))
        for name in ("seed", "layers", "nc"):
            value = getattr(self, name)
            top = SEED_MAX if name == "seed" else None  # a random terrain takes it as a Java long
            if (isinstance(value, bool) or not isinstance(value, int | np.integer)
                    or not is_allowed(int, int(value), 0, top)):  # fmt: skip
                raise VsrInputError(
                    f"bad {name} {value!r}: allowed is {describe_allowed(int, 0, top)}"
                )
        self._check_t_prune()

    def _check_t_prune(self) -> None:
        """A pruning at or after the episode's end never happens: refused (its report would
        read "after = n/a" for a pruning that was asked for), whoever set t_p."""
        try:
            end, t_p = float(self.duration_s), float(self.t_prune_s)
        except (TypeError, ValueError):
            return  # left to the range checks
        if self.prune is not None and t_p >= end:
            parse_prune_spec(self.prune)  # a bad spec is the first thing to say
            raise VsrInputError(
                f"--t-prune {t_p:g} s is not before the episode's end (--duration {end:g} s): "
                f"--prune {self.prune} would never happen; allowed is 0 <= t_prune < {end:g} "
                "(the default t_prune is 20 s, and a genome file brings its own), or --prune none"
            )

    @property
    def profile(self) -> Fidelity:
        """The switches of :attr:`fidelity`."""
        return fidelity(self.fidelity)

    def sim_options(self) -> SimOptions:
        """The simulator's options of this episode (its profile, substeps, springs, bodies)."""
        return self.profile.sim_options(self.substeps, self.springs, bodies=self.bodies)

    @property
    def neural(self) -> bool:
        """Whether the controller is one of the paper's neural architectures."""
        return self.controller in NEURAL

    def check_size(self, robots: int = 1, *, recorded: bool = False) -> None:
        """Refuse, before any work, an episode (of ``robots`` robots at once) whose duration is
        out of range or whose memory would exceed the machine's (:mod:`vsr_sim_pkg.limits`)."""
        check_range("duration", self.duration_s, DURATION_S)
        morphology = parse_morphology(self.morphology)
        params = 0
        if self.neural:
            sensors = parse_sensor_config(self.sensors, morphology)
            params = controller_params(self.controller, morphology, sensors, self.layers, self.nc)
        estimate = robots * (BYTES_PER_ROBOT + params * BYTES_PER_PARAM)
        steps = self.duration_s * 60
        if recorded:
            estimate += steps * morphology.n_voxels * BYTES_PER_RECORDED_STEP_VOXEL
        what = f"{robots} robot(s) of {params} parameters each" if robots > 1 else "the episode"
        check_memory(f"{what} ({self.duration_s:g} s{', recorded' if recorded else ''})",
                     estimate)  # fmt: skip


def _number(value: Any, name: str) -> float:
    """``value`` as a float, or the error naming ``name`` (an :class:`EpisodeSpec` from Python
    is checked as the CLI's flags are)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise VsrInputError(f"bad {name} {value!r}: allowed is a number")
    return float(value)


def _check_controller(controller: Any) -> None:
    """Refuse a controller that is neither a neural architecture nor an open-loop spec."""
    if not isinstance(controller, str) or not (controller in NEURAL or is_open_loop(controller)):
        raise VsrInputError(
            f"unknown controller {controller!r}: allowed are constant:F, "
            "sinusoid:FREQ:PHASE_PER_COLUMN, " + ", ".join(NEURAL)
        )


def _no_prune(text: str | None) -> bool:
    return text is None or text.strip().lower() in ("", "none")


def episode_spec(settings: Mapping[str, Any], given: Collection[str] = ()) -> EpisodeSpec:
    """The episode of ``settings`` (names of :data:`EPISODE_DEFAULTS`, plus ``substeps``,
    ``springs`` and ``bodies``; a missing one takes its default; validated later, on build).

    ``given`` names the settings the user chose. Defaults that depend on other choices apply only
    to the others: a genome file supplies its architecture, morphology, sensors, layers, nc and
    pruning; homo-distributed uses the ``uniform`` sensors.
    """

    def setting(name: str) -> Any:
        return settings.get(name, EPISODE_DEFAULTS[name])

    chosen = ("controller", "morphology", "sensors", "layers", "nc", "prune", "t_prune", "fidelity")
    values = {name: setting(name) for name in chosen}
    substeps = settings.get("substeps")
    springs = settings.get("springs")
    bodies = settings.get("bodies")
    genome = setting("genome")
    if genome is not None and not is_random_genome(genome):
        if "controller" in given and values["controller"] not in NEURAL:
            raise VsrInputError(
                f"--genome {genome!r} needs a neural controller (centralized, homo-distributed, "
                f"hetero-distributed): got --controller {values['controller']!r}"
            )
        config = load_genome(genome).config
        if "controller" in given and values["controller"] != config.architecture:
            # Said first: the other flags the file supplies may not even fit this architecture.
            raise VsrInputError(
                f"genome {genome!r} was made for another controller: it has architecture "
                f"{config.architecture!r} (not {values['controller']!r})"
            )
        from_file = {
            "controller": config.architecture,
            "morphology": config.morphology.to_grid_string(),
            "sensors": config.sensors,
            "layers": config.layers,
            "nc": config.nc,
            "fidelity": config.fidelity,
        }
        if config.prune is not None:
            from_file |= {"prune": str(config.prune), "t_prune": config.t_prune_s}
        if _same_shape(config.morphology.name, config.morphology):  # keep the readable name
            from_file["morphology"] = config.morphology.name
        for key, value in from_file.items():
            if key not in given:
                values[key] = value
        if substeps is None:  # the step and model it was evolved with, unless one is chosen
            substeps = config.substeps
        if springs is None:
            springs = config.springs
        if bodies is None:
            bodies = config.bodies
    controller = values["controller"]
    if controller in NEURAL:
        if (
            controller == "homo-distributed"
            and "sensors" not in given
            and (genome is None or is_random_genome(genome))
        ):
            values["sensors"] = "uniform"
    else:
        if genome is not None:
            raise VsrInputError(
                f"--genome {genome!r} needs a neural controller (centralized, homo-distributed, "
                f"hetero-distributed); {controller!r} has no parameters"
            )
        if not _no_prune(values["prune"]):
            raise VsrInputError(
                f"--prune {values['prune']!r} needs a neural controller (centralized, "
                f"homo-distributed, hetero-distributed); {controller!r} has no synapses to prune"
            )
    _check_t_start(setting("duration"), setting("t_start"), "t_start" in given)
    return EpisodeSpec(
        morphology=values["morphology"],
        sensors=values["sensors"],
        terrain=setting("terrain"),
        duration_s=setting("duration"),
        controller=controller,
        t_start_s=setting("t_start"),
        seed=setting("seed"),
        substeps=substeps,
        springs=springs,
        bodies=bodies or "vertices",
        record=setting("record"),
        layers=values["layers"],
        nc=values["nc"],
        genome=genome,
        prune=None if _no_prune(values["prune"]) else values["prune"],
        t_prune_s=values["t_prune"],
        signal_update=setting("signal_update"),
        fidelity=values["fidelity"],
    )


def _check_t_start(duration: Any, t_start: Any, given: bool) -> None:
    """Refuse a t_i the user gave at or after the episode's end (it leaves no window), before
    any work. The default t_i (20 s) falls back to the whole episode instead
    (:func:`summary_window`), so that ``--duration 10`` alone still reports a v_x. Values that
    are not numbers are left to the range checks that follow."""
    try:
        end, t_i = float(duration), float(t_start)
    except (TypeError, ValueError):
        return
    if given and t_i >= end:
        raise VsrInputError(
            f"--t-start {t_i:g} s is not before the episode's end (--duration {end:g} s): "
            f"allowed is 0 <= t_start < {end:g}"
        )


def _same_shape(name: str, morphology: Morphology) -> bool:
    """Whether the morphology name ``name`` parses to ``morphology``'s grid."""
    try:
        return parse_morphology(name) == morphology
    except VsrInputError:
        return False


def run_single_episode(spec: EpisodeSpec) -> dict:
    """Run ``spec`` for one robot; return the JSON summary (and write the recording if asked:
    :func:`recorded_episode`)."""
    return recorded_episode(spec, keep=False)[0]


def recorded_episode(spec: EpisodeSpec, *, keep: bool = True) -> tuple[dict, Recording | None]:
    """Run ``spec`` for one robot, writing its ``record`` if it has one; the JSON summary and,
    with ``keep`` (or an ``.npz`` to write), the recording.

    ``--record`` paths ending in ``.npz`` get a Recording file; anything else is a new rosbag2
    bag directory (MCAP + zstd), streamed while the episode runs so that an interrupted run
    (Ctrl-C, SIGTERM) still leaves a valid bag of the steps so far.
    """
    if spec.record is None:
        return simulate_recorded(spec, keep=keep)
    from vsr_evolution_pkg.analysis.bags import is_npz

    if is_npz(spec.record):
        from vsr_sim_pkg.bag_writer import check_record_path

        check_record_path(spec.record, file=True)  # before the work, as a bag's is
        summary, recording = simulate_recorded(spec, keep=True)
        assert recording is not None
        summary["record"] = str(recording.save(spec.record))
        return summary, recording
    summary, recording = simulate_recorded(spec, keep=True, bag=spec.record)
    summary["record"] = str(spec.record)
    return summary, recording


def bag_run_metadata(spec: EpisodeSpec, genome: Genome | None) -> dict:
    """The episode flags worth storing in a bag (with the genome's θ inline: reproducible)."""
    meta: dict = {
        "controller": spec.controller,
        "duration": spec.duration_s,
        "t_start": spec.t_start_s,
        "seed": spec.seed,
        "substeps": spec.substeps,
        "springs": spec.sim_options().springs,
        "bodies": spec.bodies,
        "fidelity": spec.fidelity,
    }
    if spec.neural:
        meta |= {
            "layers": spec.layers,
            "nc": spec.nc,
            "signal_update": spec.signal_update,
            "genome": spec.genome or f"random:{spec.seed}",
            "prune": spec.prune,
            "t_prune": spec.t_prune_s if spec.prune else None,
            "theta": None if genome is None else [float(v) for v in genome.theta],
        }
    return meta


def _velocity(result: EpisodeResult, t0: float, t1: float) -> float | None:
    """v_x over [t0, t1] of robot 0, or None when the window is empty."""
    if t1 - t0 < 1e-9:
        return None
    return float(result.velocity_x(t0, t1)[0])


def controller_config(
    spec: EpisodeSpec, morphology: Morphology, sensors: SensorLayout
) -> ControllerConfig:
    """What θ parametrises in ``spec``'s neural controller (the configuration a genome stores)."""
    return ControllerConfig(
        architecture=spec.controller,
        morphology=morphology,
        sensors=sensors.name,
        layers=spec.layers,
        nc=spec.nc,
        prune=None if spec.prune is None else parse_prune_spec(spec.prune),
        t_prune_s=spec.t_prune_s,
        fidelity=spec.fidelity,
        substeps=spec.substeps,
        springs=spec.springs,
        bodies=spec.bodies,
    )


def pruning_windows(t_prune_s: float, t_end_s: float) -> tuple[list[float], list[float]]:
    """The v_x windows before pruning, [5 s (0 if t_p ≤ 5 s), t_p], and after, [t_p, t_f]."""
    start = PRE_PRUNING_START_S if t_prune_s > PRE_PRUNING_START_S else 0.0
    return [start, min(t_prune_s, t_end_s)], [min(t_prune_s, t_end_s), t_end_s]


def spec_controller(
    spec: EpisodeSpec,
    morphology: Morphology,
    sensors: SensorLayout,
    theta: Any,
    seed: Any,
    on_prune: Callable[[float], None] | None = None,
) -> NeuralController:
    """``spec``'s neural controller for the rows of ``theta`` (one robot each, seeded by
    ``seed``: one int or one per row), with the switches of its fidelity profile. The one place
    every front end builds a controller from settings."""
    return build_controller(
        spec.controller,
        morphology,
        sensors,
        spec.layers,
        spec.nc,
        theta,
        prune=None if spec.prune is None else parse_prune_spec(spec.prune),
        t_prune_s=spec.t_prune_s,
        seed=seed,
        on_prune=on_prune,
        signal_update=spec.signal_update,
        **spec.profile.network_options(),
    )


def build_neural_controller(
    spec: EpisodeSpec,
    morphology: Morphology,
    sensors: SensorLayout,
    on_prune: Callable[[float], None] | None = None,
) -> tuple[NeuralController, Genome]:
    """The neural controller of ``spec`` for one robot, and the genome it runs."""
    config = controller_config(spec, morphology, sensors)
    genome = resolve_genome(spec.genome or f"random:{spec.seed}", config)
    controller = spec_controller(spec, morphology, sensors, genome.theta, spec.seed, on_prune)
    return controller, genome


def simulate_recorded(
    spec: EpisodeSpec, *, keep: bool = True, bag: str | Path | None = None
) -> tuple[dict, Recording | None]:
    """Run ``spec``; return the summary and, if ``keep``, the per-step recording.

    With ``bag`` every step is also streamed into a new rosbag2 bag at that path
    (:mod:`vsr_evolution_pkg.analysis.bags`), closed cleanly even when the run is interrupted.

    Neural controllers add ``layers``, ``nc``, ``params``, ``genome`` and the efficiency figures
    (``active_connections``, ``total_connections``, ``multiply_adds``, ``dense_multiply_adds``:
    per robot, per control step, at the end of the episode); with pruning also ``prune``,
    ``t_prune``, ``pruned_at`` and ``vx_pre`` over [5 s (0 if t_p ≤ 5 s), t_p] and ``vx_post``
    over [t_p, t_f] (None when the episode ends before t_p).
    """
    spec.check_size(recorded=keep or bag is not None)
    morphology = parse_morphology(spec.morphology)
    sensors = parse_sensor_config(spec.sensors, morphology)
    terrain = build_terrain(spec.terrain, seed=spec.seed)
    _check_controller(spec.controller)
    world = BatchWorld(morphology, sensors, [terrain], spec.sim_options())
    recorder: Recorder | None = None
    neural: NeuralController | None = None
    genome = None
    if spec.neural:
        on_prune = (lambda t_s: recorder.event("pruning")) if keep or bag else None
        neural, genome = build_neural_controller(spec, morphology, sensors, on_prune)
        controller: Controller = neural
    else:
        controller = parse_open_loop(spec.controller, morphology)
    with ExitStack() as stack:
        steps = None
        if bag is not None:
            from vsr_sim_pkg.bag_writer import BagRecorder, BagWriter, StepWriter, run_metadata

            writer = stack.enter_context(BagWriter(bag, hold=(signal.SIGINT, signal.SIGTERM)))
            meta = run_metadata(morphology, sensors, terrain, bag_run_metadata(spec, genome))
            steps = StepWriter(writer, sensors, terrain, meta)
            recorder = BagRecorder(world, steps)
        elif keep:
            recorder = Recorder(world)
        result = run_episode(world, controller, spec.duration_s, recorder=recorder)
        summary, recording = _summarize(spec, result, neural, genome, recorder, morphology,
                                        sensors.name, terrain.name)  # fmt: skip
        if steps is not None:
            steps.finish(recording.metadata if recording is not None else {})
    return summary, recording if keep else None


def summary_window(spec: EpisodeSpec, result: EpisodeResult) -> float:
    """Start of the reported v_x window: t_i, or 0 when t_i leaves no window before the end."""
    t_end = float(result.t[-1])
    # t_i at (or within half a step of) the end leaves no window: v_x over the whole episode
    starts_before_end = spec.t_start_s < t_end and result.index_at(spec.t_start_s) < result.steps
    return spec.t_start_s if starts_before_end else 0.0


def _summarize(
    spec: EpisodeSpec,
    result: EpisodeResult,
    neural: NeuralController | None,
    genome: Genome | None,
    recorder: Recorder | None,
    morphology: Morphology,
    sensors_name: str,
    terrain_name: str,
) -> tuple[dict, Recording | None]:
    """The JSON summary of a finished episode, and the recording when one was kept."""
    t_end = float(result.t[-1])
    t0 = summary_window(spec, result)
    options = spec.sim_options()
    summary = {
        "morphology": morphology.name,
        "sensors": sensors_name,
        "terrain": terrain_name,
        "controller": spec.controller,
        "duration": spec.duration_s,
        "fidelity": spec.fidelity,
        "springs": options.springs,
        "bodies": spec.bodies,
        "substeps": options.substeps,
        "vx": float(result.velocity_x(t0)[0]),
        "vx_window": [t0, t_end],
        "centre": result.centre[-1, 0].tolist(),
        "centres": [
            [t, *result.centre_at(t)[0].tolist()] for t in REPORT_TIMES_S if t <= t_end + 1e-9
        ],
        "steps": result.steps,
        "wall_s": result.wall_s,
    }
    if neural is not None and genome is not None:
        summary |= {
            "layers": spec.layers,
            "nc": spec.nc,
            "params": neural.n_params,
            "genome": spec.genome or f"random:{spec.seed}",
            **({} if spec.controller == "centralized" else {"signal_update": spec.signal_update}),
            **neural.efficiency(0),
        }
        if neural.prune_spec is not None:
            t_p = spec.t_prune_s
            pre, post = pruning_windows(t_p, t_end)
            summary |= {
                "prune": str(neural.prune_spec),
                "t_prune": t_p,
                "pruned_at": neural.pruned_at_s,
                "vx_pre": _velocity(result, *pre),
                "vx_pre_window": pre,
                "vx_post": _velocity(result, *post) if t_p < t_end else None,
                "vx_post_window": post,
            }
    recording = recorder.recording({"summary": summary}) if recorder is not None else None
    return summary, recording
