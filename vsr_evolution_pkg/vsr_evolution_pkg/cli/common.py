"""Helpers shared by the ``vsr`` subcommands: JSON output and the common episode flags."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any, TextIO

from vsr_evolution_pkg.evolution.settings import EPISODE_DEFAULTS
from vsr_sim_pkg.fidelity import FIDELITIES

# ---------------------------------------------------------------------------------------------
# JSON output


def to_jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays, tuples, sets and paths turned into JSON types.

    Non-finite floats (NaN, ±inf) become ``null`` so the output is strict JSON (``jq``,
    ``json.loads(..., parse_constant=...)`` and other tools reject ``NaN``).
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, PurePath):
        return str(obj)
    tolist = getattr(obj, "tolist", None)  # numpy arrays and scalars, without importing numpy
    if callable(tolist):
        return to_jsonable(tolist())
    if hasattr(obj, "__dataclass_fields__"):
        import dataclasses

        return to_jsonable(dataclasses.asdict(obj))
    raise TypeError(f"cannot write {type(obj).__name__} as JSON")


def print_json(obj: Any, *, file: TextIO | None = None) -> None:
    """Print ``obj`` as one JSON object on one line of stdout (or ``file``)."""
    out = sys.stdout if file is None else file
    out.write(json.dumps(to_jsonable(obj), allow_nan=False) + "\n")
    out.flush()


def add_json_argument(parser: argparse.ArgumentParser) -> None:
    """``--json``: print one JSON object on stdout instead of text."""
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object on stdout instead of a readable summary",
    )


def add_force_argument(parser: argparse.ArgumentParser) -> None:
    """``--force``: write into an --out directory that holds files vsr did not write."""
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into an --out directory that holds files vsr did not write (without it "
        "such a directory is refused, so nothing of yours is overwritten)",
    )


# ---------------------------------------------------------------------------------------------
# Argument types (argparse turns ArgumentTypeError into a usage error, exit code 2)


def _number(text: str, kind: type) -> float | int:
    try:
        value = kind(text)
    except ValueError:
        noun = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = _number(text, float)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return float(value)


def non_negative_float(text: str) -> float:
    value = _number(text, float)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return float(value)


def episode_duration(text: str) -> float:
    """An episode's simulated time, s: a number in :data:`vsr_sim_pkg.limits.DURATION_S`."""
    from vsr_sim_pkg.limits import DURATION_S

    value = float(_number(text, float))
    lo, hi = DURATION_S
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(
            f"expected a number of seconds in [{lo:.6g}, {hi:g}] (one control step to "
            f"{hi / 86400:.1f} days), got {text!r}"
        )
    return value


def times_list(text: str) -> tuple[float, ...]:
    """Comma-separated times in seconds, e.g. ``5,10,20``."""
    parts = [p.strip() for p in text.split(",")]
    if not parts or any(not p for p in parts):
        raise argparse.ArgumentTypeError(f"expected times such as 5,10,20, got {text!r}")
    values = tuple(non_negative_float(p) for p in parts)
    return values


def positive_int(text: str) -> int:
    value = _number(text, int)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}")
    return int(value)


def population_size(text: str) -> int:
    """``--pop``: an integer the ES can run with, refused in the ES's own words at any value."""
    from vsr_evolution_pkg.evolution.es import ESParams
    from vsr_sim_pkg.errors import VsrInputError

    value = int(_number(text, int))
    try:
        ESParams(n_pop=value)
    except VsrInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def non_negative_int(text: str) -> int:
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return int(value)


# ---------------------------------------------------------------------------------------------
# Episode flags (docs/interfaces.md, "vsr simulate flags"; shared by simulate / evolve / episode)

#: Where episodes run (``vsr episode --backend``, ``vsr evolve --backend``): in this process, or
#: through the ROS 2 graph.
BACKENDS = ("in-process", "ros")


def backend_choice(text: str) -> str:
    """A ``--backend`` value: ``inprocess`` (``vsr episode``'s spelling before both commands
    took ``in-process``) is read as ``in-process``, so that older scripts keep working."""
    return "in-process" if text == "inprocess" else text


#: Attribute of the parsed namespace holding the episode flags given on the command line.
EXPLICIT_ATTR = "explicit_flags"


class _ExplicitStore(argparse.Action):
    """``store``, and remember that the user gave the flag.

    Some defaults depend on other choices (homo-distributed wants ``uniform`` sensors; a genome
    file carries its own architecture, morphology and pruning), which is only right for flags the
    user left alone. A default value cannot tell "left alone" from "typed the default", so the
    flags record themselves in ``namespace.explicit_flags``.
    """

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        setattr(namespace, self.dest, values)
        given = getattr(namespace, EXPLICIT_ATTR, None)
        if given is None:
            given = set()
            setattr(namespace, EXPLICIT_ATTR, given)
        given.add(self.dest)


def explicit_flags(args: argparse.Namespace) -> frozenset[str]:
    """Destinations of the episode flags given on the command line (see :class:`_ExplicitStore`)."""
    return frozenset(getattr(args, EXPLICIT_ATTR, None) or ())


def episode_lines(summary: Mapping[str, Any], backend: str = "") -> list[str]:
    """The readable report of one episode's summary: ``vsr simulate``'s, and ``vsr episode``'s
    (the same summary, so the same lines; ``backend`` named beside the model): the robot and
    its v_x, where ``--record`` wrote, the network's size and pruning, v_x before and after."""
    how = f"{summary['fidelity']}, {summary['springs']} springs" + (f", {backend}" if backend
                                                                       else "")  # fmt: skip
    lines = [
        f"{summary['morphology']} on {summary['terrain']} with {summary['controller']}: "
        f"v_x = {summary['vx']:.4f} m/s over [{summary['vx_window'][0]:g}, "
        f"{summary['vx_window'][1]:g}] s; final centre ({summary['centre'][0]:.4f}, "
        f"{summary['centre'][1]:.4f}); {summary['steps']} steps in {summary['wall_s']:.2f} s"
        f" ({how})"
    ]
    if (recorded := recorded_line(summary)) is not None:
        lines.append(recorded)
    if "params" in summary:
        lines.append(
            f"{summary['params']} parameters ({summary['genome']}); connections "
            f"{summary['active_connections']}/{summary['total_connections']} active, "
            f"{summary['multiply_adds']}/{summary['dense_multiply_adds']} multiply-adds "
            "per step (pruned/dense)"
        )
    if "prune" in summary:
        pre, post = summary["vx_pre"], summary["vx_post"]
        lines.append(
            f"pruning {summary['prune']} at t_p = {summary['t_prune']:g} s: "
            f"v_x before = {'n/a' if pre is None else f'{pre:.4f}'} m/s over "
            f"[{summary['vx_pre_window'][0]:g}, {summary['vx_pre_window'][1]:g}] s, after = "
            f"{'n/a' if post is None else f'{post:.4f}'} m/s"
        )
    return lines


def recorded_line(summary: Mapping[str, Any]) -> str | None:
    """Where ``--record`` wrote the episode and what reads it (None without a recording): the
    episode's line says nothing of it, and a bag is a directory whatever its name."""
    from vsr_evolution_pkg.analysis.bags import is_npz

    path = summary.get("record")
    if path is None:
        return None
    readers = f"vsr render {path} --out FILE, vsr analyze {path} --out DIR"
    if is_npz(path):
        return f"recorded: {path} (NumPy arrays; read by {readers})"
    return (f"recorded: {path}/ (a rosbag2 directory, MCAP; read by vsr bag info|play {path}, "
            f"{readers}, ros2 bag info|play)")  # fmt: skip


def episode_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~vsr_evolution_pkg.evolution.episodes.EpisodeSpec` of parsed
    :func:`add_episode_arguments` flags (the flags given on the command line count as chosen)."""
    from vsr_evolution_pkg.evolution.episodes import episode_spec

    return episode_spec(vars(args), explicit_flags(args))


def add_substeps_argument(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, *, scope: str = ""
) -> None:
    """``--substeps N`` (destination ``substeps``, None when not given), defined once for every
    command that runs episodes; ``scope`` says where the value applies (e.g. "for every episode
    of the run")."""
    parser.add_argument(
        "--substeps",
        type=int,
        default=None,
        metavar="N",
        help=f"physics substeps per 1/60 s control step{scope} (default: the springs' own, "
        "2 explicit, 1 soft or dyn4j; 32 converges the reference gaits at about 10x the "
        "cost: README, 'Convergence in the step size')",
    )


def add_step_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, scope: str = ""
) -> None:
    """``--substeps``, ``--springs`` and ``--bodies``: the simulator's step and model, overriding
    the fidelity profile's, a genome's or a configuration file's (destinations ``substeps``,
    ``springs`` and ``bodies``, None when not given); ``scope`` as
    :func:`add_substeps_argument`'s."""
    from vsr_sim_pkg.fidelity import BODY_MODELS, SPRING_MODELS

    add_substeps_argument(parser, scope=scope)
    parser.add_argument(
        "--springs", choices=SPRING_MODELS, default=None,
        help="the voxels' springs: explicit (spring forces over substeps), soft (dyn4j's soft "
        "distance joints solved among the impulses at h = 1/60 s, as 2D-VSR-Sim: its gaits, at "
        "about 2x the physics' cost; docs/simulator.md §2) or dyn4j (the same solver over all "
        "18 of 2D-VSR-Sim's joints a voxel, each as stiff as dyn4j 3.3 makes it from its "
        "effective mass at every step: its heights, a research option; README, 'Physics "
        "model'). Default: a genome's, else the fidelity profile's (described: explicit, "
        "2d-vsr-sim: soft)",
    )  # fmt: skip
    parser.add_argument(
        "--bodies", choices=BODY_MODELS, default=None,
        help="the corner squares as bodies: vertices (the welded squares of a grid vertex are "
        "one rigid body, one fixed solver order) or squares (every square its own body as in "
        "2D-VSR-Sim: the welds are joints, the diagonal squares collide, and each robot is "
        "solved in dyn4j's island order, whose changes give ensembles 2D-VSR-Sim's spread; soft "
        "or dyn4j springs; experimental: a robot at rest keeps ~1e-5 J of motion, and "
        "full-amplitude actuation at 4-5 Hz can blow it up; docs/simulator.md §2, its limits). "
        "Default: a genome's, else vertices",
    )  # fmt: skip


def add_episode_arguments(
    parser: argparse.ArgumentParser, *, title: str | None = "episode"
) -> argparse._ArgumentGroup:
    """Add the episode flags of docs/interfaces.md to ``parser`` (definitions only).

    Destinations: ``morphology sensors terrain duration controller layers nc signal_update
    fidelity genome prune t_prune t_start record seed``; ``explicit_flags`` holds those given on
    the command line (read it with :func:`explicit_flags`). Override a default with
    ``parser.set_defaults(...)``. Returns the argument group so callers can add related flags
    next to them.
    """
    d = EPISODE_DEFAULTS
    group = parser.add_argument_group(title) if title else parser
    parser.set_defaults(**{EXPLICIT_ATTR: None})
    group.add_argument(
        "--morphology",
        action=_ExplicitStore,
        metavar="SHAPE",
        default=d["morphology"],
        help="robot shape, e.g. biped-4x3, worm-5x1 (see: vsr info morphology); "
        "default: %(default)s",
    )
    group.add_argument(
        "--sensors",
        action=_ExplicitStore,
        metavar="CONF",
        default=d["sensors"],
        help="sensor configuration of the voxels, e.g. spined-touch-sighted, uniform; default: "
        "%(default)s, except uniform for homo-distributed (its one network needs the same number "
        "of readings in every voxel)",
    )
    group.add_argument(
        "--terrain",
        action=_ExplicitStore,
        metavar="NAME",
        default=d["terrain"],
        help="terrain: flat, hilly-H-W-SEED or hilly-H-W-rnd, ... (see: vsr info terrain); "
        "default: %(default)s",
    )
    group.add_argument(
        "--duration",
        action=_ExplicitStore,
        metavar="SECONDS",
        type=episode_duration,
        default=d["duration"],
        help="simulated time of the episode, t_f; default: %(default)s s",
    )
    group.add_argument(
        "--controller",
        action=_ExplicitStore,
        metavar="KIND",
        default=d["controller"],
        help="constant:F | sinusoid:FREQ:PHASE_PER_COLUMN (voxel in grid column x gets "
        "sin(2*pi*FREQ*t - PHASE*x)) | centralized | homo-distributed | hetero-distributed; "
        "default: %(default)s",
    )
    group.add_argument(
        "--layers",
        action=_ExplicitStore,
        metavar="N",
        type=non_negative_int,
        default=d["layers"],
        help="hidden layers of the MLP(s) of a neural controller; default: %(default)s",
    )
    group.add_argument(
        "--nc",
        action=_ExplicitStore,
        metavar="N",
        type=non_negative_int,
        default=d["nc"],
        help="communication channels per side between neighbouring voxels of a distributed "
        "controller (n_c); default: %(default)s",
    )
    group.add_argument(
        "--signal-update",
        action=_ExplicitStore,
        choices=("delayed", "in-place"),
        default=d["signal_update"],
        help="distributed controllers: delayed (the paper: a voxel reads its neighbours' outputs "
        "of the previous step) or in-place (2D-VSR-Sim: voxels updated in voxel order, reading "
        "the S and W neighbours' outputs of this step); default: %(default)s",
    )
    group.add_argument(
        "--fidelity",
        action=_ExplicitStore,
        choices=FIDELITIES,
        default=d["fidelity"],
        help="which reference the model follows where the paper's code and text differ (vision "
        "ray angles, touch window, tanh on the MLP inputs, floor or round of the pruned count, "
        "re-pruning every step, signal-variance compensation): described (the paper's text) or "
        "2d-vsr-sim (2D-VSR-Sim v1.9, which made the paper's figures); default: %(default)s, "
        "or the genome file's",
    )
    group.add_argument(
        "--genome",
        action=_ExplicitStore,
        metavar="FILE.json|random:SEED",
        default=d["genome"],
        help="controller parameters of a neural controller: a genome JSON file (e.g. best.json "
        "of vsr evolve; its architecture, morphology, sensors, layers, nc and pruning apply to "
        "every flag not given) or random:SEED for theta ~ U(-1, 1); default: random:SEED with "
        "SEED = --seed",
    )
    group.add_argument(
        "--prune",
        action=_ExplicitStore,
        metavar="CRITERION:RATE[:SCOPE]",
        default=d["prune"],
        help="prune the network at --t-prune: criterion weight, signal-mean, abs-signal-mean, "
        "signal-variance or random; RATE in [0, 1] (fraction of synapses removed); scope network "
        "(default), layer or neuron; 'none' for no pruning. Default: no pruning (or the genome "
        "file's)",
    )
    group.add_argument(
        "--t-prune",
        action=_ExplicitStore,
        metavar="SECONDS",
        type=non_negative_float,
        default=d["t_prune"],
        help="simulated time t_p at which pruning happens, before --duration's end (with "
        "--prune, a later one is refused: it would never happen); default: %(default)s s",
    )
    group.add_argument(
        "--t-start",
        action=_ExplicitStore,
        metavar="SECONDS",
        type=non_negative_float,
        default=d["t_start"],
        help="start t_i of the window [t_i, t_f] over which the velocity v_x is measured, "
        "before --duration's end; default: %(default)s s (in a shorter episode: the whole "
        "episode)",
    )
    group.add_argument(
        "--record",
        action=_ExplicitStore,
        metavar="BAGDIR",
        default=d["record"],
        help="record the episode as a new rosbag2 directory (MCAP, zstd) at BAGDIR; a path "
        "ending in .npz writes one Recording file instead (in-process only). Neither may exist",
    )
    group.add_argument(
        "--seed",
        action=_ExplicitStore,
        metavar="N",
        type=int,
        default=d["seed"],
        help="seed of the random terrain (hilly-...-rnd) and of any other randomness; "
        "default: %(default)s",
    )
    return group


__all__ = [
    "EPISODE_DEFAULTS",
    "EXPLICIT_ATTR",
    "add_episode_arguments",
    "add_force_argument",
    "add_json_argument",
    "add_substeps_argument",
    "episode_duration",
    "explicit_flags",
    "non_negative_float",
    "non_negative_int",
    "population_size",
    "positive_float",
    "positive_int",
    "print_json",
    "to_jsonable",
]
