"""``vsr demo``: the whole story of the paper in a few minutes, into one report folder.

1. **Evolve** a centralized one-hidden-layer MLP for the biped with pruning (ES of §5.2, a small
   budget, post-pruning fitness), in-process: ``evolution/`` (config, history, best.json).
2. **Run the best through the ROS 2 graph** (sim and controller nodes as processes, lockstep, the
   prune service called at t_p) on flat terrain, recorded by the simulator node into a bag:
   ``episode_bag/``. The same episode in-process must give the same v_x floats (checked).
3. The same best **without pruning**, in-process, recorded: the reference behaviour.
4. **Analyse** both recordings (§5.5 features before/after pruning, PCA): ``behaviour/``.
5. **Render** the bag (GIF animation and PNG film strip) and the fitness history.
6. ``summary.json`` (every number above) and ``README.md`` (what each file is).

If the ROS 2 graph cannot run (no rclpy, discovery failing), the report is still written from an
in-process recording of the same episode, and ``summary.json`` says why (``ros.ok: false``).
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vsr_evolution_pkg.evolution.plots import plot_history
from vsr_sim_pkg.errors import VsrInputError

if TYPE_CHECKING:  # the CLI imports this module to show the defaults: keep it light
    from vsr_evolution_pkg.evolution.episodes import EpisodeSpec


@dataclass(frozen=True)
class DemoConfig:
    """The budget and protocol of the demo (``vsr demo --help`` shows the defaults)."""

    pop: int = 24
    gens: int = 30
    duration_s: float = 30.0
    t_prune_s: float = 10.0
    prune: str = "weight:0.5"
    seed: int = 1
    gif_speed: float = 2.0

    def __post_init__(self) -> None:
        if not 5.0 < self.t_prune_s < self.duration_s:
            raise VsrInputError(
                f"bad --t-prune {self.t_prune_s:g}: allowed is 5 < t_p < --duration "
                f"{self.duration_s:g} (the behaviour windows are 5..t_p and t_p..end)"
            )


def _episode(config: DemoConfig, **changes: Any) -> EpisodeSpec:
    from vsr_evolution_pkg.evolution.episodes import EpisodeSpec

    base = EpisodeSpec(
        morphology="biped-4x3", sensors="spined-touch-sighted", terrain="hilly-1-10-rnd",
        duration_s=config.duration_s, controller="centralized", layers=1,
        t_start_s=config.t_prune_s, seed=config.seed, prune=config.prune,
        t_prune_s=config.t_prune_s,
    )  # fmt: skip
    return dataclasses.replace(base, **changes)


def _step(log: Callable[[str], None], timings: dict[str, float], name: str) -> Callable[[], None]:
    log(f"demo: {name}")
    started = time.perf_counter()

    def done() -> None:
        timings[name] = round(time.perf_counter() - started, 3)

    return done


def run_demo(config: DemoConfig, out: str | Path, *, progress: bool = True,
             log: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Run every step into ``out`` (created; must be new or empty); return the summary."""
    from vsr_evolution_pkg.evolution.es import ESParams
    from vsr_evolution_pkg.evolution.runs import EvolutionConfig, run_evolution
    from vsr_sim_pkg.files import MARKER, atomic_write_text, claim_output_dir, write_json

    # the ES's and the episode's own checks (population size, times) before anything is made
    evo_config = EvolutionConfig(_episode(config), ESParams(n_pop=config.pop), config.gens)
    out = Path(out)
    if out.exists() and any(p.name != MARKER for p in out.iterdir()):
        raise VsrInputError(f"--out {str(out)!r} exists and is not empty: choose a new folder "
                            "(nothing was overwritten)")  # fmt: skip
    claim_output_dir(out, "report folder")
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    timings: dict[str, float] = {}
    summary: dict[str, Any] = {"config": dataclasses.asdict(config), "timings_s": timings}

    done = _step(log, timings, f"evolving ({config.pop} robots x {config.gens + 1} generations, "
                 f"{config.duration_s:g} s episodes, pruning {config.prune} at "
                 f"{config.t_prune_s:g} s)")  # fmt: skip
    summary["evolution"] = run_evolution(evo_config, out / "evolution", progress=progress)
    best = str(out / "evolution" / "best.json")
    done()

    replay = _episode(config, terrain="flat", genome=best, t_start_s=5.0)
    done = _step(log, timings, "running the best through the ROS 2 graph (recording a bag)")
    bag = out / "episode_bag"
    summary["ros"] = _ros_episode(dataclasses.replace(replay, record=str(bag)))
    done()

    done = _step(log, timings, "the same episode in-process (and without pruning)")
    summary["in_process"] = _simulate(replay)
    summary["same_vx"] = bool(summary["ros"].get("ok")) and all(
        summary["ros"]["summary"].get(k) == summary["in_process"].get(k)
        for k in ("vx", "vx_pre", "vx_post")
    )
    if not summary["ros"].get("ok"):  # the report still needs a recording of the episode
        if bag.is_dir():  # what the failed graph episode left (the demo's own output)
            shutil.rmtree(bag)
        _simulate(dataclasses.replace(replay, record=str(bag)))
    unpruned = out / "unpruned_bag"
    summary["unpruned"] = _simulate(dataclasses.replace(replay, prune=None, record=str(unpruned)))
    done()

    done = _step(log, timings, "behaviour analysis (§5.5) of the recordings")
    from vsr_evolution_pkg.analysis.behaviour import analyze

    criterion, rate = config.prune.split(":")[:2]
    labels = {
        str(bag): {"criterion": criterion, "rate": float(rate), "run": "pruned"},
        str(unpruned): {"criterion": "none", "rate": 0.0, "run": "unpruned"},
    }
    windows = ((5.0, config.t_prune_s), (config.t_prune_s, config.duration_s))
    summary["behaviour"] = analyze([str(bag), str(unpruned)], out / "behaviour", windows, labels)
    done()

    done = _step(log, timings, "rendering (GIF, film strip, fitness history)")
    from vsr_evolution_pkg.analysis.bags import load_source
    from vsr_sim_pkg.render import render

    recording = load_source(bag)
    files = {
        "gif": str(render(recording, out / "episode.gif", speed=config.gif_speed)),
        "film_strip": str(render(recording, out / "episode.png")),
        "fitness": str(
            plot_history(
                out / "evolution" / "history.csv",
                out / "fitness.png",
                "evolution with pruning (post-pruning fitness)",
            )
        ),
    }
    summary["files"] = files | {"bag": str(bag), "unpruned_bag": str(unpruned),
                                "features": str(out / "behaviour" / "features.csv"),
                                "evolution": str(out / "evolution")}  # fmt: skip
    done()
    summary["total_s"] = round(sum(timings.values()), 3)
    write_json(out / "summary.json", summary, indent=2)
    atomic_write_text(out / "README.md", _report(summary))
    return summary


def _ros_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """The graph episode's summary, or why it could not run (the demo goes on without it)."""
    try:
        from vsr_evolution_pkg.graph.episode import run_ros_episode

        return {"ok": True, "summary": run_ros_episode(spec)}
    except ImportError as exc:
        return {"ok": False, "error": f"ROS 2 is not installed here: {exc}"}
    except Exception as exc:  # reported in summary.json; the in-process part still runs
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}


def _simulate(spec: EpisodeSpec) -> dict[str, Any]:
    from vsr_evolution_pkg.evolution.episodes import run_single_episode

    return run_single_episode(spec)


def _fmt(value: Any) -> str:
    return "n/a" if value is None else f"{value:.4f}"


def _report(summary: dict[str, Any]) -> str:
    """The report folder's README: the numbers and what each file is."""
    evo, ros, inp = summary["evolution"], summary["ros"], summary["in_process"]
    cfg = summary["config"]
    lines = [
        "# vsr demo report",
        "",
        f"- Evolution: {evo['generations'] + 1} generations x {cfg['pop']} robots, pruning "
        f"{cfg['prune']} at {cfg['t_prune_s']:g} s; the last generation's best fitness "
        f"{_fmt(evo['best'])} m/s (each generation on fresh terrains, so an earlier one's can be "
        f"higher; {evo['wall_s']:.1f} s).",
    ]
    if ros.get("ok"):
        r = ros["summary"]
        lines.append(
            f"- Through the ROS 2 graph on flat terrain: v_x {_fmt(r['vx'])} m/s (pre-pruning "
            f"{_fmt(r.get('vx_pre'))}, post-pruning {_fmt(r.get('vx_post'))}), "
            f"{r.get('steps_per_s', 0):.0f} lockstep steps/s; in-process gives "
            + ("the same floats." if summary["same_vx"] else f"DIFFERENT v_x {_fmt(inp['vx'])}.")
        )
    else:
        lines.append(f"- The ROS 2 graph could not run ({ros['error']}); the bag was recorded "
                     f"in-process instead: v_x {_fmt(inp['vx'])} m/s.")  # fmt: skip
    lines += [
        f"- Without pruning (in-process): v_x {_fmt(summary['unpruned']['vx'])} m/s.",
        "",
        "| file | what |",
        "|---|---|",
        "| `episode.gif`, `episode.png` | the recorded episode (voxels coloured by area ratio; "
        "pruning marked) |",
        "| `fitness.png` | best, median and worst fitness of each generation |",
        "| `episode_bag/`, `unpruned_bag/` | rosbag2 MCAP bags (`vsr bag info`, Foxglove) |",
        "| `behaviour/` | §5.5 features (`features.csv`), PCA (`pca.csv`, `pca.png`, "
        "`scatter.png`) |",
        "| `evolution/` | the run directory (`config.yaml`, `history.csv`, `best.json`) |",
        "| `summary.json` | every number of this report |",
        "",
        f"Total {summary['total_s']:.1f} s: "
        + ", ".join(f"{k.split(' (')[0]} {v:.1f} s" for k, v in summary["timings_s"].items()),
        "",
    ]
    return "\n".join(lines)
