"""``evolution_node``: one evolutionary run as a ROS 2 node (a thin adapter over
:mod:`vsr_evolution_pkg.evolution.runs`).

The run is exactly ``vsr evolve``'s: the same settings
(:data:`~vsr_evolution_pkg.evolution.settings.RUN_SETTINGS`, one parameter each, e.g. ``pop``,
``gens``, ``prune``, ``terrain``; ``config``: a YAML file of settings, e.g. a run's config.yaml,
under the parameters that are set; ``out``: the run directory), the same run directory and
checkpoints, the same result. ``backend`` is ``in-process`` (the population as one batch, the
fast default) or ``ros`` (each robot an episode through the graph: sim and controller nodes
started as processes in this node's domain).

Interface (names relative to the node's namespace, ``/vsr`` by default):

* action ``evolve`` (``vsr_interfaces/action/Evolve``): a goal runs the run. Its fields are the
  settings; a field left at its default (empty text, -1) takes the node's parameter, then the
  config file's value, then the default. A goal whose run directory holds a checkpoint continues
  it (``--resume`` semantics: the result is the one of an uninterrupted run), its settings by
  default the run's own ``config.yaml``: ``{out: DIR}`` alone resumes; one vsr made that holds
  no checkpoint starts again. Refusals name the parameters (``t_prune``), not the CLI's flags.
  Feedback: one ``EvolutionProgress`` (the ``history.csv`` row) per generation. Cancel ends the
  run after the generation in progress (state CANCELED, ``stopped`` in the result, checkpoint
  kept). One run at a time: a goal sent while one executes is aborted, naming the run.
* ``evolution/progress`` (``vsr_interfaces/msg/EvolutionProgress``, transient local: a late
  subscriber gets the rows so far, up to :data:`PROGRESS_HISTORY`): the same rows, for tools
  that watch a topic (``vsr ros topic echo``, a bag).
* ``autostart`` (default false) runs the parameters' run as soon as the node is up, without a
  goal; ``exit_when_done`` (default false) ends the process when a run has ended (exit code 0
  finished or cancelled, 1 failed): a launch file's ``on_exit: shutdown`` then ends the launch.

The run executes in a worker thread; the node spins on a multi-threaded executor, so goals,
cancel requests and parameter services are answered while a generation is being evaluated.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.node import Node

from vsr_evolution_pkg.evolution.settings import as_parameters
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.ros_runtime import latched_qos, spin_node

NAMESPACE = "/vsr"
#: Progress messages kept for subscribers that join late (one per generation).
PROGRESS_HISTORY = 1000
#: Goal fields that are not run settings but choose where and how the run happens.
RUN_PLACE = ("out", "config", "backend")


def evolution_config(settings: dict[str, Any], config: str,
                     where: str = "the node's parameters") -> tuple[Any, Path]:  # fmt: skip
    """The run of ``settings`` (named ``where`` in errors) over the ``config`` file's; without
    one, over the run's own ``config.yaml`` where ``out`` holds a checkpoint to resume (as
    ``vsr evolve --config OUT/config.yaml --out OUT --resume``: a goal ``{out: OUT}`` alone
    continues the run as it was configured, and fields it gives override the file)."""
    from vsr_evolution_pkg.evolution.runs import EvolutionConfig
    from vsr_evolution_pkg.evolution.settings import merge_settings, read_settings

    run = Path(settings["out"]) if settings.get("out") else None
    resumable = run is not None and all(
        (run / f).is_file() for f in ("checkpoint.npz", "config.yaml")
    )
    if not config and resumable:
        config = str(run / "config.yaml")
    if config:
        settings = merge_settings(read_settings(config, f"config file {config!r}"), settings)
    if settings.get("out") is None:
        raise VsrInputError("no run directory: set the out parameter (or out: in the config file)")
    return EvolutionConfig.from_settings(settings, where), Path(settings["out"])


def goal_settings(goal: Any) -> dict[str, Any]:
    """The fields of an ``Evolve`` goal that are set (text not empty, numbers not negative)."""
    from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS

    chosen: dict[str, Any] = {}
    for name in (*RUN_SETTINGS, *RUN_PLACE):
        value = getattr(goal, name)
        if (isinstance(value, str) and value) or (not isinstance(value, str) and value >= 0):
            chosen[name] = value
    return chosen


def progress_message(row: dict[str, Any]) -> Any:
    """An ``EvolutionProgress`` of one ``history.csv`` row (a missing number is NaN)."""
    from vsr_interfaces.msg import EvolutionProgress

    def number(key: str) -> float:
        value = row.get(key)
        return math.nan if value is None or value == "" else float(value)

    return EvolutionProgress(
        generation=int(row["generation"]), total_generations=int(row["total_generations"]),
        evaluations=int(row["evaluations"]), best=number("best"), median=number("median"),
        mean=number("mean"), worst=number("worst"), best_vx_pre=number("best_vx_pre"),
        best_vx_post=number("best_vx_post"), best_terrain=str(row.get("best_terrain") or ""),
        wall_s=number("wall_s"),
    )  # fmt: skip


@dataclass
class Run:
    """One run in its worker thread: what the goal (or autostart) waits on."""

    out: Path
    backend: str
    resumed: bool
    stop: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    summary: dict[str, Any] | None = None
    error: str | None = None

    @property
    def state(self) -> str:
        if not self.done.is_set():
            return "stopping" if self.stop.is_set() else "running"
        return self.outcome

    @property
    def outcome(self) -> str:
        """How the run ended, once :func:`run_evolution` has returned or raised (the worker
        reports it before ``done`` is set)."""
        if self.error is not None:
            return "failed"
        return "stopped" if self.summary and self.summary["stopped"] else "finished"


class EvolutionNode(Node):
    """The ``evolve`` action over a worker thread running :func:`run_evolution`."""

    def __init__(self) -> None:
        super().__init__("evolution_node", namespace=NAMESPACE)
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.action import ActionServer, CancelResponse
        from rclpy.callback_groups import ReentrantCallbackGroup

        from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS
        from vsr_interfaces.action import Evolve
        from vsr_interfaces.msg import EvolutionProgress

        for name, default, text in (
            ("config", "", "YAML file of run settings (e.g. a run's config.yaml); optional"),
            ("backend", "in-process", "where episodes run: in-process or ros"),
            ("autostart", False, "run the parameters' run as soon as the node is up"),
            ("exit_when_done", False, "end the process when a run ends (0 finished or "
             "cancelled, 1 failed): for launch files"),
        ):  # fmt: skip
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        for name, setting in RUN_SETTINGS.items():  # unset unless given: file or default wins
            default = "" if setting.default is None else f"; default: {setting.default}"
            self.declare_parameter(
                name,
                None,
                ParameterDescriptor(
                    description=f"{setting.help} ({setting.allowed()}{default})",
                    dynamic_typing=True,
                ),
            )
        self.pub_progress = self.create_publisher(
            EvolutionProgress, "evolution/progress", latched_qos(PROGRESS_HISTORY)
        )
        self._evolve = Evolve
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._run: Run | None = None
        self._refused = False  # autostart with bad settings
        self.action_server = ActionServer(
            self, Evolve, "evolve", execute_callback=self._execute,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),
        )  # fmt: skip
        if self.get_parameter("exit_when_done").value:
            self.create_timer(0.2, self._exit_if_done)
        if self.get_parameter("autostart").value:
            try:
                run = self._begin({}, lambda _row: None)
                self.get_logger().info(
                    f"{'resumed' if run.resumed else 'started'} the run in {run.out}"
                )
            except VsrInputError as exc:
                self._refused = True
                self.get_logger().error(as_parameters(str(exc)))

    # ------------------------------------------------------------------------------ the run
    def _begin(self, chosen: dict[str, Any], feedback: Callable[[Any], None]) -> Run:
        """Start the run of the parameters under ``chosen`` (a goal's fields) in a thread."""
        # imported here, not at start-up: the evaluators load the simulator's kernels
        from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS
        from vsr_evolution_pkg.graph.evaluation import backend_evaluator

        with self._lock:
            if self._run is not None and not self._run.done.is_set():
                raise VsrInputError(
                    f"a run is executing in {self._run.out} ({self._run.state}): cancel its "
                    "goal, or wait for its result, before sending another"
                )
            settings = {n: self.get_parameter(n).value for n in RUN_SETTINGS}
            settings |= {k: v for k, v in chosen.items() if k in RUN_SETTINGS}
            backend = str(chosen.get("backend") or self.get_parameter("backend").value)
            config_file = str(chosen.get("config") or self.get_parameter("config").value)
            where = "the goal or the node's parameters" if chosen else "the node's parameters"
            config, out = evolution_config(settings, config_file, where)
            evaluator = backend_evaluator(backend, config.episode)
            run = Run(out=out, backend=backend, resumed=(out / "checkpoint.npz").exists())
            self._run = run
        threading.Thread(target=self._work, name="evolution", daemon=True,
                         args=(run, config, evaluator, feedback)).start()  # fmt: skip
        return run

    def _work(self, run: Run, config: Any, evaluator: Any,
              feedback: Callable[[Any], None]) -> None:  # fmt: skip
        from vsr_evolution_pkg.evolution.runs import run_evolution

        def on_generation(row: dict[str, Any]) -> None:
            message = progress_message(row)
            self._publish(message)
            feedback(message)

        try:
            # resume even without a checkpoint: a run directory vsr made but that holds none (a
            # run stopped before generation 0 ended) starts again, as the module doc promises,
            # instead of being refused with the CLI's "add --resume"
            run.summary = run_evolution(config, run.out, resume=True, progress=False,
                                        evaluator=evaluator, on_generation=on_generation,
                                        should_stop=run.stop.is_set)  # fmt: skip
        except VsrInputError as exc:  # refused (e.g. an out holding others' files): as _begin's
            run.error = as_parameters(str(exc))
        except Exception as exc:  # reported in the result and the log; the node keeps running
            run.error = f"{type(exc).__name__}: {exc}"
        finally:
            # done only once the run directory and the log are final: exit_when_done ends the
            # process as soon as it is set, and a goal's result promises the finished files
            try:
                self._finish(run)
            finally:
                run.done.set()

    def _finish(self, run: Run) -> None:
        """The end of a run, as ``vsr evolve`` ends one: ``fitness.png`` beside
        ``history.csv`` (when the run has one) and a log line saying how the run ended."""
        if run.error is not None:
            self.get_logger().error(f"evolution failed in {run.out}: {run.error}")
            return
        if run.summary is None:  # run_evolution neither returned nor raised an Exception
            return
        from vsr_evolution_pkg.evolution.plots import plot_run

        try:  # as vsr evolve's run directory: the learning curve beside history.csv
            plot_run(run.out)
        except Exception as exc:  # a figure is not worth failing a finished run for
            self.get_logger().warning(f"fitness.png not written: {exc}")
        summary = run.summary
        if summary["best"] is None:
            self.get_logger().info(f"evolution {run.outcome} in {run.out} before generation 0 "
                                   "ended: no best genome yet")  # fmt: skip
            return
        self.get_logger().info(
            f"evolution {run.outcome} in {run.out} after generation {summary['generations']}: "
            f"best v_x = {summary['best']:.4f} m/s; genome {summary['best_genome']}"
        )

    def _publish(self, message: Any) -> None:
        from contextlib import suppress

        with suppress(Exception):  # after shutdown publishing raises; progress is best effort
            self.pub_progress.publish(message)

    # ---------------------------------------------------------------------------- the action
    def _execute(self, goal_handle: Any) -> Any:
        """Run the goal's run; waits in an executor thread (the executor has others)."""
        result = self._evolve.Result(best_fitness=math.nan, last_generation=-1)
        try:
            run = self._begin(goal_settings(goal_handle.request),
                              lambda m: goal_handle.publish_feedback(
                                  self._evolve.Feedback(progress=m)))  # fmt: skip
        except VsrInputError as exc:
            goal_handle.abort()
            result.message = as_parameters(str(exc))
            return result
        while not run.done.wait(0.1):
            if goal_handle.is_cancel_requested:
                run.stop.set()
            if self._closing.is_set():  # the node goes away: the run stops, resumable
                run.stop.set()
                goal_handle.abort()
                result.message = "the evolution node was shut down; a new goal resumes the run"
                return result
        summary = run.summary or {}
        if summary.get("best") is not None:
            result.best_fitness = float(summary["best"])
            result.best_genome = str(summary["best_genome"])
        result.last_generation = int(summary.get("generations", -1))
        result.evaluations = int(summary.get("evaluations", 0))
        result.stopped = bool(summary.get("stopped", False))
        if run.error is not None:
            goal_handle.abort()
            result.message = run.error
        elif result.stopped:
            goal_handle.canceled()
            result.message = f"stopped after generation {result.last_generation}; resumable"
        else:
            goal_handle.succeed()
            result.success = True
            result.message = f"finished {'(resumed) ' if run.resumed else ''}in {run.out}"
        return result

    def _exit_if_done(self) -> None:
        """With ``exit_when_done``: end the process once a run has ended."""
        from vsr_sim_pkg.ros_runtime import end_process

        run = self._run
        if self._refused:
            end_process(self, 1)
        elif run is not None and run.done.is_set():
            end_process(self, 1 if run.state == "failed" else 0)

    def close(self) -> None:
        """Ask the run to stop (its checkpoint stays resumable) before the node goes away."""
        self._closing.set()
        run = self._run
        if run is not None:
            run.stop.set()
            run.done.wait(timeout=2.0)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_evolution_pkg evolution_node``."""
    spin_node(EvolutionNode, args, multi_threaded=True)


if __name__ == "__main__":
    main()
