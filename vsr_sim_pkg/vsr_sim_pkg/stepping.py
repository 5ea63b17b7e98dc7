"""What every compiled episode loop shares; the open-loop episode loop.

:class:`~vsr_sim_pkg.world.BatchWorld` steps its robots from Python one control step per call;
a compiled episode loop (:mod:`vsr_controller_pkg.kernels`) steps them many steps per call, with
the controller inside. Both call ``physics.advance`` and then ``physics.sense``, so both read
the sensors, fill their ring buffers and gather the readings in exactly the same order: the
two loops give the same bits by construction, not by keeping two copies in step.

``model`` is the tuple of static arguments of ``physics.advance`` after the actuation (body and
spring tables, terrain, numerical parameters, substeps), ``sensing`` the tuple of what
``physics.sense`` reads and writes (see :meth:`BatchWorld.kernel_arguments`). A compiled loop's
step is ``physics.advance``, ``physics.sense``, then :func:`record_centre`; :func:`scheduled_run`
runs an episode under an actuation schedule fixed in advance (the open-loop controllers, which
never read the sensors).
"""

from __future__ import annotations

from numba import njit

from vsr_sim_pkg import (
    jit_cache,  # first: where the kernels are cached
    physics,
)

#: Where the robots' centres are in the ``sensing`` tuple (after them: the scratch).
SENSE_CENTRE = 14


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def apply_actuation(applied, actuation):
    """``applied[:, :] = actuation``, what acts during the next step, element by element: a
    slice assignment needs numba's runtime, which the loops calling this are compiled without."""
    for b in range(applied.shape[0]):
        for v in range(applied.shape[1]):
            applied[b, v] = actuation[b, v]


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def record_centre(centre, centres, k):
    """The robots' centres after control step ``k`` into ``centres[k]``.

    Every compiled loop calls ``physics.advance``, ``physics.sense`` and this in its own body
    rather than through one inlined step function taking the ``model`` and ``sensing`` tuples:
    an inlined function's tuple arguments are bound again at every call, which in a kernel that
    counts references cost one count per array in them (~85 arrays, 0.8 µs of one robot's 14 µs
    step when these loops still counted).
    """
    for b in range(centre.shape[1]):
        centres[k, b, 0] = centre[0, b]
        centres[k, b, 1] = centre[1, b]


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def scheduled_run(state, seg, touched, model, sensing, obs_index, obs, step, n_steps, schedule,
                  applied, centres):  # fmt: skip
    """Step from control step ``step`` to ``n_steps``, ``schedule[k]`` acting during step k + 1.

    Returns ``(outcome, step)``: -1 when done, else the flat index of a non-finite actuation in
    ``applied`` (that step not taken).
    """
    centre = sensing[SENSE_CENTRE]
    while step < n_steps:
        apply_actuation(applied, schedule[step])
        bad = physics.advance(state, seg, touched, applied, *model)
        if bad >= 0:
            return bad, step
        physics.sense(state, seg, touched, sensing, step + 1, obs_index, obs)
        record_centre(centre, centres, step + 1)
        step += 1
    return -1, step
