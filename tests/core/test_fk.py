"""Forward kinematics vs an independent scipy FK and vs pytorch-kinematics; properties."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.core.config import load_skeleton_config
from kinepose_torch.core.fk import forward_kinematics, tree_levels
from kinepose_torch.core.skeleton import Skeleton, load_skeleton

BATCH_SHAPES = [(), (1,), (4,), (2, 3)]


# --------------------------------------------------------------------------- reference FK
def scipy_fk(config, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent FK from the config (not the skeleton's buffers), one pose.

    ``T_j' = T_parent' @ T_rest_local @ [R 0; 0 1]`` with 4x4 transforms, recursing from the
    root. ``angles (J, 3)``: root rotation vector, then Cardan angles about local x, y, z.
    Returns global rotations ``(J, 3, 3)`` and positions ``(J, 3)``.
    """
    from scipy.spatial.transform import Rotation

    joints = {j.name: j for j in config.joints}
    order = [j.name for j in config.joints]

    def rest_global(j) -> np.ndarray:
        t = np.eye(4)
        t[:3, :3] = np.array(j.axes).T  # columns = local axes
        t[:3, 3] = j.position
        return t

    def reorient(i: int, j) -> np.ndarray:
        t = np.eye(4)
        if j.type == "root":
            t[:3, :3] = Rotation.from_rotvec(angles[i]).as_matrix()
        elif j.type == "euler":
            a = [angles[i]["xyz".index(c)] for c in j.euler.lower()]
            t[:3, :3] = Rotation.from_euler(j.euler, a).as_matrix()
        return t

    cache: dict[str, np.ndarray] = {}

    def world(name: str) -> np.ndarray:
        if name in cache:
            return cache[name]
        j = joints[name]
        i = order.index(name)
        if j.parent is None:
            t = rest_global(j) @ reorient(i, j)
        else:
            par = joints[j.parent]
            local = np.linalg.inv(rest_global(par)) @ rest_global(j)
            t = world(j.parent) @ local @ reorient(i, j)
        cache[name] = t
        return t

    ts = np.stack([world(n) for n in order])
    return ts[:, :3, :3], ts[:, :3, 3]


def test_tree_levels():
    parents = [-1, 0, 1, 0, 3, 1]
    order, slices, parent_pos = tree_levels(parents)
    assert order == [0, 1, 3, 2, 4, 5]
    assert slices == [(0, 1), (1, 3), (3, 6)]
    assert [order[p] if p >= 0 else -1 for p in parent_pos] == [parents[j] for j in order]


def test_fk_vs_scipy(skeleton, make_params, gen):
    cfg = skeleton.config
    _assert_matches_scipy(skeleton, cfg, make_params(skeleton, (16,), gen))


def _assert_matches_scipy(sk, cfg, params):
    """Our FK equals the independent scipy FK for every row of ``params (B, P)``."""
    out = sk(params)
    angles = sk.params_to_angles(params).numpy()
    for b in range(params.shape[0]):
        rot, pos = scipy_fk(cfg, angles[b])
        np.testing.assert_allclose(out.global_rotations[b].numpy(), rot, atol=1e-12)
        np.testing.assert_allclose(out.positions[b].numpy(), pos, atol=1e-12)


def test_fk_vs_scipy_user_chain():
    """Per-joint orders (extrinsic and intrinsic), rotated rest frames, branching."""
    from test_config import user_chain

    from kinepose_torch.core.config import parse_skeleton_config

    cfg = parse_skeleton_config(user_chain())
    sk = Skeleton(cfg, dtype=torch.float64)
    g = torch.Generator().manual_seed(1)
    params = torch.rand(5, sk.num_params, generator=g, dtype=torch.float64) * 2 - 1
    _assert_matches_scipy(sk, cfg, params)


# --------------------------------------------------------------------------- pytorch-kinematics
def _rpy(m: np.ndarray) -> str:
    import warnings

    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():  # gimbal lock is harmless here: the matrix is exact
        warnings.simplefilter("ignore", UserWarning)
        rpy = Rotation.from_matrix(m).as_euler("xyz")
    np.testing.assert_allclose(Rotation.from_euler("xyz", rpy).as_matrix(), m, atol=1e-14)
    return " ".join(f"{v:.17g}" for v in rpy)


def skeleton_to_urdf(skeleton: Skeleton) -> str:
    """URDF of the chain: each rotating joint -> 3 revolute joints on dummy links.

    The joint's rest transform sits on its first revolute joint; the link named after the
    joint is the last one (its frame is ``G_j``). Euler order ``"xyz"`` (extrinsic, R = Rz Ry
    Rx) chains the revolute joints z, y, x; intrinsic ``"XYZ"`` chains x, y, z. The root (a
    rotation vector) is driven through intrinsic XYZ angles computed by scipy.
    """
    axis_vec = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    links = ['<link name="world"/>']
    joints = []
    rest_local = skeleton.rest_local_rotations.double().numpy()
    offsets = skeleton.rest_offsets.double().numpy()
    for j, name in enumerate(skeleton.joint_names):
        p = skeleton.parents[j]
        parent_link = "world" if p < 0 else skeleton.joint_names[p]
        origin = (f'<origin xyz="{" ".join(f"{v:.17g}" for v in offsets[j])}" '
                  f'rpy="{_rpy(rest_local[j])}"/>')
        jtype = skeleton.joint_types[j]
        if jtype == "fixed":
            links.append(f'<link name="{name}"/>')
            joints.append(f'<joint name="{name}_fixed" type="fixed"><parent link="{parent_link}"/>'
                          f'<child link="{name}"/>{origin}</joint>')
            continue
        order = "XYZ" if jtype == "root" else skeleton.euler_orders[j]
        seq = list(order.lower()) if order.isupper() else list(reversed(order))
        prev = parent_link
        for k, ax in enumerate(seq):
            child = name if k == 2 else f"{name}__d{k}"
            links.append(f'<link name="{child}"/>')
            org = origin if k == 0 else '<origin xyz="0 0 0" rpy="0 0 0"/>'
            joints.append(
                f'<joint name="{name}__{ax}" type="revolute"><parent link="{prev}"/>'
                f'<child link="{child}"/>{org}<axis xyz="{axis_vec[ax]}"/>'
                f'<limit lower="-10" upper="10" effort="1" velocity="1"/></joint>')
            prev = child
    return '<?xml version="1.0"?><robot name="sk">' + "".join(links + joints) + "</robot>"


def test_fk_vs_pytorch_kinematics(skeleton, make_params, gen):
    pk = pytest.importorskip("pytorch_kinematics")
    from scipy.spatial.transform import Rotation

    chain = pk.build_chain_from_urdf(skeleton_to_urdf(skeleton)).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    params = make_params(skeleton, (8,), gen)
    angles = skeleton.params_to_angles(params).numpy()
    root_xyz = Rotation.from_rotvec(angles[:, 0]).as_euler("XYZ")
    th = np.zeros((8, len(names)))
    for c, n in enumerate(names):  # pk orders joints depth-first: map by name
        jname, ax = n.split("__")
        j = skeleton.index(jname)
        th[:, c] = root_xyz[:, "xyz".index(ax)] if j == 0 else angles[:, j, "xyz".index(ax)]
    frames = chain.forward_kinematics(torch.tensor(th))
    out = skeleton(params)
    for j, name in enumerate(skeleton.joint_names):
        m = frames[name].get_matrix()
        # pk parses URDF origins in float32: agreement to ~1e-8, not 1e-12
        torch.testing.assert_close(m[:, :3, 3], out.positions[:, j], atol=1e-6, rtol=0)
        torch.testing.assert_close(m[:, :3, :3], out.global_rotations[:, j], atol=1e-6, rtol=0)


# --------------------------------------------------------------------------- properties
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_batch_shapes(shape, dtype, device, make_params, gen):
    sk = load_skeleton("kinepose19", dtype=dtype).to(device)
    params = make_params(sk, shape, gen, dtype=dtype).to(device)
    out = sk(params)
    j = sk.num_joints
    assert out.local_rotations.shape == shape + (j, 3, 3)
    assert out.global_rotations.shape == shape + (j, 3, 3)
    assert out.positions.shape == shape + (j, 3)
    for t in (out.local_rotations, out.global_rotations, out.positions):
        assert t.dtype == dtype and t.device.type == device.type
    # every element equals the unbatched FK of its own params
    flat = params.reshape(-1, sk.num_params)
    pos = out.positions.reshape(-1, j, 3)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    for b in range(flat.shape[0]):
        torch.testing.assert_close(sk(flat[b]).positions, pos[b], atol=tol, rtol=0)
    # global rotations stay orthonormal
    g = out.global_rotations
    eye = torch.eye(3, dtype=dtype, device=device).expand_as(g)
    torch.testing.assert_close(g @ g.transpose(-1, -2), eye, atol=tol * 10, rtol=0)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_root_position_batches(shape, skeleton, make_params, gen):
    params = make_params(skeleton, shape, gen)
    root = torch.randn(shape + (3,), generator=gen, dtype=torch.float64)
    moved = skeleton(params, root_position=root).positions
    base = skeleton(params).positions
    torch.testing.assert_close(moved - root[..., None, :], base - base[..., :1, :])


def test_per_frame_offsets_match_frame_by_frame(skeleton, make_params, gen):
    """(T, J, 3) offsets (BVH position channels) equal T separate FKs with (J, 3) offsets."""
    sk = skeleton
    params = make_params(sk, (5,), gen)
    local = sk.params_to_local_rotations(params)
    offsets = sk.rest_offsets * (1 + 0.3 * torch.rand((5, sk.num_joints, 1), generator=gen,
                                                      dtype=torch.float64))
    order, slices, parent_pos = tree_levels(sk.parents)
    layout = (torch.tensor(order), torch.argsort(torch.tensor(order)), slices,
              torch.tensor(parent_pos))
    g, p = forward_kinematics(local, sk.rest_local_rotations, offsets, *layout)
    for t in range(5):
        gt, pt = forward_kinematics(local[t], sk.rest_local_rotations, offsets[t], *layout)
        torch.testing.assert_close(g[t], gt, rtol=0, atol=1e-14)
        torch.testing.assert_close(p[t], pt, rtol=0, atol=1e-14)
    # the rest offsets for every frame reproduce the skeleton's own FK
    g0, p0 = forward_kinematics(local, sk.rest_local_rotations,
                                sk.rest_offsets.expand(5, -1, -1), *layout)
    torch.testing.assert_close(p0, sk(params).positions, rtol=0, atol=1e-14)


def test_float32_matches_float64(make_params, gen):
    sk32 = load_skeleton("kinepose19", dtype=torch.float32)
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    p = make_params(sk64, (32,), gen)
    torch.testing.assert_close(sk32(p.float()).positions.double(), sk64(p).positions,
                               atol=1e-5, rtol=0)
    # buffers follow the input dtype
    assert sk32(p).positions.dtype == torch.float64


def test_gradcheck_fk(skeleton, make_params, gen):
    params = make_params(skeleton, (1,), gen, margin=0.05).requires_grad_(True)

    def f(p):
        out = skeleton(p)
        return out.positions, out.global_rotations

    assert torch.autograd.gradcheck(f, (params,))
    local = skeleton.params_to_local_rotations(params.detach()).requires_grad_(True)
    root = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda r, t: skeleton.forward_kinematics(r, t), (local, root),
                                    fast_mode=True)


def test_rest_params_give_rest_pose(skeleton):
    p = skeleton.rest_params()
    assert p.shape == (skeleton.num_params,)
    assert bool((p >= skeleton.lower).all() and (p <= skeleton.upper).all())
    out = skeleton(p)
    # kinepose19: 0 is inside (or at the edge of) every ROM, so rest params are all zero
    assert bool((p == 0).all())
    torch.testing.assert_close(out.positions, skeleton.rest_positions)
    torch.testing.assert_close(out.global_rotations, skeleton.rest_rotations)
    cfg = load_skeleton_config("kinepose19")
    np.testing.assert_allclose(skeleton.rest_positions.numpy(),
                               [j.position for j in cfg.joints])
    np.testing.assert_allclose(skeleton.rest_rotations.numpy(),
                               np.transpose(np.array([j.axes for j in cfg.joints]), (0, 2, 1)))
    assert skeleton.rest_params((2, 3)).shape == (2, 3, skeleton.num_params)


def test_to_float64_moves_buffers():
    sk = load_skeleton("kinepose19", dtype=torch.float32)
    assert sk.rest_positions.dtype == torch.float32
    sk64 = sk.to(torch.float64)
    for name in ("rest_positions", "rest_rotations", "rest_local_rotations", "rest_offsets",
                 "lower", "upper", "fixed_values"):
        assert getattr(sk64, name).dtype == torch.float64, name
    assert sk64.param_index.dtype == torch.long and sk64.local_pairs.dtype == torch.long
    assert sk64.dof_mask.dtype == torch.bool
    out = sk64(sk64.rest_params())
    assert out.positions.dtype == torch.float64
    assert "rest_positions" in sk64.state_dict()


def test_shared_spine_dof(skeleton):
    lo, up = skeleton.index("SpineLow"), skeleton.index("SpineUp")
    spine = [i for i, n in enumerate(skeleton.param_names) if n.startswith("spine.")]
    assert len(spine) == 3 and skeleton.num_params == 28
    assert [len(skeleton.param_owners[i]) for i in spine] == [2, 2, 2]
    p = skeleton.rest_params().clone()
    p[spine] = torch.tensor([0.04, -0.03, 0.02], dtype=p.dtype)
    angles = skeleton.params_to_angles(p)
    torch.testing.assert_close(angles[lo], angles[up])
    torch.testing.assert_close(angles[lo], p[spine])
    out = skeleton(p)
    torch.testing.assert_close(out.local_rotations[lo], out.local_rotations[up])
    # both joints turn: the relative rotation Pelvis->SpineUp is twice SpineLow's reorientation
    r = out.local_rotations[lo]
    neck_dir = out.positions[skeleton.index("Neck")] - out.positions[up]
    rest_dir = skeleton.rest_positions[skeleton.index("Neck")] - skeleton.rest_positions[up]
    rl = skeleton.rest_rotations[lo]
    want = rl @ r @ rl.T @ rl @ r @ rl.T @ rest_dir  # same rest frames for SpineLow/SpineUp
    torch.testing.assert_close(neck_dir, want)
    # angles_to_params inverts params_to_angles
    torch.testing.assert_close(skeleton.angles_to_params(angles), p)


def test_clamp_params(skeleton):
    p = torch.full((skeleton.num_params,), 10.0, dtype=torch.float64)
    c = skeleton.clamp_params(p)
    torch.testing.assert_close(c[3:], skeleton.upper[3:])
    assert c[:3].tolist() == [10.0, 10.0, 10.0]  # root unbounded


def test_clamp_box_pure_function():
    from kinepose_torch.core.skeleton import clamp_box

    x = torch.tensor([[-5.0, 0.5, 5.0], [0.0, -2.0, 2.0]], dtype=torch.float64)
    lo = torch.tensor([-1.0, -float("inf"), 0.0])  # float32 bounds cast to x's dtype
    hi = torch.tensor([1.0, 1.0, float("inf")])
    out = clamp_box(x, lo, hi)
    assert out.dtype == torch.float64
    assert out.tolist() == [[-1.0, 0.5, 5.0], [0.0, -2.0, 2.0]]


def test_target_indices(skeleton, h36m_names):
    t = skeleton.target_indices(list(h36m_names))
    assert t.shape == (skeleton.num_joints,)
    assert t[skeleton.index("Pelvis")] == h36m_names.index("Hip")
    assert t[skeleton.index("SpineLow")] == -1
    with pytest.raises(ValueError, match="LWrist"):
        skeleton.target_indices([n for n in h36m_names if n != "LWrist"])


@pytest.mark.parametrize("bad", [(27,), (4, 29), (0,)], ids=str)
def test_bad_param_shape(skeleton, bad):
    with pytest.raises(ValueError, match="params"):
        skeleton(torch.zeros(bad, dtype=torch.float64))


@pytest.mark.parametrize("bad", [(19, 3), (18, 3, 3), (19, 3, 4), (3, 3)], ids=str)
def test_bad_local_rotation_shape(skeleton, bad):
    with pytest.raises(ValueError, match="local_rotations"):
        skeleton.forward_kinematics(torch.zeros(bad, dtype=torch.float64))


def test_bad_angles_shape_and_type(skeleton):
    with pytest.raises(ValueError, match="angles"):
        skeleton.angles_to_local_rotations(torch.zeros(18, 3))
    with pytest.raises(ValueError, match="angles"):
        skeleton.angles_to_params(torch.zeros(19, 2))
    with pytest.raises(ValueError, match="local_rotations"):
        skeleton.forward_kinematics(np.zeros((19, 3, 3)))


def test_bad_root_position_shape(skeleton):
    p = skeleton.rest_params((4,))
    with pytest.raises(ValueError, match="root_position"):
        skeleton(p, root_position=torch.zeros(4, 2, dtype=torch.float64))


def test_fk_vs_scipy_hypothesis(skeleton):
    """Random parameters anywhere in the ROM box (incl. its corners) agree with scipy FK."""
    hyp = pytest.importorskip("hypothesis")
    st = hyp.strategies
    lo = skeleton.lower.nan_to_num(neginf=-4.0).tolist()
    hi = skeleton.upper.nan_to_num(posinf=4.0).tolist()
    params_st = st.tuples(*[st.sampled_from([a, b]) | st.floats(a, b)
                            for a, b in zip(lo, hi, strict=True)])

    @hyp.settings(max_examples=10, deadline=None, derandomize=True, database=None)
    @hyp.given(params_st)
    def check(values):
        p = torch.tensor(values, dtype=torch.float64)
        out = skeleton(p)
        rot, pos = scipy_fk(skeleton.config, skeleton.params_to_angles(p).numpy())
        np.testing.assert_allclose(out.positions.numpy(), pos, atol=1e-12)
        np.testing.assert_allclose(out.global_rotations.numpy(), rot, atol=1e-12)

    check()


# --------------------------------------------------------------------------- torch.func / compile
def test_fk_vmap_matches_batched_call(skeleton, make_params, gen):
    """``torch.func.vmap`` over frames (and nested over sequences) gives the batched FK."""
    params = make_params(skeleton, (3, 4), gen)
    ref = skeleton(params)
    per_frame = torch.func.vmap(lambda p: skeleton(p).positions)
    torch.testing.assert_close(torch.func.vmap(per_frame)(params), ref.positions, rtol=0,
                               atol=1e-14)
    rot = torch.func.vmap(lambda p: skeleton(p).global_rotations)(params.reshape(12, -1))
    torch.testing.assert_close(rot, ref.global_rotations.reshape(12, -1, 3, 3), rtol=0,
                               atol=1e-14)
    # vmap of a per-frame gradient equals the batched backward pass
    grad = torch.func.vmap(torch.func.grad(lambda p: skeleton(p).positions[..., 2].sum()))(
        params.reshape(12, -1))
    p = params.reshape(12, -1).clone().requires_grad_(True)
    skeleton(p).positions[..., 2].sum().backward()
    torch.testing.assert_close(grad, p.grad, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_fk_torch_compile_matches_eager(skeleton, make_params, gen):
    """``torch.compile`` (aot_eager: traced forward and backward graphs, no code generation,
    so it stays fast) gives the eager FK and its gradient."""
    torch.compiler.reset()
    params = make_params(skeleton, (2, 5), gen).requires_grad_(True)
    ref = skeleton(params)
    (g_ref,) = torch.autograd.grad(ref.positions.square().sum(), params)
    fk = torch.compile(lambda p: skeleton(p).positions, backend="aot_eager")
    pos = fk(params)
    torch.testing.assert_close(pos, ref.positions, rtol=0, atol=1e-14)
    (g,) = torch.autograd.grad(pos.square().sum(), params)
    torch.testing.assert_close(g, g_ref, rtol=0, atol=1e-12)
