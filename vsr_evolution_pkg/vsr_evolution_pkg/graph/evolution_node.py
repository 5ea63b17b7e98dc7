"""``evolution_node``: one evolutionary run as a ROS 2 node (a thin adapter over
:mod:`vsr_evolution_pkg.evolution.runs`).

The run is exactly ``vsr evolve``'s: the same settings
(:data:`~vsr_evolution_pkg.evolution.settings.RUN_SETTINGS`, one parameter each, e.g. ``pop``,
``gens``, ``prune``, ``terrain``; ``config``: a YAML file of settings, e.g. a run's config.yaml,
under the parameters that are set; ``out``: the run directory), the same run directory and
checkpoints, the same result. A setting parameter left unset takes the file's value or the
default. ``backend`` is ``in-process`` (the population as one batch, the fast default) or
``ros`` (each robot an episode through the graph: sim and controller nodes started as processes
in this node's domain).

Interface (namespace ``/vsr``):

* services ``/vsr/evolution/start``, ``/vsr/evolution/stop``, ``/vsr/evolution/status``
  (``std_srvs/Trigger``; status answers a JSON object in ``message``). ``start`` begins the run,
  or continues it from its checkpoint after a ``stop`` or a restart of the node (``--resume``
  semantics: the final result is the one of an uninterrupted run); a ``start`` of the running
  run succeeds and changes nothing (a client may resend it after a lost answer). ``stop`` ends
  the run after the generation in progress; its checkpoint is kept.
* ``/vsr/evolution/progress`` (``std_msgs/String``, JSON, transient local: a late subscriber
  gets the messages so far): one message per generation with the history.csv row (generation,
  evaluations, best, median, …), and a last one with the summary.
* ``autostart`` (default false) starts the run as soon as the node is up; ``exit_when_done``
  (default false) ends the process when the run has ended (exit code 0 finished or stopped, 1
  failed): a launch file's ``on_exit: shutdown`` then ends the launch.

The evolution runs in a worker thread, so the services answer while a generation is being
evaluated (the physics kernels hold the GIL for about a millisecond at a time).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.ros_runtime import spin_node

NAMESPACE = "/vsr"
#: Progress messages kept for subscribers that join late (one per generation, plus the end).
PROGRESS_HISTORY = 1000


def evolution_config(settings: dict[str, Any], config: str) -> tuple[Any, Path]:
    """The run of the node's setting parameters over the ``config`` file's settings."""
    from vsr_evolution_pkg.evolution.runs import EvolutionConfig
    from vsr_evolution_pkg.evolution.settings import merge_settings, read_settings

    if config:
        settings = merge_settings(read_settings(config, f"config file {config!r}"), settings)
    if settings.get("out") is None:
        raise VsrInputError("no run directory: set the out parameter (or out: in the config file)")
    return EvolutionConfig.from_settings(settings, "the node's parameters"), Path(settings["out"])


class EvolutionNode(Node):
    """Start/stop/status services over a worker thread running :func:`run_evolution`."""

    def __init__(self) -> None:
        super().__init__("evolution_node", namespace=NAMESPACE)
        from rcl_interfaces.msg import ParameterDescriptor

        from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS

        for name, default, text in (
            ("config", "", "YAML file of run settings (e.g. a run's config.yaml); optional"),
            ("backend", "in-process", "where episodes run: in-process or ros"),
            ("autostart", False, "start the run as soon as the node is up"),
            (
                "exit_when_done",
                False,
                "end the process when the run ends (0 finished or "
                "stopped, 1 failed): for launch files",
            ),
        ):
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
        # transient local: a subscriber that joins late (vsr ros topic echo after the start
        # call) still gets the run's progress so far, up to PROGRESS_HISTORY messages
        latched = QoSProfile(depth=PROGRESS_HISTORY, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
        self.pub_progress = self.create_publisher(String, "/vsr/evolution/progress", latched)
        self.create_service(Trigger, "/vsr/evolution/start", self._on_start)
        self.create_service(Trigger, "/vsr/evolution/stop", self._on_stop)
        self.create_service(Trigger, "/vsr/evolution/status", self._on_status)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._status: dict[str, Any] = {"state": "idle"}
        if self.get_parameter("exit_when_done").value:
            self.create_timer(0.2, self._exit_if_done)
        if self.get_parameter("autostart").value:
            ok, message = self._start()
            (self.get_logger().info if ok else self.get_logger().error)(message)

    # -------------------------------------------------------------------------------- services
    def _start(self) -> tuple[bool, str]:
        ended = ("stopped", "finished", "failed")
        if self._thread is not None and self._status.get("state") in ended:
            self._thread.join(timeout=10.0)  # its last lines (progress, log) may still run
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                # idempotent: a resent start (its first answer lost) of the running run is fine
                state = self._status["state"]
                if state == "running":
                    return True, f"already running (generation {self._status['generation']})"
                return False, f"{state}: start it again once it has stopped"
            # imported here, not at start-up: the evaluators load the simulator's kernels
            from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS
            from vsr_evolution_pkg.graph.evaluation import backend_evaluator

            settings = {n: self.get_parameter(n).value for n in RUN_SETTINGS}
            backend = str(self.get_parameter("backend").value)
            try:
                config, out = evolution_config(settings, str(self.get_parameter("config").value))
                evaluator = backend_evaluator(backend, config.episode)
            except VsrInputError as exc:
                self._status = {"state": "failed", "error": str(exc)}
                return False, str(exc)
            resume = (out / "checkpoint.npz").exists()
            self._stop.clear()
            self._status = {"state": "running", "out": str(out), "backend": backend,
                            "resumed": resume, "generation": None,
                            "total_generations": config.generations}  # fmt: skip
            self._thread = threading.Thread(
                target=self._work,
                name="evolution",
                daemon=True,
                args=(config, out, resume, evaluator),
            )
            self._thread.start()
        return True, f"{'resumed' if resume else 'started'} the run in {out}"

    def _work(self, config: Any, out: Path, resume: bool, evaluator: Any) -> None:
        from vsr_evolution_pkg.evolution.runs import run_evolution

        try:
            summary = run_evolution(config, out, resume=resume, progress=False, evaluator=evaluator,
                                    on_generation=self._progress,
                                    should_stop=self._stop.is_set)  # fmt: skip
        except Exception as exc:  # reported on status and the log, the node keeps running
            with self._lock:
                self._status |= {"state": "failed", "error": f"{type(exc).__name__}: {exc}"}
            self.get_logger().error(f"evolution failed: {exc}")
            return
        with self._lock:
            self._status |= {"state": "stopped" if summary["stopped"] else "finished",
                             "summary": summary}  # fmt: skip
        self._publish({"event": self._status["state"], "summary": summary})
        self.get_logger().info(f"evolution {self._status['state']}: best {summary['best']}")

    def _exit_if_done(self) -> None:
        """With ``exit_when_done``: end the process once the run thread has ended."""
        from vsr_sim_pkg.ros_runtime import end_process

        with self._lock:
            state = self._status.get("state")
            ended = self._thread is not None and not self._thread.is_alive()
        if state == "failed" and self._thread is None:  # refused at start (bad settings)
            end_process(self, 1)
        elif ended and state in ("finished", "stopped", "failed"):
            end_process(self, 1 if state == "failed" else 0)

    def _progress(self, row: dict[str, Any]) -> None:
        with self._lock:
            self._status |= {"generation": row["generation"], "evaluations": row["evaluations"],
                             "best": row["best"]}  # fmt: skip
        self._publish({"event": "generation", **row})

    def _publish(self, payload: dict[str, Any]) -> None:
        from contextlib import suppress

        with suppress(Exception):  # after shutdown publishing raises; progress is best effort
            self.pub_progress.publish(String(data=json.dumps(payload, default=str)))

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self._start()
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            running = self._thread is not None and self._thread.is_alive()
            if running:
                self._stop.set()
                self._status["state"] = "stopping"
        response.success = running
        response.message = ("stopping after the generation in progress" if running
                            else f"not running ({self._status['state']})")  # fmt: skip
        return response

    def _on_status(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            response.message = json.dumps(self._status, default=str)
        response.success = True
        return response

    def destroy_node(self) -> None:
        """Ask the run to stop (its checkpoint stays resumable) before going away."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_evolution_pkg evolution_node``."""
    spin_node(EvolutionNode, args)


if __name__ == "__main__":
    main()
