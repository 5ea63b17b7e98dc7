"""The paper's neural controllers (§3.2): centralized, homo-distributed and hetero-distributed.

Every controller follows the protocol of :mod:`vsr_sim_pkg.episode`: called with the time and the
readings ``[B, n_readings]`` of B robots it returns their actuation ``[B, n_voxels]``, so the same
object drives a whole ES population in lockstep or one robot alone (bit-identical: every network
row is computed by the same per-row kernel, see :mod:`vsr_controller_pkg.mlp`).

* **Centralized** (§3.2.1): one MLP per robot, input = all readings in the centralized order
  (docs/simulator.md §5), one output per voxel (voxel order).
* **Distributed** (§3.2.2): one MLP per voxel. Its input is ``[own readings, i_N, i_E, i_S, i_W]``
  and its output ``[a, o_N, o_E, o_S, o_W]``, each block n_c values. A voxel reads, from its
  neighbour in direction D, that neighbour's output block for the opposite direction (the
  neighbour above sends down through its ``o_S``); a missing neighbour gives zeros; all signals
  are 0 before the first step. *Homo*: one θ cloned into every voxel (every voxel must then read
  the same number of values, e.g. the ``uniform`` sensors). *Hetero*: one θ per voxel, the
  voxels' vectors concatenated in voxel order; each voxel's network is sized by its own readings.
* Topologies: ``n_layers`` hidden layers as wide as the network's input (§5.2).

Timing of the communication signals. The paper: outputs at step k−1 are read at step k, so a
signal crosses one voxel per control step (``signal_update="delayed"``, the default).
2D-VSR-Sim's ``DistributedSensing`` instead updates the voxels one by one in place, so a voxel
already sees the current-step outputs of the neighbours updated before it
(``signal_update="in-place"``). Here the update order is voxel order, so the S and W neighbours
(lower index) are current and the N and E ones are one step old. It is computed exactly but in
batch: a voxel's "level" is 1 + the highest level of its lower-index neighbours, and one forward
pass per level fixes every voxel of that level, so a biped-4x3 costs 6 passes per step, not 10.

Pruning (§4). Every voxel network is pruned separately, as the paper says: all voxels' networks
sit in the batch axis of one :class:`~vsr_controller_pkg.pruning.PrunableMLP` (rows robot-major,
``b·V + v``), so each row keeps its own signal statistics, mask and random order, and a homo clone
can end up pruned differently from its siblings under a data-driven criterion. A hetero controller
whose voxels read different numbers of values has networks of different sizes; those go into one
PrunableMLP per distinct voxel topology (for ``uniform`` sensors that is still a single one).
The controller, not the network, owns the schedule: at the first call with ``t ≥ t_p`` (to within
1e-9 s, so that 1200 accumulated steps of 1/60 s count as 20 s) it prunes *before* computing that
step's output, so the statistics cover the steps with t < t_p (as in 2D-VSR-Sim). The random
criterion's seed: one per robot (``seed``, an int for all robots or one per robot); a distributed
controller derives one seed per voxel from it (:func:`voxel_seed`), so the voxels' random orders
are independent and a robot's pruning never depends on the batch it runs in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsr_sim_pkg.arrays import aligned_zeros
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.limits import MAX_LAYERS, MAX_NC
from vsr_sim_pkg.morphology import Morphology, parse_morphology
from vsr_sim_pkg.sensors import SensorLayout, parse_sensor_config
from vsr_sim_pkg.world import CONTROL_DT_S

from . import kernels
from .mlp import n_params, topology
from .pruning import (
    PrunableMLP,
    PruneSpec,
    PruningStateError,
    parse_prune_spec,
    partition_bounds,
    per_robot_seeds,
)

__all__ = [
    "ARCHITECTURES",
    "DIRECTIONS",
    "SIGNAL_UPDATES",
    "CentralizedController",
    "DistributedController",
    "HeteroDistributedController",
    "HomoDistributedController",
    "NeuralController",
    "VoxelNetworkController",
    "build_controller",
    "controller_params",
    "controller_topologies",
    "voxel_seed",
    "voxel_topology",
]

ARCHITECTURES: tuple[str, ...] = ("centralized", "homo-distributed", "hetero-distributed")
#: Order of the communication blocks in a voxel network's input and output (paper §3.2.2).
DIRECTIONS: tuple[str, ...] = ("N", "E", "S", "W")
_OPPOSITE = {"N": "S", "E": "W", "S": "N", "W": "E"}
SIGNAL_UPDATES: tuple[str, ...] = ("delayed", "in-place")
#: Slack on ``t ≥ t_p``: the episode accumulates 1/60 s in floating point.
_T_SLACK_S = kernels.T_SLACK_S
#: Stand-in statistics arrays for a compiled loop that gathers none.
_NO_STATS = np.zeros((1, 1))
#: Stand-in re-pruning arrays for a compiled loop that does not re-prune by itself (one per
#: network, the types of :meth:`PrunableMLP.kernel_repruning`'s).
_NO_REPRUNE = ((np.zeros((0, 0)), np.zeros(0, dtype=np.int64), np.zeros((0, 0)),
                np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(1, dtype=np.int64),
                np.zeros(0, dtype=np.int64), partition_bounds((1, 1), "network"),
                np.zeros((0, 0), dtype=np.int64), np.zeros((0, 0), dtype=bool),
                np.zeros((0, 0), dtype=bool), np.zeros((0, 0))),)  # fmt: skip


# --------------------------------------------------------------------------------- sizes
def _check_architecture(architecture: str) -> str:
    if architecture not in ARCHITECTURES:
        raise VsrInputError(
            f"unknown controller architecture {architecture!r}: allowed {', '.join(ARCHITECTURES)}"
        )
    return architecture


def _check_count(name: str, value: object) -> int:
    """A hidden-layer or channel count: an integer in [0, its limit] (vsr_sim_pkg.limits)."""
    maximum = MAX_LAYERS if name == "n_layers" else MAX_NC
    if (isinstance(value, bool) or not isinstance(value, int | np.integer)
            or not 0 <= value <= maximum):  # fmt: skip
        raise VsrInputError(f"{name} must be an integer in [0, {maximum}]: got {value!r}")
    return int(value)


def _resolve(
    morphology: Morphology | str, sensors: SensorLayout | str
) -> tuple[Morphology, SensorLayout]:
    """Accept names as well as objects, so callers outside the simulator need not parse."""
    morph = parse_morphology(morphology) if isinstance(morphology, str) else morphology
    layout = parse_sensor_config(sensors, morph) if isinstance(sensors, str) else sensors
    if layout.voxels != morph.voxels:
        raise VsrInputError(
            f"sensor layout {layout.name!r} was made for another morphology than {morph.name!r}"
        )
    return morph, layout


def voxel_topology(n_readings: int, n_c: int, n_layers: int) -> tuple[int, ...]:
    """Layer sizes of one voxel network: ``r + 4·n_c`` inputs, ``1 + 4·n_c`` outputs."""
    n_c = _check_count("n_c", n_c)
    return topology(n_readings + 4 * n_c, 1 + 4 * n_c, n_layers)


def _check_homo(layout: SensorLayout) -> int:
    counts = sorted(set(layout.readings_per_voxel))
    if len(counts) != 1:
        raise VsrInputError(
            f"homo-distributed needs the same number of readings in every voxel (one network "
            f"cloned into all): sensors {layout.name!r} give {counts[0]} to {counts[-1]} per "
            "voxel; allowed are uniform configurations such as 'uniform'"
        )
    return counts[0]


def controller_topologies(
    architecture: str,
    morphology: Morphology | str,
    sensors: SensorLayout | str,
    n_layers: int,
    n_c: int = 2,
) -> tuple[tuple[int, ...], ...]:
    """Layer sizes of the controller's networks, in θ order.

    Centralized: the one network. Homo-distributed: the one network shared by all voxels.
    Hetero-distributed: one per voxel, in voxel order.
    """
    _check_architecture(architecture)
    morph, layout = _resolve(morphology, sensors)
    n_layers = _check_count("n_layers", n_layers)
    n_c = _check_count("n_c", n_c)
    if architecture == "centralized":
        return (topology(layout.n_readings, morph.n_voxels, n_layers),)
    if architecture == "homo-distributed":
        return (voxel_topology(_check_homo(layout), n_c, n_layers),)
    return tuple(voxel_topology(r, n_c, n_layers) for r in layout.readings_per_voxel)


def controller_params(
    architecture: str,
    morphology: Morphology | str,
    sensors: SensorLayout | str,
    n_layers: int,
    n_c: int = 2,
) -> int:
    """Length of θ for the controller (``vsr info params``)."""
    return sum(
        n_params(s) for s in controller_topologies(architecture, morphology, sensors, n_layers, n_c)
    )


def voxel_seed(robot_seed: int, voxel: int) -> int:
    """The random criterion's seed of one voxel network, derived from its robot's seed."""
    return int(np.random.SeedSequence([int(robot_seed), int(voxel), 0x5EED]).generate_state(1)[0])


def _describe(
    architecture: str, morph: Morphology, layout: SensorLayout, n_layers: int, n_c: int
) -> str:
    comm = "" if architecture == "centralized" else f", n_c = {n_c}"
    return (
        f"a {architecture} controller of {morph.name} with {layout.name} sensors, "
        f"{n_layers} hidden layer(s){comm}"
    )


# ----------------------------------------------------------------------------- controllers
@dataclass(frozen=True)
class _Group:
    """Voxel networks of one topology, stacked robot-major in one PrunableMLP (rows b·V_g + j)."""

    voxels: np.ndarray  # [V_g] voxel indices, in voxel order
    readings: np.ndarray  # [V_g, r_g] columns of each voxel's own readings
    net: PrunableMLP


class NeuralController:
    """Common part: θ checks, the pruning schedule, the efficiency figures, ``reset``.

    Subclasses set ``self._nets`` (the PrunableMLPs) and ``self._rows_per_robot`` (network rows
    per robot in each) and implement :meth:`_compute`.
    """

    architecture: str = ""

    def __init__(
        self,
        morphology: Morphology | str,
        sensors: SensorLayout | str,
        n_layers: int,
        n_c: int,
        theta: np.ndarray | Sequence[float],
        prune: PruneSpec | str | None,
        t_prune_s: float | None,
        seed: int | Sequence[int] | np.ndarray,
        on_prune: Callable[[float], None] | None,
    ) -> None:
        self.morphology, self.sensors = _resolve(morphology, sensors)
        self.n_layers = _check_count("n_layers", n_layers)
        self.n_c = _check_count("n_c", n_c)
        self.topologies = controller_topologies(
            self.architecture, self.morphology, self.sensors, self.n_layers, self.n_c
        )
        self.n_params = sum(n_params(s) for s in self.topologies)
        self.theta = self._theta_batch(theta)
        self.batch_size = int(self.theta.shape[0])
        self.n_voxels = self.morphology.n_voxels
        self.prune_spec = parse_prune_spec(prune) if isinstance(prune, str) else prune
        if self.prune_spec is not None and not isinstance(self.prune_spec, PruneSpec):
            raise VsrInputError(f"prune must be a PruneSpec, a string or None: got {prune!r}")
        if t_prune_s is not None and not (np.isfinite(t_prune_s) and t_prune_s >= 0):
            raise VsrInputError(f"t_prune_s must be a finite number >= 0: got {t_prune_s!r}")
        self.t_prune_s = None if t_prune_s is None else float(t_prune_s)
        self.robot_seeds = per_robot_seeds(seed, self.batch_size)
        self.on_prune = on_prune
        #: Time of the (first) pruning in this life, None before.
        self.pruned_at_s: float | None = None
        self._nets: list[PrunableMLP] = []
        self._rows_per_robot: list[int] = []

    def _theta_batch(self, theta: np.ndarray | Sequence[float]) -> np.ndarray:
        arr = np.array(theta, dtype=np.float64, copy=True)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != self.n_params:
            got = arr.shape[-1] if arr.ndim >= 1 else 0
            raise VsrInputError(
                f"theta for {_describe(self.architecture, self.morphology, self.sensors, self.n_layers, self.n_c)} "  # noqa: E501
                f"must have {self.n_params} parameters per robot: got {got} "
                f"(shape {list(np.shape(theta))})"
            )
        if not np.all(np.isfinite(arr)):
            raise VsrInputError("theta must be finite: got NaN or infinite entries")
        arr.setflags(write=False)
        return arr

    # ------------------------------------------------------------------------ protocol
    def __call__(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        """Actuation ``[B, n_voxels]`` for readings ``[B, n_readings]`` at life time ``t_s``."""
        r = np.asarray(readings, dtype=np.float64)
        if r.shape != (self.batch_size, self.sensors.n_readings):
            raise VsrInputError(
                f"readings must have shape [{self.batch_size}, {self.sensors.n_readings}]: "
                f"got {list(np.shape(readings))}"
            )
        if not np.all(np.isfinite(r)):  # statistics and pruning are never computed on NaN
            raise VsrInputError(f"readings at t={t_s!r} s must be finite: got NaN or infinity")
        if self._prune_due(t_s):
            self._scheduled_prune(t_s)
        return self._compute(float(t_s), r)

    def _scheduled_prune(self, t_s: float) -> None:
        try:
            self.prune(t_s)
        except PruningStateError as exc:  # the schedule itself is impossible: bad input
            raise VsrInputError(str(exc)) from None

    def _compute(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Start a new life: unpruned, no statistics, communication signals 0."""
        for net in self._nets:
            net.reset()
        self.pruned_at_s = None

    # ------------------------------------------------------------------------- pruning
    @property
    def _reprune(self) -> bool:
        return bool(self._nets) and self._nets[0].reprune_every_step

    @property
    def _schedule_pending(self) -> bool:
        """Whether the schedule will still prune (at the first step with t ≥ t_p)."""
        return (
            self.prune_spec is not None
            and self.t_prune_s is not None
            and (self.pruned_at_s is None or self._reprune)
        )

    def _prune_due(self, t_s: float) -> bool:
        return self._schedule_pending and t_s + _T_SLACK_S >= self.t_prune_s

    @property
    def pruned(self) -> bool:
        """Whether the controller has been pruned in this life."""
        return self.pruned_at_s is not None

    def prune(self, t_s: float | None = None) -> None:
        """Prune every network now (Algorithm 1; each voxel network separately).

        Called by the schedule at t_p, or directly (the ROS service) with ``t_prune_s=None``.
        Raises :class:`PruningStateError` when no pruning is configured, when already pruned
        (pruning happens once unless ``reprune_every_step``) or when a data-driven criterion has
        seen no step yet.
        """
        if self.prune_spec is None:
            raise PruningStateError("no pruning configured for this controller")
        if self.pruned_at_s is not None and not self._reprune:
            raise PruningStateError("the controller is already pruned (pruning happens once)")
        if self.prune_spec.data_driven and self._nets[0].n_observed == 0:
            when = f"t_p = {self.t_prune_s:g} s" if self.t_prune_s is not None else "now"
            raise PruningStateError(
                f"pruning criterion {self.prune_spec.criterion!r} ranks connections by their "
                f"signals, but pruning at {when} comes before any control step was observed: "
                "allowed is a pruning time after the first step (t_p > 1/60 s)"
            )
        for net in self._nets:
            net.prune()
        if self.pruned_at_s is None:  # the first pruning of this life
            if self._reprune and self.t_prune_s is None and t_s is not None:
                self.t_prune_s = float(t_s)  # pruned on request: re-pruning goes on from here
            self.pruned_at_s = float(t_s) if t_s is not None else float("nan")
            if self.on_prune is not None:
                self.on_prune(self.pruned_at_s)

    # ---------------------------------------------------------------------- efficiency
    def _per_robot(self, values: Sequence[np.ndarray]) -> np.ndarray:
        total = np.zeros(self.batch_size, dtype=np.int64)
        for v, rows in zip(values, self._rows_per_robot, strict=True):
            total += np.asarray(v).reshape(self.batch_size, rows).sum(axis=1)
        return total

    @property
    def total_connections(self) -> int:
        """Connections per robot of the dense controller, biases included (= p, or V·p homo)."""
        return sum(
            net.total_connections * rows
            for net, rows in zip(self._nets, self._rows_per_robot, strict=True)
        )

    @property
    def active_connections(self) -> np.ndarray:
        """``[B]`` connections per robot still active (all voxel networks together)."""
        return self._per_robot([net.active_connections for net in self._nets])

    @property
    def dense_multiply_adds(self) -> int:
        """Multiply-adds per control step per robot of the dense controller."""
        return sum(
            net.dense_multiply_adds * rows
            for net, rows in zip(self._nets, self._rows_per_robot, strict=True)
        )

    @property
    def multiply_adds(self) -> np.ndarray:
        """``[B]`` multiply-adds per control step per robot of a sparse evaluation (pruned)."""
        return self._per_robot([net.multiply_adds for net in self._nets])

    @property
    def networks(self) -> tuple[PrunableMLP, ...]:
        """The batched networks (one, or one per distinct voxel topology)."""
        return tuple(self._nets)

    def efficiency(self, robot: int = 0) -> dict[str, int]:
        """The paper's motivation in numbers for one robot: connections and operations per step."""
        return {
            "active_connections": int(self.active_connections[robot]),
            "total_connections": int(self.total_connections),
            "multiply_adds": int(self.multiply_adds[robot]),
            "dense_multiply_adds": int(self.dense_multiply_adds),
        }

    def _net_kwargs(self, switches: dict[str, Any]) -> dict[str, Any]:
        return {"t_prune_s": None, **switches}

    # ----------------------------------------------------------------- compiled episode
    def _kernel_plan(self) -> tuple[np.ndarray, np.ndarray, tuple] | None:
        """``(signals, comm_index, groups)`` as :func:`.kernels.control` takes them (one group
        per network of :attr:`networks`), or None where the compiled loop does not apply."""
        raise NotImplementedError

    def run_compiled(self, world: Any, n_steps: int, centres: np.ndarray) -> bool:
        """Run the episode of :func:`vsr_sim_pkg.episode.run_episode` in compiled code.

        ``world`` is a freshly reset :class:`~vsr_sim_pkg.world.BatchWorld` of this controller's
        robots; the loop (:func:`.kernels.episode_run`) steps it to ``n_steps`` with this
        controller inside and writes the centres after every step into ``centres[k]``. Pruning
        happens here in Python, at the same step as in the step-by-step path, between two calls.
        Returns False, having done nothing, where the compiled loop does not apply (sensor
        noise drawn in Python, the in-place signal update). Under re-pruning the loop re-prunes
        before every step after the first pruning by itself (:func:`.kernels.reprune_step`);
        where it cannot (mixed criteria or scopes, compensation), it returns at each such step
        and the networks re-prune here.
        """
        plan = self._kernel_plan()
        if plan is None or not world.noiseless or world.n_robots != self.batch_size:
            return False
        signals, comm_index, groups = plan
        state, seg, touched, model, sensing, obs_index, obs = world.kernel_arguments()
        scratch = [
            (
                aligned_zeros((net.batch_size, net.sizes[0])),
                aligned_zeros((net.batch_size, net.sizes[-1])),
            )
            for net in self._nets
        ]
        tanh_inputs = self._nets[0].mlp.tanh_inputs
        actuation = aligned_zeros((self.batch_size, self.n_voxels))
        applied = world.actuation.copy()
        step, t, compute_first = int(world.steps), float(world.t), False
        while True:
            stats = [net.source_statistics for net in self._nets]
            collect = all(st is not None for st in stats)
            nets = tuple(
                (*net.mlp.kernel_arguments, x, out,
                 *((st.mean, st.abs_mean, st.m2) if collect else (_NO_STATS,) * 3))
                for net, (x, out), st in zip(self._nets, scratch, stats, strict=True)
            )  # fmt: skip
            # After the first pruning under re-pruning, the loop re-prunes by itself where it
            # can (data-driven criteria, one scope), else it returns at every step for Python.
            in_loop = [net.kernel_repruning() for net in self._nets] if self.pruned else []
            reprune_now = bool(in_loop) and all(r is not None for r in in_loop)
            reprune = tuple(in_loop) if reprune_now else _NO_REPRUNE * len(self._nets)
            outcome, step, t, observed = kernels.episode_run(
                state, seg, touched, model, sensing, obs_index, obs,
                step, n_steps, t, CONTROL_DT_S, self.t_prune_s if self._schedule_pending else -1.0,
                compute_first, actuation, applied, centres,
                signals, comm_index, groups, nets, tanh_inputs, collect,
                stats[0].n if collect else 0, reprune_now, reprune,
            )  # fmt: skip
            if collect:
                for st in stats:
                    st.n = int(observed)
            if reprune_now:
                for net, arrays in zip(self._nets, reprune, strict=True):
                    net.kernel_repruned(arrays)
            # Under re-pruning the statistics take the signals of the forward pass run since
            # the last return; a loop that re-prunes by itself took all but the last one's.
            if compute_first and self._reprune and (not reprune_now or outcome == kernels.RUN_DONE):
                for net in self._nets:
                    net.observe_last_step()
            world.kernel_stepped(step, applied, max(outcome, -1))  # raises on a bad actuation
            if outcome == kernels.RUN_DONE:
                return True
            self._scheduled_prune(t)
            compute_first = True


class CentralizedController(NeuralController):
    """One MLP per robot from all readings to all actuations (paper §3.2.1, Figure 2)."""

    architecture = "centralized"

    def __init__(
        self,
        morphology: Morphology | str,
        sensors: SensorLayout | str,
        n_layers: int,
        theta: np.ndarray | Sequence[float],
        prune: PruneSpec | str | None = None,
        *,
        t_prune_s: float | None = 20.0,
        seed: int | Sequence[int] | np.ndarray = 0,
        on_prune: Callable[[float], None] | None = None,
        **switches: Any,
    ) -> None:
        super().__init__(morphology, sensors, n_layers, 0, theta, prune, t_prune_s, seed, on_prune)
        self.net = PrunableMLP(
            self.topologies[0],
            self.theta,
            self.prune_spec,
            seeds=self.robot_seeds,
            **self._net_kwargs(switches),
        )
        self._nets, self._rows_per_robot = [self.net], [1]

    def _compute(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        return self.net.step(readings, t_s)

    def _kernel_plan(self) -> tuple[np.ndarray, np.ndarray, tuple] | None:
        n = self.sensors.n_readings
        group = (
            np.arange(n, dtype=np.int64)[None, :],
            np.arange(self.n_voxels, dtype=np.int64)[None, :],
            np.zeros(1, dtype=np.int64),
        )
        return np.zeros((self.batch_size, 0)), np.zeros((1, 0), dtype=np.int64), (group,)

    @property
    def masks(self) -> np.ndarray:
        """``[B, p]`` True where a connection is active (θ order)."""
        return self.net.mask


class DistributedController(NeuralController):
    """One MLP per voxel with n_c communication channels per side (paper §3.2.2, Figure 3)."""

    def __init__(
        self,
        morphology: Morphology | str,
        sensors: SensorLayout | str,
        n_layers: int,
        n_c: int,
        theta: np.ndarray | Sequence[float],
        prune: PruneSpec | str | None = None,
        *,
        t_prune_s: float | None = 20.0,
        seed: int | Sequence[int] | np.ndarray = 0,
        on_prune: Callable[[float], None] | None = None,
        signal_update: str = "delayed",
        **switches: Any,
    ) -> None:
        super().__init__(
            morphology, sensors, n_layers, n_c, theta, prune, t_prune_s, seed, on_prune
        )
        if signal_update not in SIGNAL_UPDATES:
            raise VsrInputError(
                f"unknown signal update {signal_update!r}: allowed {', '.join(SIGNAL_UPDATES)}"
            )
        self.signal_update = signal_update
        b, v, nc = self.batch_size, self.n_voxels, self.n_c
        self._groups: list[_Group] = []
        for voxels, thetas in self._voxel_thetas():
            seeds = [voxel_seed(s, int(i)) for s in self.robot_seeds for i in voxels]
            readings = np.array(
                [
                    np.arange(r0, r0 + self.sensors.readings_per_voxel[i])
                    for i, r0 in ((int(i), self.sensors.offsets[int(i)]) for i in voxels)
                ],
                dtype=np.int64,
            ).reshape(len(voxels), -1)
            sizes = voxel_topology(readings.shape[1], nc, self.n_layers)
            net = PrunableMLP(
                sizes,
                thetas.reshape(b * len(voxels), -1),
                self.prune_spec,
                seeds=seeds,
                **self._net_kwargs(switches),
            )
            self._groups.append(_Group(np.asarray(voxels, dtype=np.int64), readings, net))
        self._nets = [g.net for g in self._groups]
        self._rows_per_robot = [len(g.voxels) for g in self._groups]
        # Communication: signals[B, V + 1, 4·n_c] holds every voxel's last [o_N, o_E, o_S, o_W];
        # row V stays zero and stands for a missing neighbour. comm_index gathers each voxel's
        # [i_N, i_E, i_S, i_W] from the flattened array in one take.
        self._signals = aligned_zeros((b, v + 1, 4 * nc))
        index = np.empty((v, 4 * nc), dtype=np.int64)
        for i in range(v):
            for d, direction in enumerate(DIRECTIONS):
                j = self.morphology.neighbour(i, direction)
                src = v if j < 0 else j
                block = DIRECTIONS.index(_OPPOSITE[direction])
                index[i, d * nc : (d + 1) * nc] = src * 4 * nc + block * nc + np.arange(nc)
        self._comm_index = index
        #: Per in-place level, per group: positions (within the group) of the level's voxels.
        self._level_rows = [
            [np.flatnonzero(np.isin(g.voxels, level)) for g in self._groups]
            for level in self._update_levels()
        ]

    def _voxel_thetas(self) -> list[tuple[list[int], np.ndarray]]:
        """Voxel groups of one topology and their θ rows ``[B, V_g, p_g]``."""
        raise NotImplementedError

    def _update_levels(self) -> list[np.ndarray]:
        """Voxels grouped by in-place dependency depth (one group for the delayed update)."""
        v = self.n_voxels
        if self.signal_update == "delayed" or self.n_c == 0:
            return [np.arange(v)]
        level = np.zeros(v, dtype=np.int64)
        for i in range(v):  # voxel order: lower-index neighbours already have their level
            below = [j for d in DIRECTIONS if 0 <= (j := self.morphology.neighbour(i, d)) < i]
            level[i] = 1 + max(level[j] for j in below) if below else 0
        return [np.flatnonzero(level == k) for k in range(int(level.max()) + 1)]

    def reset(self) -> None:
        """Start a new life: also zero the communication signals."""
        super().reset()
        self._signals[...] = 0.0

    @property
    def signals(self) -> np.ndarray:
        """``[B, V, 4·n_c]`` each voxel's last communication outputs ``[o_N, o_E, o_S, o_W]``."""
        return self._signals[:, : self.n_voxels].copy()

    def _inputs(self, readings: np.ndarray, signals: np.ndarray) -> list[np.ndarray]:
        """Each group's network inputs ``[B·V_g, r_g + 4·n_c]`` from readings and signals."""
        b = self.batch_size
        comm = signals.reshape(b, -1)[:, self._comm_index]  # [B, V, 4·n_c]
        out = []
        for g in self._groups:
            r = g.readings.shape[1]
            x = np.empty((b, len(g.voxels), r + 4 * self.n_c))
            x[:, :, :r] = readings[:, g.readings]
            x[:, :, r:] = comm[:, g.voxels]
            out.append(x.reshape(b * len(g.voxels), -1))
        return out

    def _scatter(
        self, outputs: Sequence[np.ndarray], actuation: np.ndarray, signals: np.ndarray
    ) -> None:
        """Write every group's outputs into actuation ``[B, V]`` and the signals."""
        b = self.batch_size
        for g, y in zip(self._groups, outputs, strict=True):
            y3 = y.reshape(b, len(g.voxels), -1)
            actuation[:, g.voxels] = y3[:, :, 0]
            signals[:, g.voxels] = y3[:, :, 1:]

    def _in_place_inputs(self, readings: np.ndarray) -> list[np.ndarray]:
        """Inputs of the in-place update, level by level: each voxel's input is taken when its
        lower-index neighbours hold this step's outputs and the others still the last step's.

        The passes run the whole group (keeping only the level's rows): a row's result does not
        depend on the other rows, so the final :meth:`PrunableMLP.step` on these inputs
        reproduces the same outputs bit for bit and gathers the statistics once.
        """
        b = self.batch_size
        work = self._signals.copy()
        final = [np.zeros((b, len(g.voxels), g.net.sizes[0])) for g in self._groups]
        last = len(self._level_rows) - 1
        for k, per_group in enumerate(self._level_rows):
            comm = work.reshape(b, -1)[:, self._comm_index]
            for g, x, sel in zip(self._groups, final, per_group, strict=True):
                if sel.size:
                    r = g.readings.shape[1]
                    x[:, sel, :r] = readings[:, g.readings[sel]]
                    x[:, sel, r:] = comm[:, g.voxels[sel]]
            if k == last:
                break
            for g, x, sel in zip(self._groups, final, per_group, strict=True):
                if sel.size:
                    y = g.net.forward(x.reshape(b * len(g.voxels), -1))
                    work[:, g.voxels[sel]] = y.reshape(b, len(g.voxels), -1)[:, sel, 1:]
        return [x.reshape(b * len(g.voxels), -1) for g, x in zip(self._groups, final, strict=True)]

    def _kernel_plan(self) -> tuple[np.ndarray, np.ndarray, tuple] | None:
        if len(self._level_rows) > 1:  # the in-place update runs step by step
            return None
        groups = tuple((g.readings, g.voxels[:, None].copy(), g.voxels) for g in self._groups)
        return self._signals.reshape(self.batch_size, -1), self._comm_index, groups

    def _compute(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        if len(self._level_rows) > 1:
            xs = self._in_place_inputs(readings)
        else:
            xs = self._inputs(readings, self._signals)
        ys = [g.net.step(x, t_s) for g, x in zip(self._groups, xs, strict=True)]
        actuation = np.empty((self.batch_size, self.n_voxels))
        self._scatter(ys, actuation, self._signals)
        return actuation

    def voxel_masks(self) -> list[np.ndarray]:
        """Per voxel (voxel order) ``[B, p_v]``: True where its network's connection is active."""
        out: list[np.ndarray] = [np.empty(0)] * self.n_voxels
        for g in self._groups:
            m = g.net.mask.reshape(self.batch_size, len(g.voxels), -1)
            for j, i in enumerate(g.voxels):
                out[int(i)] = m[:, j]
        return out


class HomoDistributedController(DistributedController):
    """One θ cloned into every voxel; each clone gathers its own statistics and prunes alone."""

    architecture = "homo-distributed"

    def _voxel_thetas(self) -> list[tuple[list[int], np.ndarray]]:
        v = self.n_voxels
        return [(list(range(v)), np.repeat(self.theta[:, None, :], v, axis=1))]


class HeteroDistributedController(DistributedController):
    """One θ per voxel, concatenated in voxel order; voxel networks sized by their readings."""

    architecture = "hetero-distributed"

    def _voxel_thetas(self) -> list[tuple[list[int], np.ndarray]]:
        starts = np.cumsum([0, *(n_params(s) for s in self.topologies)])
        by_size: dict[tuple[int, ...], list[int]] = {}
        for i, sizes in enumerate(self.topologies):
            by_size.setdefault(sizes, []).append(i)
        out = []
        for voxels in by_size.values():
            rows = np.stack([self.theta[:, starts[i] : starts[i + 1]] for i in voxels], axis=1)
            out.append((voxels, rows))
        return out


def build_controller(
    architecture: str,
    morphology: Morphology | str,
    sensors: SensorLayout | str,
    n_layers: int,
    n_c: int,
    theta: np.ndarray | Sequence[float],
    prune: PruneSpec | str | None = None,
    t_prune_s: float | None = 20.0,
    seed: int | Sequence[int] | np.ndarray = 0,
    **options: Any,
) -> NeuralController:
    """The controller named by ``architecture`` for B robots (θ ``[B, p]`` or ``[p]``).

    ``options``: ``on_prune`` (called with the time once the controller has pruned),
    ``signal_update`` (distributed only: ``"delayed"`` or ``"in-place"``), and the 2D-VSR-Sim
    switches of :class:`~vsr_controller_pkg.pruning.PrunableMLP` (``tanh_inputs``,
    ``rounding``, ``reprune_every_step``, ``compensate_variance``).
    """
    _check_architecture(architecture)
    _check_count("n_c", n_c)
    if architecture == "centralized":
        options.pop("signal_update", None)
        return CentralizedController(
            morphology, sensors, n_layers, theta, prune, t_prune_s=t_prune_s, seed=seed, **options
        )
    cls = (
        HomoDistributedController
        if architecture == "homo-distributed"
        else HeteroDistributedController
    )
    return cls(
        morphology, sensors, n_layers, n_c, theta, prune, t_prune_s=t_prune_s, seed=seed, **options
    )


class VoxelNetworkController:
    """One voxel's network of a distributed controller for one robot: what a voxel node runs.

    The graph runs one of these per voxel (``voxel_controller_node``) where the in-process
    :class:`DistributedController` batches all voxels. It is built from the same pieces, so the
    floats are the same: the voxel's slice of θ (hetero) or the whole θ (homo), its own
    :class:`PrunableMLP` with the seed :func:`voxel_seed` gives that voxel in-process, its input
    ``[own readings, i_N, i_E, i_S, i_W]`` and output ``[a, o_N, o_E, o_S, o_W]``. Only the
    ``delayed`` signal update exists here: a voxel reads its neighbours' outputs of the previous
    control step (the in-place update would need a chain of messages within one step).
    """

    def __init__(
        self,
        architecture: str,
        morphology: Morphology | str,
        sensors: SensorLayout | str,
        n_layers: int,
        n_c: int,
        theta: np.ndarray | Sequence[float],
        voxel: int,
        prune: PruneSpec | str | None = None,
        *,
        seed: int = 0,
        **switches: Any,
    ) -> None:
        if _check_architecture(architecture) == "centralized":
            raise VsrInputError(
                "a voxel network belongs to a distributed controller: allowed "
                "homo-distributed, hetero-distributed"
            )
        self.architecture = architecture
        self.morphology, self.sensors = _resolve(morphology, sensors)
        self.n_c = _check_count("n_c", n_c)
        self.n_layers = _check_count("n_layers", n_layers)
        if not 0 <= int(voxel) < self.morphology.n_voxels:
            raise VsrInputError(
                f"voxel {voxel} is not in {self.morphology.name}: allowed 0 .. "
                f"{self.morphology.n_voxels - 1}"
            )
        self.voxel = int(voxel)
        topologies = controller_topologies(architecture, self.morphology, self.sensors,
                                           self.n_layers, self.n_c)  # fmt: skip
        #: Length of the robot's θ (the controller's ``n_params``), not only this voxel's part.
        self.n_params = sum(n_params(s) for s in topologies)
        full = np.asarray(theta, dtype=np.float64).reshape(-1)
        if full.size != self.n_params:
            raise VsrInputError(
                f"theta for {_describe(architecture, self.morphology, self.sensors, n_layers, n_c)}"
                f" must have {self.n_params} parameters: got {full.size}"
            )
        if architecture == "homo-distributed":
            sizes, own = topologies[0], full
        else:
            starts = np.cumsum([0, *(n_params(s) for s in topologies)])
            sizes, own = topologies[self.voxel], full[starts[self.voxel] : starts[self.voxel + 1]]
        self.prune_spec = parse_prune_spec(prune) if isinstance(prune, str) else prune
        self.net = PrunableMLP(sizes, own[None, :], self.prune_spec,
                               seeds=[voxel_seed(int(seed), self.voxel)], t_prune_s=None,
                               **switches)  # fmt: skip
        o = self.sensors.offsets[self.voxel]
        self.readings = slice(o, o + self.sensors.readings_per_voxel[self.voxel])
        #: Neighbour voxel index per direction (N, E, S, W), -1 where there is none.
        self.neighbours = {d: self.morphology.neighbour(self.voxel, d) for d in DIRECTIONS}
        self.pruned_at_s: float | None = None
        # step_from's input buffer: the inputs of missing neighbours stay 0 for good.
        nc, r = self.n_c, self.n_readings
        self._x = np.zeros((1, r + 4 * nc))
        self._gather = [
            (direction, slice(r + d * nc, r + (d + 1) * nc),
             slice(DIRECTIONS.index(_OPPOSITE[direction]) * nc,
                   (DIRECTIONS.index(_OPPOSITE[direction]) + 1) * nc))
            for d, direction in enumerate(DIRECTIONS) if self.neighbours[direction] >= 0
        ]  # fmt: skip

    @property
    def n_readings(self) -> int:
        """Readings of this voxel (the first inputs of its network)."""
        return self.readings.stop - self.readings.start

    @property
    def pruned(self) -> bool:
        """Whether this voxel's network has been pruned in this life."""
        return self.pruned_at_s is not None

    def comm_input(self, outputs: dict[str, np.ndarray | None]) -> np.ndarray:
        """``[i_N, i_E, i_S, i_W]`` from the neighbours' last outputs ``[o_N, o_E, o_S, o_W]``.

        ``outputs[D]`` is the neighbour in direction D's output vector (None or missing: no
        neighbour, or none yet: zeros); from it the voxel reads the block of the opposite side.
        """
        nc = self.n_c
        x = np.zeros(4 * nc)
        for d, direction in enumerate(DIRECTIONS):
            out = outputs.get(direction)
            if out is not None:
                block = DIRECTIONS.index(_OPPOSITE[direction])
                x[d * nc : (d + 1) * nc] = out[block * nc : (block + 1) * nc]
        return x

    def step(self, t_s: float, own_readings: np.ndarray, comm: np.ndarray) -> np.ndarray:
        """The network's output ``[a, o_N, o_E, o_S, o_W]`` (statistics gathered while due)."""
        x = np.empty((1, self.n_readings + 4 * self.n_c))
        x[0, : self.n_readings] = own_readings
        x[0, self.n_readings :] = comm
        return self.net.step(x, float(t_s))[0]

    def step_from(self, t_s: float, own_readings: np.ndarray,
                  outputs: dict[str, np.ndarray | None]) -> np.ndarray:  # fmt: skip
        """:meth:`step` with the input built in place from the neighbours' outputs (the same
        values as ``step(t, own, comm_input(outputs))``, without the temporaries: the node's
        hot path)."""
        x = self._x
        x[0, : self.n_readings] = own_readings
        for direction, into, block in self._gather:
            out = outputs.get(direction)
            if out is None:
                x[0, into] = 0.0
            else:
                x[0, into] = out[block]
        return self.net.step(x, float(t_s))[0]

    def reset(self) -> None:
        """Start a new life: unpruned, no statistics."""
        self.net.reset()
        self.pruned_at_s = None

    def prune(self, t_s: float | None = None) -> None:
        """Prune this voxel's network now (the checks of :meth:`NeuralController.prune`)."""
        if self.prune_spec is None:
            raise PruningStateError("no pruning configured for this controller")
        if self.pruned_at_s is not None and not self.net.reprune_every_step:
            raise PruningStateError("the controller is already pruned (pruning happens once)")
        if self.prune_spec.data_driven and self.net.n_observed == 0:
            raise PruningStateError(
                f"pruning criterion {self.prune_spec.criterion!r} ranks connections by their "
                "signals, but no control step was observed yet"
            )
        self.net.prune()
        if self.pruned_at_s is None:
            self.pruned_at_s = float(t_s) if t_s is not None else float("nan")
            if self.net.reprune_every_step and t_s is not None:
                self.net.t_prune_s = float(t_s)  # pruned on request: re-pruned before each step on

    def efficiency(self, robot: int = 0) -> dict[str, int]:
        """Connections and operations per step of this voxel's network (sum over voxels: the
        controller's figures in-process)."""
        return {
            "active_connections": int(self.net.active_connections[robot]),
            "total_connections": int(self.net.total_connections),
            "multiply_adds": int(self.net.multiply_adds[robot]),
            "dense_multiply_adds": int(self.net.dense_multiply_adds),
        }
