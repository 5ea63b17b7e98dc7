"""``vsr info``: what a morphology (with its sensors) or a terrain looks like.

* ``vsr info morphology SHAPE --sensors CONF [--json]``: grid, voxel order, sensors per voxel,
  ``n_readings`` (the length of the centralized input vector).
* ``vsr info terrain NAME [--seed N] [--json]``: the ground polyline.
"""

from __future__ import annotations

import argparse
from typing import Any

from vsr_evolution_pkg.cli.common import EPISODE_DEFAULTS, add_json_argument, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vsr info`` and its subcommands."""
    parser = subparsers.add_parser(
        "info",
        help="describe a morphology with its sensors, or a terrain",
        description="Describe a morphology with its sensors, or a terrain.",
    )
    parser.set_defaults(func=run)  # the subcommands below set their own func
    sub = parser.add_subparsers(dest="info_command", metavar="WHAT", required=True)

    morph = sub.add_parser(
        "morphology",
        help="grid, voxel order, sensors per voxel and n_readings of a robot",
        description="Grid (top row first), voxel order, sensors per voxel and n_readings "
        "(length of the centralized input vector) of a robot shape with a sensor configuration.",
    )
    morph.add_argument(
        "shape",
        metavar="SHAPE",
        help="biped-WxH, worm-WxH, box-WxH, or a grid string such as 1111-1111-1001 "
        "(rows top first, '1' voxel, '0' empty)",
    )
    morph.add_argument(
        "--sensors",
        metavar="CONF",
        default=EPISODE_DEFAULTS["sensors"],
        help="sensor configuration: spined-touch-sighted, uniform or uniform-K1-K2-... "
        "(K among area, touch, velocity, vision); default: %(default)s",
    )
    add_json_argument(morph)
    morph.set_defaults(func=run_morphology)

    terrain = sub.add_parser(
        "terrain",
        help="the ground polyline of a terrain",
        description="The ground polyline of a terrain: its points [[x, y], ...].",
    )
    terrain.add_argument(
        "name",
        metavar="NAME",
        help="flat, hilly-H-W-SEED, steppy-H-W-SEED, uphill-A, downhill-A "
        "(SEED may be 'rnd', then give --seed)",
    )
    terrain.add_argument(
        "--seed",
        metavar="N",
        type=int,
        default=None,
        help="seed for a random terrain (hilly-H-W-rnd / steppy-H-W-rnd)",
    )
    add_json_argument(terrain)
    terrain.set_defaults(func=run_terrain)


# ---------------------------------------------------------------------------------------------


def morphology_info(shape: str, sensors: str) -> dict[str, Any]:
    """The JSON object of ``vsr info morphology``."""
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.sensors import parse_sensor_config

    morphology = parse_morphology(shape)
    layout = parse_sensor_config(sensors, morphology)
    return {
        "morphology": morphology.name,
        "sensors_config": layout.name,
        "width": morphology.width,
        "height": morphology.height,
        "grid": list(morphology.rows_top_down()),
        "voxel_order": [[int(x), int(y)] for x, y in morphology.voxels],
        "sensors": [list(kinds) for kinds in layout.sensors],
        "readings_per_voxel": list(layout.readings_per_voxel),
        "labels": list(layout.labels),
        "n_readings": int(layout.n_readings),
        "n_voxels": int(morphology.n_voxels),
    }


def run_morphology(args: argparse.Namespace) -> int:
    """``vsr info morphology``."""
    info = morphology_info(args.shape, args.sensors)
    if args.json:
        print_json(info)
        return 0
    lines = [
        f"morphology {info['morphology']}: {info['width']}x{info['height']} grid (W x H), "
        f"{info['n_voxels']} voxels",
        "grid (top row first, X voxel, . empty):",
        *(f"  {row}" for row in info["grid"]),
        f"sensors {info['sensors_config']}: {info['n_readings']} readings",
        "voxel order (index: (x, y), readings, sensors):",
    ]
    for i, ((x, y), kinds, n) in enumerate(
        zip(info["voxel_order"], info["sensors"], info["readings_per_voxel"], strict=True)
    ):
        lines.append(f"  {i:3d}: ({x}, {y})  {n:2d}  {', '.join(kinds) or '-'}")
    print("\n".join(lines))
    return 0


def terrain_info(name: str, seed: int | None = None) -> dict[str, Any]:
    """The JSON object of ``vsr info terrain``."""
    from vsr_sim_pkg.terrain import build_terrain

    terrain = build_terrain(name, seed=seed)
    points = [[float(x), float(y)] for x, y in terrain.points]
    return {"name": terrain.name, "points": points, "n_points": len(points)}


def run_terrain(args: argparse.Namespace) -> int:
    """``vsr info terrain``."""
    info = terrain_info(args.name, args.seed)
    if args.json:
        print_json(info)
        return 0
    xs = [p[0] for p in info["points"]]
    ys = [p[1] for p in info["points"]]
    lines = [
        f"terrain {info['name']}: {info['n_points']} points, "
        f"x from {min(xs):g} to {max(xs):g}, y from {min(ys):g} to {max(ys):g}",
        "points (x, y):",
        *(f"  {x:10.4f} {y:10.4f}" for x, y in info["points"]),
    ]
    print("\n".join(lines))
    return 0


def run(args: argparse.Namespace) -> int:
    """Dispatch to the ``vsr info`` subcommand (argparse normally sets ``func`` directly)."""
    handlers = {"morphology": run_morphology, "terrain": run_terrain}
    return handlers[args.info_command](args)
