"""One episode described by the CLI's episode flags: built, run, summarized.

One implementation shared by ``vsr simulate``, ``vsr render`` and (later) ``vsr episode`` and
the nodes, so that every front end runs exactly the same episode for the same flags.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from vsr_controller_pkg.open_loop import is_open_loop, parse_open_loop
from vsr_sim_pkg.episode import REPORT_TIMES_S, run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.recording import Recorder, Recording
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

NEURAL = ("centralized", "homo-distributed", "hetero-distributed")


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines an in-process episode (the CLI's episode flags)."""

    morphology: str = "biped-4x3"
    sensors: str = "spined-touch-sighted"
    terrain: str = "flat"
    duration_s: float = 60.0
    controller: str = "sinusoid:1.0:0.5"
    t_start_s: float = 20.0
    seed: int = 0
    substeps: int | None = None
    record: str | None = None


def episode_from_args(args: argparse.Namespace) -> EpisodeSpec:
    """The episode named by parsed ``add_episode_arguments`` flags (validated later, on build)."""
    if args.controller in NEURAL:
        raise VsrInputError(
            f"controller {args.controller!r} is not available yet in this build: allowed now are "
            "constant:F and sinusoid:FREQ:PHASE_PER_COLUMN"
        )
    if getattr(args, "prune", None):
        raise VsrInputError(
            f"--prune {args.prune!r} needs a neural controller (centralized, homo-distributed, "
            f"hetero-distributed); {args.controller!r} has no synapses to prune"
        )
    return EpisodeSpec(
        morphology=args.morphology,
        sensors=args.sensors,
        terrain=args.terrain,
        duration_s=args.duration,
        controller=args.controller,
        t_start_s=args.t_start,
        seed=args.seed,
        substeps=getattr(args, "substeps", None),
        record=getattr(args, "record", None),
    )


def run_single_episode(spec: EpisodeSpec) -> dict:
    """Run ``spec`` for one robot; return the JSON summary (and write the recording if asked)."""
    if spec.record is not None and Path(spec.record).suffix != ".npz":
        raise VsrInputError(
            f"cannot record to {spec.record!r}: this build records in-process episodes as a "
            ".npz recording (FILE.npz); rosbag2 bags are not available yet"
        )
    recording = None
    summary, recording = simulate_recorded(spec, keep=spec.record is not None)
    if recording is not None:
        summary["record"] = str(recording.save(spec.record))
    return summary


def simulate_recorded(spec: EpisodeSpec, *, keep: bool = True) -> tuple[dict, Recording | None]:
    """Run ``spec``; return the summary and, if ``keep``, the per-step recording."""
    morphology = parse_morphology(spec.morphology)
    sensors = parse_sensor_config(spec.sensors, morphology)
    terrain = build_terrain(spec.terrain, seed=spec.seed)
    if not is_open_loop(spec.controller):
        raise VsrInputError(
            f"unknown controller {spec.controller!r}: allowed are constant:F, "
            "sinusoid:FREQ:PHASE_PER_COLUMN, " + ", ".join(NEURAL)
        )
    controller = parse_open_loop(spec.controller, morphology)
    options = SimOptions() if spec.substeps is None else SimOptions(substeps=spec.substeps)
    world = BatchWorld(morphology, sensors, [terrain], options)
    recorder = Recorder(world) if keep else None
    result = run_episode(world, controller, spec.duration_s, recorder=recorder)
    t_end = float(result.t[-1])
    t0 = spec.t_start_s if spec.t_start_s < t_end else 0.0
    summary = {
        "morphology": morphology.name,
        "sensors": sensors.name,
        "terrain": terrain.name,
        "controller": spec.controller,
        "duration": spec.duration_s,
        "vx": float(result.velocity_x(t0)[0]),
        "vx_window": [t0, t_end],
        "centre": result.centre[-1, 0].tolist(),
        "centres": [
            [t, *result.centre_at(t)[0].tolist()] for t in REPORT_TIMES_S if t <= t_end + 1e-9
        ],
        "steps": result.steps,
        "wall_s": result.wall_s,
    }
    recording = recorder.recording({"summary": summary}) if recorder is not None else None
    return summary, recording
