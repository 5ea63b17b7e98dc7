"""A control step's compiled parts, shared by every episode loop; the open-loop episode loop.

:class:`~vsr_sim_pkg.world.BatchWorld` steps its robots from Python one control step per call;
a compiled episode loop (:mod:`vsr_controller_pkg.kernels`) steps them many steps per call, with
the controller inside. Both call :func:`sense_observe` after ``physics.advance``, so both read
the sensors, fill their ring buffers and gather the readings in exactly the same order: the
two loops give the same bits by construction, not by keeping two copies in step.

``model`` is the tuple of static arguments of ``physics.advance`` after the actuation (body and
spring tables, terrain, numerical parameters, substeps), ``sensing`` the tuple of sensing arrays
(see :meth:`BatchWorld.kernel_arguments`). :func:`advance_and_sense` is one whole step as every
compiled loop takes it; :func:`scheduled_run` runs an episode under an actuation schedule fixed in
advance (the open-loop controllers, which never read the sensors).
"""

from __future__ import annotations

from numba import njit

from vsr_sim_pkg import (
    jit_cache,  # noqa: F401  (first: where the kernels are cached)
    physics,
)

#: Positions in the ``model`` tuple (the arguments of ``physics.advance`` after the actuation).
M_MEMBER_BODY, M_MEMBER_OFFSET = 0, 1
M_TX, M_TY, M_T_LO, M_T_HI, M_PHYS = 15, 16, 17, 18, 19


@njit(cache=True, error_model="numpy", nogil=True)
def sense_observe(state, seg, touched, model, sensing, step, obs_index, obs):
    """Read the sensors after control step ``step`` and gather the readings into ``obs[B, n]``.

    ``obs_index`` holds flat indices into the ``[voxel, slot]`` sensor table, in the centralized
    input order; the moving-average ring buffers advance with ``step``.
    """
    voxel_sensors, ray_dirs, vel_hist, touch_hist, table, corners, vcentre, centre = sensing
    n_vel = vel_hist.shape[1]
    n_touch = touch_hist.shape[1]
    physics.sense(
        state, seg, touched, model[M_MEMBER_BODY], model[M_MEMBER_OFFSET], voxel_sensors,
        ray_dirs, vel_hist, step % n_vel, min(step + 1, n_vel),
        touch_hist, step % n_touch, min(step + 1, n_touch),
        model[M_TX], model[M_TY], model[M_T_LO], model[M_T_HI], model[M_PHYS],
        table, corners, vcentre, centre,
    )  # fmt: skip
    n_vox, n_slots, n_batch = table.shape
    rows = table.reshape(n_vox * n_slots, n_batch)  # row v·n_slots + slot: no division per step
    for i in range(obs_index.shape[0]):
        row = obs_index[i]
        for b in range(n_batch):
            obs[b, i] = rows[row, b]


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def advance_and_sense(state, seg, touched, model, sensing, obs_index, obs, step, applied, centres):
    """Control step ``step + 1`` under ``applied``: physics, sensing, the robots' centres into
    ``centres[step + 1]``. Returns -1, or the flat index of a non-finite actuation (not stepped)."""
    bad = physics.advance(state, seg, touched, applied, *model)
    if bad >= 0:
        return bad
    sense_observe(state, seg, touched, model, sensing, step + 1, obs_index, obs)
    centre = sensing[7]
    for b in range(centre.shape[1]):
        centres[step + 1, b, 0] = centre[0, b]
        centres[step + 1, b, 1] = centre[1, b]
    return -1


@njit(cache=True, error_model="numpy", nogil=True)
def scheduled_run(state, seg, touched, model, sensing, obs_index, obs, step, n_steps, schedule,
                  applied, centres):  # fmt: skip
    """Step from control step ``step`` to ``n_steps``, ``schedule[k]`` acting during step k + 1.

    Returns ``(outcome, step)``: -1 when done, else the flat index of a non-finite actuation in
    ``applied`` (that step not taken).
    """
    while step < n_steps:
        applied[:, :] = schedule[step]
        bad = advance_and_sense(state, seg, touched, model, sensing, obs_index, obs, step,
                                applied, centres)  # fmt: skip
        if bad >= 0:
            return bad, step
        step += 1
    return -1, step
