"""The kernels' arrays start on a cache line (vsr_sim_pkg.arrays), and where they start does not
change a single bit of what the kernels compute."""

from __future__ import annotations

import numpy as np
import pytest

from vsr_controller_pkg.controllers import build_controller, controller_params
from vsr_controller_pkg.kernels import mlp_forward
from vsr_controller_pkg.mlp import MLP
from vsr_sim_pkg.arrays import ALIGNMENT, aligned_copy, aligned_zeros
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld


def _aligned(a: np.ndarray) -> bool:
    return a.ctypes.data % ALIGNMENT == 0


@pytest.mark.parametrize(
    ("shape", "dtype"),
    [(7, np.float64), ((3, 5), np.float64), ((2, 3, 48), np.int64), ((4, 9), bool), ((0,), float)],
)
def test_aligned_zeros_is_np_zeros_on_a_cache_line(shape, dtype) -> None:
    for _ in range(8):  # numpy's own start varies from one allocation to the next
        a = aligned_zeros(shape, dtype)
        expected = np.zeros(shape, dtype)
        assert a.shape == expected.shape and a.dtype == expected.dtype
        assert a.flags.c_contiguous and a.flags.writeable
        assert np.array_equal(a, expected)
        assert _aligned(a) or a.size == 0


def test_aligned_copy_is_an_independent_equal_copy() -> None:
    src = np.arange(12.0).reshape(3, 4).T  # not contiguous
    out = aligned_copy(src)
    assert _aligned(out) and out.flags.c_contiguous
    assert np.array_equal(out, src) and out.dtype == src.dtype
    out[0, 0] = -1.0
    assert src[0, 0] == 0.0
    assert aligned_copy([1, 2], np.float64).dtype == np.float64


def test_world_and_network_arrays_start_on_a_cache_line() -> None:
    shape = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", shape)
    world = BatchWorld(shape, sensors, [build_terrain("flat")] * 3)
    world.reset()
    state, seg, touched, model, _sensing, _obs_index, obs = world.kernel_arguments()
    work = model[-1]
    for name, a in [("state", state), ("seg", seg), ("touched", touched), ("obs", obs)]:
        assert _aligned(a), name
    assert all(_aligned(a) for a in work), "physics.advance_work"
    p = controller_params("centralized", shape, sensors, 1)
    theta = np.random.default_rng(0).uniform(-1, 1, size=(3, p))
    controller = build_controller("centralized", shape, sensors, 1, 2, theta)
    theta_t, _sizes, sources, acc, _wt = controller._nets[0].mlp.kernel_arguments
    assert _aligned(theta_t) and _aligned(sources) and _aligned(acc), "MLP.kernel_arguments"


@pytest.mark.parametrize("tanh_inputs", [False, True])
def test_the_forward_pass_gives_the_same_bits_wherever_its_arrays_start(tanh_inputs) -> None:
    sizes, batch = (35, 35, 10), 24
    rng = np.random.default_rng(5)
    net = MLP(sizes, rng.uniform(-1, 1, size=(batch, 35 * 36 + 10 * 36)), tanh_inputs=tanh_inputs)
    theta, sizes_a, _, _, wt = net.kernel_arguments
    x = rng.uniform(-2, 2, size=(batch, 35))
    results = []
    for shift in range(4):  # 0, 8, 16 and 24 bytes past a cache line

        def at(a: np.ndarray, shift: int = shift) -> np.ndarray:
            buffer = aligned_zeros(a.size + 8, a.dtype)
            view = buffer[shift : shift + a.size].reshape(a.shape)
            view[...] = a
            return view

        sources = at(np.zeros((80, batch)))
        out = at(np.zeros((batch, 10)))
        mlp_forward(at(theta), sizes_a, tanh_inputs, at(x), sources, out, at(np.zeros(48)), wt)
        results.append((sources.copy(), out.copy()))
    for sources, out in results[1:]:
        assert np.array_equal(sources, results[0][0]) and np.array_equal(out, results[0][1])
