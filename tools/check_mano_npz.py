#!/usr/bin/env python3
"""Independent cross-check of cams' hand against a MANO-layout .npz, in numpy.

Loads the .npz with numpy, checks its keys and shapes, re-implements MANO's forward
pass (Rodrigues, kinematic chain, pose blend shapes, linear blend skinning, wrist
translation) and compares it with the POSITION accessor of a .glb that `cams hand`
wrote for the same pose, parsed here from the raw GLB chunks. Usage:

    python3 tools/check_mano_npz.py model.npz pose.json hand.glb [--joints-json out.json]

Prints one JSON line and exits 1 on any mismatch.
"""
import json
import struct
import sys

import numpy as np

MANO_REST_JOINTS = np.array([
    [0.09567, 0.00638, 0.00619], [0.00757, 0.00118, 0.02687], [-0.02511, 0.00519, 0.02909],
    [-0.04726, 0.00389, 0.02898], [0.00101, 0.00490, 0.00283], [-0.03017, 0.00677, -0.00277],
    [-0.05308, 0.00551, -0.00671], [0.02688, -0.00356, -0.03702], [0.00987, -0.00350, -0.04952],
    [-0.00600, -0.00419, -0.05985], [0.01393, 0.00243, -0.02049], [-0.01438, 0.00449, -0.02559],
    [-0.03790, 0.00280, -0.03322], [0.07158, -0.00914, 0.03200], [0.05195, -0.00825, 0.05570],
    [0.02973, -0.01368, 0.07022],
])
PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]


def rodrigues(r):
    angle = np.linalg.norm(r)
    if angle < 1e-12:
        return np.eye(3)
    k = r / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def mano_forward(m, pose, wrist):
    v = m["v_template"]
    joints = m["J_regressor"] @ v
    rots = [rodrigues(pose[3 * k:3 * k + 3]) for k in range(16)]
    feat = np.concatenate([(rots[k] - np.eye(3)).ravel() for k in range(1, 16)])
    v = v + m["posedirs"] @ feat
    g = [None] * 16
    for k in range(16):
        local = np.eye(4)
        local[:3, :3] = rots[k]
        local[:3, 3] = joints[k] if PARENTS[k] < 0 else joints[k] - joints[PARENTS[k]]
        g[k] = local if PARENTS[k] < 0 else g[PARENTS[k]] @ local
    # Skinning matrices: G_k with the rest joint removed.
    a = np.stack([gk.copy() for gk in g])
    for k in range(16):
        a[k, :3, 3] -= a[k, :3, :3] @ joints[k]
    t = np.einsum("vk,kij->vij", m["weights"], a)
    posed = np.einsum("vij,vj->vi", t[:, :3, :3], v) + t[:, :3, 3]
    posed_joints = np.stack([gk[:3, 3] for gk in g])
    return posed - posed_joints[0] + wrist, posed_joints - posed_joints[0] + wrist


def glb_positions(path):
    data = open(path, "rb").read()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data), "bad GLB header"
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON"
    doc = json.loads(data[20:20 + jlen])
    off = 20 + jlen
    blen, btype = struct.unpack_from("<I4s", data, off)
    assert btype == b"BIN\0"
    binary = data[off + 8:off + 8 + blen]
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(binary, dtype="<f4", count=3 * acc["count"], offset=start).reshape(-1, 3)


def main():
    npz, pose_path, glb = sys.argv[1:4]
    m = dict(np.load(npz))
    shapes = {k: list(v.shape) for k, v in m.items()}
    nv = m["v_template"].shape[0]
    expect = {"v_template": [nv, 3], "shapedirs": [nv, 3, 10], "posedirs": [nv, 3, 135],
              "J_regressor": [16, nv], "weights": [nv, 16], "kintree_table": [2, 16]}
    problems = [f"{k}: {shapes.get(k)} != {s}" for k, s in expect.items() if shapes.get(k) != s]
    m["posedirs"] = m["posedirs"].reshape(nv * 3, 135)
    rest_joints = m["J_regressor"] @ m["v_template"]
    joint_err = float(np.abs(rest_joints - MANO_REST_JOINTS).max())
    if joint_err > 1e-9:
        problems.append(f"rest joints differ from MANO's by {joint_err}")
    if list(m["kintree_table"][0][1:]) != PARENTS[1:]:
        problems.append("kintree parents differ from MANO's")
    pose_file = json.load(open(pose_path))
    m["posedirs"] = m["posedirs"].reshape(nv, 3, 135)
    verts, _ = mano_forward(m, np.array(pose_file["pose"], float), np.array(pose_file["wrist"], float))
    cams = glb_positions(glb).astype(float)
    vert_err = float(np.abs(verts - cams).max()) if cams.shape == verts.shape else float("inf")
    if vert_err > 1e-6:
        problems.append(f"posed vertices differ by {vert_err} m")
    print(json.dumps({"vertices": nv, "rest_joint_error": joint_err, "vertex_error": vert_err,
                      "problems": problems}))
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
