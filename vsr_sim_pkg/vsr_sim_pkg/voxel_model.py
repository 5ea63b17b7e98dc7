"""The mechanical model of a VSR as flat arrays: bodies, members, springs, ropes.

2D-VSR-Sim builds each voxel from four rigid corner squares (side 1.2, mass 0.36) joined by 18
soft distance joints and four minimum-distance ropes; the touching corner squares of adjacent
voxels are welded rigidly. We keep the four corner masses per voxel ("members") and the rigid
welds, but solve the welds exactly by construction: all members welded together form one rigid
*body* (a grid vertex shared by up to four voxels) with a position, an angle and an inertia.
Welds therefore cost nothing and can never drift apart, which is what makes an explicit
integrator stable at a few substeps per 1/60 s step.

Per voxel the 18 joints are replaced by 10 springs: each side is two parallel springs between the
facing corners of its two corner squares (like 2D-VSR-Sim's inner and outer side joints: they
also keep the squares from spinning freely, which would leave a four-bar shear mechanism between
rows of voxels), plus the two central diagonals between mass centres; all at dyn4j's nominal
stiffness for two 0.36 kg bodies (k = m_eff·(2π·8 Hz)², ζ = 0.3). With this calibration the
passive and actuated biped sag as in 2D-VSR-Sim (docs/simulator.md §9; see
``tests/test_physics_reference.py``). Actuation moves every spring's rest length linearly
between the lengths that give area ratios 1 ∓ 0.225, exactly as 2D-VSR-Sim does.

The squares model (``build_robot_model(..., squares=True)``) keeps 2D-VSR-Sim's structure
instead: one body per corner square, the welds as joints, and the bookkeeping of dyn4j's island
order (docs/simulator.md §2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vsr_sim_pkg.morphology import Morphology

# Corner order inside a voxel (counter-clockwise from bottom-left) and the sign of each
# corner's offset from the voxel centre.
CORNER_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
BL, BR, TR, TL = 0, 1, 2, 3


@dataclass(frozen=True)
class VoxelParams:
    """Physical constants of 2D-VSR-Sim's default voxel (docs/simulator.md §2-3)."""

    side_m: float = 3.0
    mass_side_m: float = 1.2  # side of a corner mass square
    corner_mass_kg: float = 0.36
    corner_inertia: float = 0.0864  # of one corner square about its centre
    spring_hz: float = 8.0
    spring_damping_ratio: float = 0.3
    area_ratio_delta: float = 0.225  # actuation range: area ratio in [1 - d, 1 + d]
    linear_damping: float = 0.1
    angular_damping: float = 0.1
    friction: float = math.sqrt(10.0 * 0.2)  # corner 10, ground 0.2, mixed as sqrt
    restitution: float = 0.1  # max(0.1 voxel, 0 ground)
    restitution_threshold_m_s: float = 1.0  # dyn4j/Box2D: no bounce below this approach speed
    gravity_m_s2: float = 9.8
    # Each side of a voxel is two parallel springs between the facing corners of its corner
    # squares (as 2D-VSR-Sim's inner and outer side joints); each carries this share of k, so
    # the pair is as stiff along the side as one joint, and it also resists the squares' spin.
    side_spring_share: float = 1.0

    @property
    def mass_offset_m(self) -> float:
        """Distance of a corner mass centre from the voxel centre along each axis (0.9)."""
        return (self.side_m - self.mass_side_m) / 2.0

    @property
    def side_range_m(self) -> tuple[float, float, float]:
        """(min, rest, max) centre-to-centre distance of two adjacent corner masses."""
        lo = math.sqrt(self.side_m**2 * (1.0 - self.area_ratio_delta))
        hi = math.sqrt(self.side_m**2 * (1.0 + self.area_ratio_delta))
        return lo - self.mass_side_m, self.side_m - self.mass_side_m, hi - self.mass_side_m

    @property
    def spring_k(self) -> float:
        """dyn4j soft-joint stiffness k = m_eff·ω² for two corner masses (≈ 455 N/m)."""
        m_eff = self.corner_mass_kg / 2.0
        return m_eff * (2.0 * math.pi * self.spring_hz) ** 2

    @property
    def spring_c(self) -> float:
        """dyn4j soft-joint damping c = 2·m_eff·ζ·ω (≈ 5.4 N·s/m)."""
        m_eff = self.corner_mass_kg / 2.0
        return 2.0 * m_eff * self.spring_damping_ratio * 2.0 * math.pi * self.spring_hz


def _no_ints() -> np.ndarray:
    return np.zeros(0, dtype=np.int64)


def _no_pairs() -> np.ndarray:
    return np.zeros((0, 2))


@dataclass(frozen=True)
class RobotModel:
    """The arrays the physics kernel needs for one morphology (shared by a whole batch).

    Members are indexed ``4·voxel + corner``. ``member_offset`` is the member centre relative to
    its body's centre in the body frame (the frame equals the world frame at rest).
    """

    morphology: Morphology
    params: VoxelParams
    member_body: np.ndarray  # [n_members] int64
    member_offset: np.ndarray  # [n_members, 2]
    body_mass: np.ndarray  # [n_bodies]
    body_inv_mass: np.ndarray  # [n_bodies]
    body_inv_inertia: np.ndarray  # [n_bodies]
    body_rest_pos: np.ndarray  # [n_bodies, 2], relative to the robot's lower-left corner
    spring_body_a: np.ndarray  # [n_springs] body of the first anchor
    # [n_springs, 4]: the anchor in that body's frame, then its offset from its corner
    # square's centre (in the same frame; the dyn4j springs' effective mass needs it)
    spring_off_a: np.ndarray
    spring_body_b: np.ndarray  # [n_springs]
    spring_off_b: np.ndarray  # [n_springs, 4]
    spring_voxel: np.ndarray  # [n_springs] whose actuation sets the rest length
    spring_len: np.ndarray  # [n_springs, 3] (min, rest, max) lengths
    spring_k: np.ndarray  # [n_springs] N/m
    spring_c: np.ndarray  # [n_springs] N·s/m
    n_paired_springs: int  # springs [0, n) come in pairs (2q, 2q + 1) sharing bodies and voxel
    rope_a: np.ndarray  # [n_ropes] member index (adjacent members of a voxel)
    rope_b: np.ndarray  # [n_ropes]
    # Only in the squares model (``squares=True``; empty otherwise): the welds as joints, the
    # colliding diagonal squares, and each body's joint edges in the order 2D-VSR-Sim adds the
    # joints (ids: springs, then ropes, then welds), for dyn4j's island order.
    weld_a: np.ndarray = field(
        default_factory=_no_ints
    )  # [n_welds] body (the left or lower square)
    weld_b: np.ndarray = field(
        default_factory=_no_ints
    )  # [n_welds] body (the right or upper square)
    weld_anchor: np.ndarray = field(
        default_factory=_no_pairs
    )  # [n_welds, 2] b's centre in a's frame
    diagonal_a: np.ndarray = field(default_factory=_no_ints)  # [n_diagonals] body
    diagonal_b: np.ndarray = field(default_factory=_no_ints)  # [n_diagonals] body
    joint_ptr: np.ndarray = field(
        default_factory=_no_ints
    )  # [n_bodies + 1] CSR row starts into joint_list
    joint_list: np.ndarray = field(default_factory=_no_ints)  # [2 n_joints] joint ids
    joint_other: np.ndarray = field(default_factory=_no_ints)  # [2 n_joints] the joint's other body

    @property
    def n_voxels(self) -> int:
        return self.morphology.n_voxels

    @property
    def n_bodies(self) -> int:
        return int(self.body_mass.shape[0])

    @property
    def n_members(self) -> int:
        return int(self.member_body.shape[0])

    @property
    def squares(self) -> bool:
        """Whether every corner square is its own body (the welds are joints)."""
        return self.joint_ptr.shape[0] > 0

    @property
    def island(self) -> tuple[np.ndarray, ...]:
        """The squares model's arrays as :func:`vsr_sim_pkg.physics.advance` takes them (its
        ``island`` argument; empty arrays in the vertices model)."""
        return (self.weld_a, self.weld_b, self.weld_anchor, self.diagonal_a, self.diagonal_b,
                self.joint_ptr, self.joint_list, self.joint_other)  # fmt: skip


def _welds(morphology: Morphology) -> list[tuple[int, int]]:
    """Pairs of members welded together: the touching corners of edge-adjacent voxels."""
    pairs = []
    for v, (x, y) in enumerate(morphology.voxels):
        east = morphology.index_of(x + 1, y)
        if east >= 0:
            pairs += [(4 * v + BR, 4 * east + BL), (4 * v + TR, 4 * east + TL)]
        north = morphology.index_of(x, y + 1)
        if north >= 0:
            pairs += [(4 * v + TL, 4 * north + BL), (4 * v + TR, 4 * north + BR)]
    return pairs


def _union_find_groups(n: int, pairs: list[tuple[int, int]]) -> np.ndarray:
    """Group label per element (labels numbered in order of first appearance)."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in pairs:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    labels: dict[int, int] = {}
    return np.array([labels.setdefault(find(i), len(labels)) for i in range(n)], dtype=np.int64)


def _diagonals(morphology: Morphology) -> list[tuple[int, int]]:
    """Pairs of members at a grid vertex that touch only at a corner (diagonal voxels): not
    welded in 2D-VSR-Sim, which lets a robot's squares collide."""
    pairs = []
    for v, (x, y) in enumerate(morphology.voxels):
        north_east = morphology.index_of(x + 1, y + 1)
        if north_east >= 0:
            pairs.append((4 * v + TR, 4 * north_east + BL))
        north_west = morphology.index_of(x - 1, y + 1)
        if north_west >= 0:
            pairs.append((4 * v + TL, 4 * north_west + BR))
    return pairs


def _joint_edges(n_bodies: int, joints: list[tuple[int, int]]) -> tuple[np.ndarray, ...]:
    """Each body's joint edges (joint id, other body) in the order of ``joints`` (body pairs,
    indexed by joint id), as CSR: row starts, joint ids, other bodies."""
    edges: list[list[tuple[int, int]]] = [[] for _ in range(n_bodies)]
    for u, (a, b) in enumerate(joints):
        edges[a].append((u, b))
        edges[b].append((u, a))
    ptr = np.cumsum([0] + [len(e) for e in edges]).astype(np.int64)
    flat = [edge for row in edges for edge in row]
    return (ptr, np.array([u for u, _ in flat], dtype=np.int64),
            np.array([o for _, o in flat], dtype=np.int64))  # fmt: skip


def build_robot_model(
    morphology: Morphology,
    params: VoxelParams | None = None,
    *,
    squares: bool = False,
    side_cross: bool = False,
) -> RobotModel:
    """Bodies, members, springs and ropes of ``morphology`` at rest (robot's corner at 0, 0).

    ``side_cross``: also 2D-VSR-Sim's eight side-cross joints per voxel (each side's two
    crossing diagonals between its corner squares' facing corners, after the side springs),
    so that a voxel has all 18 of its joints, as the dyn4j springs solve them.

    ``squares``: every corner square its own body, as in 2D-VSR-Sim, the welds joints between
    them (anchored at the right or upper square's centre, as 2D-VSR-Sim's), with the diagonal
    squares at a vertex that collide and the joint edges of dyn4j's island order; otherwise the
    welded squares of a grid vertex are one rigid body.
    """
    params = params or VoxelParams()
    n_vox = morphology.n_voxels
    n_mem = 4 * n_vox
    off = params.mass_offset_m
    member_pos = np.empty((n_mem, 2))
    for v, (x, y) in enumerate(morphology.voxels):
        centre = np.array([(x + 0.5) * params.side_m, (y + 0.5) * params.side_m])
        member_pos[4 * v : 4 * v + 4] = centre + off * CORNER_SIGNS
    welds = _welds(morphology)
    member_body = np.arange(n_mem, dtype=np.int64) if squares else _union_find_groups(n_mem, welds)
    n_bodies = int(member_body.max()) + 1
    body_mass = np.zeros(n_bodies)
    body_pos = np.zeros((n_bodies, 2))
    for m in range(n_mem):
        body_mass[member_body[m]] += params.corner_mass_kg
        body_pos[member_body[m]] += member_pos[m]
    counts = np.bincount(member_body, minlength=n_bodies)
    body_pos /= counts[:, None]
    member_offset = member_pos - body_pos[member_body]
    inertia = np.zeros(n_bodies)
    for m in range(n_mem):
        r2 = float(member_offset[m] @ member_offset[m])
        inertia[member_body[m]] += params.corner_mass_kg * r2 + params.corner_inertia

    side = np.array(params.side_range_m)
    gap = side - params.mass_side_m  # facing corners of two adjacent corner squares
    half = params.mass_side_m / 2.0
    sides = [(BL, BR), (BR, TR), (TR, TL), (TL, BL)]
    diagonals = [(BL, TR), (BR, TL)]
    springs: list[tuple[int, np.ndarray, int, np.ndarray, int, np.ndarray, float]] = []

    def side_joints(turn: float, length: np.ndarray, share: float) -> None:
        """Two joints a voxel side between corners of its two squares: from a's corner on
        either side of the side's line to b's corner on the same side (``turn`` 1: facing
        corners, the side springs) or the other (``turn`` -1: the side-cross joints)."""
        for v in range(n_vox):
            for a, b in sides:
                ma, mb = 4 * v + a, 4 * v + b
                u = (member_pos[mb] - member_pos[ma]) / params.side_range_m[1]
                perp = np.array([-u[1], u[0]])
                for sign in (1.0, -1.0):  # the outer and the inner corner of a
                    off_a = member_offset[ma] + half * (u + sign * perp)
                    off_b = member_offset[mb] + half * (-u + turn * sign * perp)
                    springs.append((ma, off_a, mb, off_b, v, length, share))

    # Side springs first, the two of each side next to each other (the kernel evaluates such a
    # pair in one pass: same bodies, same rest length), then the side-cross joints (the dyn4j
    # springs only), then the diagonals.
    side_joints(1.0, gap, params.side_spring_share)
    n_paired = len(springs)
    if side_cross:  # a corner to the facing square's far one
        side_joints(-1.0, np.sqrt(params.mass_side_m**2 + gap**2), 1.0)
    n_crossed = len(springs)
    for v in range(n_vox):
        for a, b in diagonals:
            ma, mb = 4 * v + a, 4 * v + b
            springs.append(
                (ma, member_offset[ma], mb, member_offset[mb], v, side * math.sqrt(2.0), 1.0)
            )
    rope_a = [4 * v + a for v in range(n_vox) for a, _ in sides]
    rope_b = [4 * v + b for v in range(n_vox) for _, b in sides]
    as_int = lambda seq: np.asarray(seq, dtype=np.int64)  # noqa: E731
    island = {}
    if squares:
        # 2D-VSR-Sim adds a voxel's springs then its ropes, voxel by voxel, then the welds;
        # joint ids are springs (as indexed above), then ropes, then welds
        n_spr, n_rope, per_voxel = len(springs), len(rope_a), n_paired // n_vox
        per_cross = (n_crossed - n_paired) // n_vox
        added = []
        for v in range(n_vox):  # its side springs, side-cross ones, two diagonals, four ropes
            added += [*range(per_voxel * v, per_voxel * (v + 1))]
            added += [*range(n_paired + per_cross * v, n_paired + per_cross * (v + 1))]
            added += [n_crossed + 2 * v, n_crossed + 2 * v + 1]
            added += [*range(n_spr + 4 * v, n_spr + 4 * v + 4)]
        added += list(range(n_spr + n_rope, n_spr + n_rope + len(welds)))
        bodies = [(sp[0], sp[2]) for sp in springs] + list(zip(rope_a, rope_b)) + welds
        ptr, position, joint_other = _joint_edges(n_mem, [bodies[u] for u in added])
        diagonals = _diagonals(morphology)
        island = {
            "weld_a": as_int([a for a, _ in welds]),
            "weld_b": as_int([b for _, b in welds]),
            "weld_anchor": np.array([member_pos[b] - member_pos[a] for a, b in welds]).reshape(
                -1, 2
            ),
            "diagonal_a": as_int([a for a, _ in diagonals]),
            "diagonal_b": as_int([b for _, b in diagonals]),
            "joint_ptr": ptr,
            "joint_list": as_int(added)[position],
            "joint_other": joint_other,
        }
    return RobotModel(
        morphology=morphology,
        params=params,
        member_body=member_body,
        member_offset=member_offset,
        body_mass=body_mass,
        body_inv_mass=1.0 / body_mass,
        body_inv_inertia=1.0 / inertia,
        body_rest_pos=body_pos,
        spring_body_a=member_body[as_int([sp[0] for sp in springs])],
        spring_off_a=np.array([[*sp[1], *(sp[1] - member_offset[sp[0]])] for sp in springs]),
        spring_body_b=member_body[as_int([sp[2] for sp in springs])],
        spring_off_b=np.array([[*sp[3], *(sp[3] - member_offset[sp[2]])] for sp in springs]),
        spring_voxel=as_int([sp[4] for sp in springs]),
        spring_len=np.array([sp[5] for sp in springs]),
        spring_k=np.array([sp[6] for sp in springs]) * params.spring_k,
        spring_c=np.array([sp[6] for sp in springs]) * params.spring_c,
        n_paired_springs=n_paired,
        rope_a=as_int(rope_a),
        rope_b=as_int(rope_b),
        **island,
    )
