"""``vsr info``: what a morphology (with its sensors) or a terrain looks like.

* ``vsr info morphology SHAPE --sensors CONF [--json]``: grid, voxel order, sensors per voxel,
  ``n_readings`` (the length of the centralized input vector).
* ``vsr info terrain NAME [--seed N] [--json]``: the ground polyline.
* ``vsr info params --morphology SHAPE --sensors CONF --controller ARCH --layers N [--nc 2]
  [--json]``: ``params``, the length of θ, and the layer sizes of the networks.
"""

from __future__ import annotations

import argparse
from typing import Any

from vsr_evolution_pkg.cli.common import (
    EPISODE_DEFAULTS,
    add_json_argument,
    non_negative_int,
    print_json,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vsr info`` and its subcommands."""
    parser = subparsers.add_parser(
        "info",
        help="describe a morphology with its sensors, a terrain, or a controller's size",
        description="Describe a morphology with its sensors, a terrain, or the number of "
        "parameters of a neural controller.",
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

    params = sub.add_parser(
        "params",
        help="length of theta (params) of a neural controller",
        description="Length of the parameter vector theta of a neural controller (the genome "
        "size evolution searches) and the layer sizes of its networks. Hidden layers are as wide "
        "as their network's input; distributed voxel networks read their sensors plus 4*nc "
        "communication values and output 1 + 4*nc values.",
    )
    params.add_argument(
        "--morphology",
        metavar="SHAPE",
        default=EPISODE_DEFAULTS["morphology"],
        help="robot shape (see: vsr info morphology); default: %(default)s",
    )
    params.add_argument(
        "--sensors",
        metavar="CONF",
        default=None,
        help="sensor configuration; default: spined-touch-sighted, or uniform for homo-distributed",
    )
    params.add_argument(
        "--controller",
        metavar="ARCH",
        default="centralized",
        help="centralized | homo-distributed | hetero-distributed; default: %(default)s",
    )
    params.add_argument(
        "--layers",
        metavar="N",
        type=non_negative_int,
        default=EPISODE_DEFAULTS["layers"],
        help="hidden layers per network; default: %(default)s",
    )
    params.add_argument(
        "--nc",
        metavar="N",
        type=non_negative_int,
        default=EPISODE_DEFAULTS["nc"],
        help="communication channels per side (distributed only); default: %(default)s",
    )
    add_json_argument(params)
    params.set_defaults(func=run_params)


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


def params_info(
    controller: str, shape: str, sensors: str | None, layers: int, nc: int
) -> dict[str, Any]:
    """The JSON object of ``vsr info params``."""
    from vsr_controller_pkg.controllers import controller_topologies
    from vsr_controller_pkg.mlp import n_params
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.sensors import parse_sensor_config

    if sensors is None:
        sensors = "uniform" if controller == "homo-distributed" else EPISODE_DEFAULTS["sensors"]
    morphology = parse_morphology(shape)
    layout = parse_sensor_config(sensors, morphology)
    topologies = controller_topologies(controller, morphology, layout, layers, nc)
    info: dict[str, Any] = {
        "controller": controller,
        "morphology": morphology.name,
        "sensors": layout.name,
        "layers": layers,
        "params": sum(n_params(t) for t in topologies),
    }
    if controller != "centralized":
        info["nc"] = nc
    if controller == "hetero-distributed":
        info["voxel_topologies"] = [list(t) for t in topologies]
        info["voxel_params"] = [n_params(t) for t in topologies]
    else:
        info["topology"] = list(topologies[0])
    if controller == "homo-distributed":
        info["voxels"] = morphology.n_voxels  # the one network runs in every voxel
    return info


def run_params(args: argparse.Namespace) -> int:
    """``vsr info params``."""
    info = params_info(args.controller, args.morphology, args.sensors, args.layers, args.nc)
    if args.json:
        print_json(info)
        return 0
    head = (
        f"{info['controller']} controller of {info['morphology']} with {info['sensors']} "
        f"sensors, {info['layers']} hidden layer(s)"
    )
    if "nc" in info:
        head += f", nc = {info['nc']}"
    lines = [head, f"params: {info['params']}"]
    if "topology" in info:
        sizes = "-".join(map(str, info["topology"]))
        shared = f" (cloned into all {info['voxels']} voxels)" if "voxels" in info else ""
        lines.append(f"network: {sizes}{shared}")
    else:
        for i, (sizes, p) in enumerate(
            zip(info["voxel_topologies"], info["voxel_params"], strict=True)
        ):
            lines.append(f"  voxel {i:3d}: {'-'.join(map(str, sizes))}  ({p} params)")
    print("\n".join(lines))
    return 0


def run(args: argparse.Namespace) -> int:
    """Dispatch to the ``vsr info`` subcommand (argparse normally sets ``func`` directly)."""
    handlers = {"morphology": run_morphology, "terrain": run_terrain, "params": run_params}
    return handlers[args.info_command](args)
