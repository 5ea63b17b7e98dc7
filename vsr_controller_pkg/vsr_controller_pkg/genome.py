"""Genomes: a controller's parameters θ together with the configuration they only make sense in.

A θ vector is meaningless without the network it parametrises: the same 1 620 numbers drive a
centralized 35-35-10 MLP for biped-4x3 with spined-touch-sighted sensors and nothing else. So a
genome file (docs/interfaces.md, "Files") stores the controller configuration beside θ, and loading
it for another morphology, sensor configuration or architecture is an error that names the mismatch,
never a silently different robot.

File format (JSON, one object)::

    {"format": "vsr-genome", "version": 1,
     "architecture": "centralized",
     "morphology": {"name": "biped-4x3", "grid": "1111-1111-1001"},
     "sensors": "spined-touch-sighted", "layers": 1, "nc": 2,
     "pruning": {"criterion": "weight", "rate": 0.5, "scope": "network", "t_prune": 20.0} | null,
     "fidelity": "described" | "2d-vsr-sim", ["substeps": 32,] ["springs": "dyn4j",]
     ["bodies": "squares",]
     "params": 1620, "theta": [...], "metadata": {...}}

θ is written with ``repr`` precision (Python's shortest round-tripping float), so a loaded genome
reproduces the run bit for bit. ``pruning`` records the variant the genome was evolved (or is
meant to be run) with, ``fidelity`` the profile of its evolution (:mod:`vsr_sim_pkg.fidelity`;
files without it were made before profiles existed, under ``described``), ``substeps`` the
physics substeps per control step of its evolution where they were chosen (absent: the springs'
own), ``springs`` and ``bodies`` the simulator's model where it was chosen (absent: the profile's
springs, the ``vertices`` bodies); ``metadata`` is free (fitness, generation, seed, …).

``random:SEED`` stands for θ ~ U(−1, 1)^p drawn with ``numpy.random.default_rng(SEED)``: the
ES's initial distribution (Algorithm 2), reproducible from the seed alone.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import BODY_MODELS, SPRING_MODELS
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.fidelity import fidelity as check_fidelity
from vsr_sim_pkg.files import atomic_write_text, load_json
from vsr_sim_pkg.morphology import Morphology, parse_morphology
from vsr_sim_pkg.sensors import SensorLayout, parse_sensor_config

from .controllers import ARCHITECTURES, controller_params
from .pruning import PruneSpec, parse_prune_spec

__all__ = [
    "FORMAT",
    "VERSION",
    "ControllerConfig",
    "Genome",
    "is_random_genome",
    "load_genome",
    "parse_random_seed",
    "random_genome",
    "resolve_genome",
    "save_genome",
]

FORMAT = "vsr-genome"
VERSION = 1


@dataclass(frozen=True)
class ControllerConfig:
    """What θ parametrises: architecture, robot, sensors, topology, the pruning variant, and
    the fidelity profile, the physics substeps and the simulator's model it was evolved under (θ
    means the same numbers, but the robot does not move the same under another profile, step or
    model; ``substeps`` None: the springs' own; ``springs`` None: the profile's)."""

    architecture: str
    morphology: Morphology
    sensors: str
    layers: int
    nc: int = 2
    prune: PruneSpec | None = None
    t_prune_s: float = 20.0
    fidelity: str = DEFAULT_FIDELITY
    substeps: int | None = None
    springs: str | None = None
    bodies: str = "vertices"

    def __post_init__(self) -> None:
        """Normalise names to objects and check that the configuration can be built."""
        check_fidelity(self.fidelity)
        if self.springs is not None and self.springs not in SPRING_MODELS:
            raise VsrInputError(
                f"unknown springs {self.springs!r}: allowed are {', '.join(SPRING_MODELS)}"
            )
        if self.bodies not in BODY_MODELS:
            raise VsrInputError(
                f"unknown bodies {self.bodies!r}: allowed are {', '.join(BODY_MODELS)}"
            )
        if self.substeps is not None and (
            isinstance(self.substeps, bool) or not isinstance(self.substeps, int)
        ):  # its range depends on the springs: the simulator's options check it
            raise VsrInputError(f"substeps must be an integer: got {self.substeps!r}")
        if isinstance(self.morphology, str):
            object.__setattr__(self, "morphology", parse_morphology(self.morphology))
        if isinstance(self.prune, str):
            object.__setattr__(self, "prune", parse_prune_spec(self.prune))
        if self.architecture not in ARCHITECTURES:
            raise VsrInputError(
                f"unknown controller architecture {self.architecture!r}: allowed "
                + ", ".join(ARCHITECTURES)
            )
        if not (math.isfinite(self.t_prune_s) and self.t_prune_s >= 0):
            raise VsrInputError(f"t_prune must be a finite number >= 0: got {self.t_prune_s!r}")
        self.n_params  # noqa: B018  (validates sensors, layers, nc and homo's uniformity)

    @property
    def n_params(self) -> int:
        """Length of θ for this configuration."""
        return controller_params(
            self.architecture, self.morphology, self.sensors, self.layers, self.nc
        )

    @property
    def sensor_layout(self) -> SensorLayout:
        """The :class:`~vsr_sim_pkg.sensors.SensorLayout` of the sensors on the morphology."""
        return parse_sensor_config(self.sensors, self.morphology)

    def describe(self) -> str:
        """A short human description, used in mismatch messages."""
        comm = "" if self.architecture == "centralized" else f", nc {self.nc}"
        return (
            f"{self.architecture}, {self.morphology.name}, {self.sensors} sensors, "
            f"{self.layers} hidden layer(s){comm}"
        )

    def mismatches(self, other: ControllerConfig) -> list[str]:
        """What differs from ``other`` in what θ depends on (pruning is not part of it)."""
        out = []
        if self.architecture != other.architecture:
            out.append(f"architecture {self.architecture!r} (not {other.architecture!r})")
        if self.morphology != other.morphology:
            out.append(
                f"morphology {self.morphology.name!r} = {self.morphology.to_grid_string()} "
                f"(not {other.morphology.name!r} = {other.morphology.to_grid_string()})"
            )
        if self.sensors != other.sensors:
            out.append(f"sensors {self.sensors!r} (not {other.sensors!r})")
        if self.layers != other.layers:
            out.append(f"layers {self.layers} (not {other.layers})")
        if self.architecture != "centralized" and self.nc != other.nc:
            out.append(f"nc {self.nc} (not {other.nc})")
        return out

    def to_dict(self) -> dict[str, Any]:
        """The configuration part of the genome JSON."""
        pruning = None
        if self.prune is not None:
            pruning = {
                "criterion": self.prune.criterion,
                "rate": self.prune.rate,
                "scope": self.prune.scope,
                "t_prune": self.t_prune_s,
            }
        return {
            "architecture": self.architecture,
            "morphology": {"name": self.morphology.name, "grid": self.morphology.to_grid_string()},
            "sensors": self.sensors,
            "layers": self.layers,
            "nc": self.nc,
            "pruning": pruning,
            "fidelity": self.fidelity,
        } | {
            key: value
            for key, value, unset in (("substeps", self.substeps, None),
                                      ("springs", self.springs, None),
                                      ("bodies", self.bodies, "vertices"))
            if value != unset
        }  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "genome") -> ControllerConfig:
        """Inverse of :meth:`to_dict`; a VsrInputError naming the missing or bad field."""
        try:
            morph = _object(data["morphology"], "morphology", '{"name": …, "grid": "1111-…"}')
            grid = parse_morphology(morph["grid"])
            morphology = Morphology(str(morph.get("name", morph["grid"])), grid.grid)
            pruning = data.get("pruning")
            prune, t_prune = None, 20.0
            if pruning is not None:
                pruning = _object(pruning, "pruning", '{"criterion": …, "rate": …}')
                prune = PruneSpec(
                    pruning["criterion"], pruning["rate"], pruning.get("scope", "network")
                )
                t_prune = float(pruning.get("t_prune", 20.0))
            return cls(
                architecture=data["architecture"],
                morphology=morphology,
                sensors=data["sensors"],
                layers=_int(data["layers"], "layers"),
                nc=_int(data.get("nc", 2), "nc"),
                prune=prune,
                t_prune_s=t_prune,
                fidelity=data.get("fidelity", DEFAULT_FIDELITY),
                substeps=data.get("substeps"),
                springs=data.get("springs"),
                bodies=data.get("bodies", "vertices"),
            )
        except KeyError as exc:
            raise VsrInputError(f"{source} is not a vsr genome: missing field {exc}") from None
        except VsrInputError as exc:
            raise VsrInputError(f"{source}: {exc}") from None
        except (TypeError, AttributeError, ValueError) as exc:
            detail = " ".join(str(exc).split())
            raise VsrInputError(
                f"{source} is not a vsr genome: malformed configuration ({detail})"
            ) from None


def _int(value: object, name: str) -> int:
    """A field that must be an integer >= 0 (the caller names the file)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise VsrInputError(f"{name} must be an integer >= 0: got {value!r}")
    return value


def _object(value: object, name: str, shape: str) -> dict[str, Any]:
    """A field that must be a JSON object (the caller names the file): a string there read as
    Python's "string indices must be integers"."""
    if not isinstance(value, dict):
        raise VsrInputError(f"{name} must be a JSON object {shape}: got {value!r}")
    return value


@dataclass(frozen=True)
class Genome:
    """θ (read-only float64 ``[p]``) and its :class:`ControllerConfig`."""

    config: ControllerConfig
    theta: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """θ as a read-only 1-D float64 copy of the configuration's length."""
        theta = np.array(self.theta, dtype=np.float64, copy=True)
        p = self.config.n_params
        if theta.ndim != 1 or theta.size != p:
            raise VsrInputError(
                f"genome has {theta.size} parameters: a {self.config.describe()} controller "
                f"needs {p}"
            )
        if not np.all(np.isfinite(theta)):
            raise VsrInputError("genome theta must be finite: got NaN or infinite entries")
        theta.setflags(write=False)
        object.__setattr__(self, "theta", theta)

    def check_compatible(self, config: ControllerConfig, source: str = "genome") -> None:
        """Raise VsrInputError naming what differs if θ cannot drive ``config``'s controller."""
        diff = self.config.mismatches(config)
        if diff:
            raise VsrInputError(
                f"{source} was made for another controller: it has " + "; ".join(diff)
            )

    def with_config(self, **changes: Any) -> Genome:
        """The same θ under a configuration with ``changes`` (e.g. another pruning variant)."""
        return Genome(replace(self.config, **changes), self.theta, dict(self.metadata))

    def to_dict(self) -> dict[str, Any]:
        """The genome JSON object."""
        return {
            "format": FORMAT,
            "version": VERSION,
            **self.config.to_dict(),
            "params": int(self.theta.size),
            "theta": [float(x) for x in self.theta],
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, data: Any, source: str = "genome") -> Genome:
        """Inverse of :meth:`to_dict`, with a VsrInputError for anything that is not a genome."""
        if not isinstance(data, dict) or data.get("format", FORMAT) != FORMAT:
            raise VsrInputError(f"{source} is not a vsr genome (a JSON object with 'theta')")
        if data.get("version", VERSION) != VERSION:
            raise VsrInputError(
                f"{source} has genome version {data.get('version')!r}: allowed {VERSION}"
            )
        config = ControllerConfig.from_dict(data, source)
        theta = data.get("theta")
        if not isinstance(theta, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in theta
        ):
            raise VsrInputError(f"{source}: theta must be a list of finite numbers")
        if len(theta) != config.n_params:
            raise VsrInputError(
                f"{source} has {len(theta)} parameters: a {config.describe()} controller "
                f"needs {config.n_params}"
            )
        metadata = data.get("metadata") or {}
        if not isinstance(metadata, dict):
            raise VsrInputError(f"{source}: metadata must be a JSON object")
        return cls(config, np.asarray(theta, dtype=np.float64), metadata)


def save_genome(genome: Genome, path: str | Path) -> Path:
    """Write ``genome`` as JSON atomically (write then rename: a crash never leaves half a file)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, json.dumps(genome.to_dict(), allow_nan=False) + "\n")


def load_genome(path: str | Path) -> Genome:
    """Read a genome file. FileNotFoundError propagates (the CLI maps it); anything else that is
    not a valid genome (not UTF-8 JSON, nested too deeply, a bad field) is a VsrInputError."""
    p = Path(path)
    return Genome.from_dict(load_json(p, "genome"), source=f"genome {str(p)!r}")


def is_random_genome(text: str) -> bool:
    """Whether ``text`` is a ``random:SEED`` genome argument."""
    return isinstance(text, str) and text.startswith("random:")


def parse_random_seed(text: str) -> int:
    """The SEED of ``random:SEED`` (a non-negative integer)."""
    seed_text = text.split(":", 1)[1] if ":" in text else ""
    try:
        seed = int(seed_text)
    except ValueError:
        raise VsrInputError(
            f"bad genome {text!r}: allowed FILE.json or random:SEED with SEED an integer >= 0"
        ) from None
    if seed < 0:
        raise VsrInputError(f"bad genome {text!r}: the seed must be >= 0")
    return seed


def random_genome(config: ControllerConfig, seed: int) -> Genome:
    """θ ~ U(−1, 1)^p from ``numpy.random.default_rng(seed)``."""
    theta = np.random.default_rng(int(seed)).uniform(-1.0, 1.0, size=config.n_params)
    return Genome(config, theta, {"random_seed": int(seed)})


def resolve_genome(text: str, config: ControllerConfig) -> Genome:
    """The genome named by the CLI's ``--genome FILE.json | random:SEED`` for ``config``.

    A file must have been made for ``config``'s architecture, morphology, sensors and topology;
    the returned genome carries ``config`` (so the caller's pruning variant is the one that runs).
    """
    if is_random_genome(text):
        return random_genome(config, parse_random_seed(text))
    genome = load_genome(text)
    genome.check_compatible(config, source=f"genome {text!r}")
    return Genome(config, genome.theta, dict(genome.metadata))
