#!/usr/bin/env python3
"""Independent cross-check of a cams sequence: numpy on the parameters, pygltflib and
trimesh on the .glb. Usage:

    python3 tools/check_sequence.py result.glb params.npz params.json

Checks the .npz keys and shapes (hand_pose T x 48, hand_trans T x 3, obj_traj
T x parts x 6, keypoints T x 21 x 3, fps, part_names), that the .json holds the same
numbers, that the .glb has the hand, MANO-named joint and part nodes, one animation with
one key per frame whose rotation keys never flip sign from one key to the next (importers
that interpolate each number would spin there), and that its extras carry the same hand
parameters. With a fourth path, saves the .glb again there through pygltflib (which
drops empty lists), for cams to read back. Prints one JSON line; exits 1 on any mismatch.
"""
import json
import sys

import numpy as np
import pygltflib
import trimesh

JOINTS = ["wrist", "index1", "index2", "index3", "middle1", "middle2", "middle3", "little1",
          "little2", "little3", "ring1", "ring2", "ring3", "thumb1", "thumb2", "thumb3"]


def main():
    glb, npz, js = sys.argv[1:4]
    problems = []
    d = np.load(npz)
    t = d["hand_pose"].shape[0]
    names = [str(n) for n in d["part_names"]]
    p = len(names)
    want = {"hand_pose": (t, 48), "hand_trans": (t, 3), "obj_traj": (t, p, 6), "keypoints": (t, 21, 3), "fps": ()}
    for key, shape in want.items():
        if d[key].shape != shape:
            problems.append(f"npz {key}: shape {d[key].shape} != {shape}")
    j = json.load(open(js))
    for key in ["hand_pose", "hand_trans", "obj_traj", "keypoints"]:
        if not np.array_equal(np.array(j[key]), d[key]):
            problems.append(f"json {key} differs from npz")
    if j["part_names"] != names or j["fps"] != float(d["fps"]):
        problems.append("json part_names / fps differ from npz")

    g = pygltflib.GLTF2().load(glb)
    nodes = [n.name for n in g.nodes]
    for name in ["hand"] + JOINTS + names:
        if name not in nodes:
            problems.append(f"glb has no node `{name}`")
    if len(g.animations) != 1:
        problems.append(f"glb has {len(g.animations)} animations")
    else:
        counts = {g.accessors[s.input].count for s in g.animations[0].samplers}
        if counts != {t}:
            problems.append(f"animation key counts {counts} != {t} frames")
        blob = g.binary_blob()
        for channel in g.animations[0].channels:
            if channel.target.path != "rotation":
                continue
            acc = g.accessors[g.animations[0].samplers[channel.sampler].output]
            view = g.bufferViews[acc.bufferView]
            start = (view.byteOffset or 0) + (acc.byteOffset or 0)
            keys = np.frombuffer(blob, dtype="<f4", count=4 * acc.count, offset=start).reshape(-1, 4)
            flips = np.nonzero(np.sum(keys[1:] * keys[:-1], axis=1) < 0)[0]
            if len(flips):
                problems.append(f"node `{g.nodes[channel.target.node].name}`: rotation keys flip sign after {flips.tolist()}")
    cams = g.scenes[0].extras["cams"]
    params = np.array(cams["hand_params"]).reshape(-1, 51)
    if cams["frames"] != t or not np.array_equal(params[:, :48], d["hand_pose"]) \
            or not np.array_equal(params[:, 48:], d["hand_trans"]):
        problems.append("glb extras hand parameters differ from the npz")
    scene = trimesh.load(glb, force="scene")
    if len(scene.geometry) != p + 1:
        problems.append(f"trimesh sees {len(scene.geometry)} meshes, expected {p + 1}")
    if len(sys.argv) > 4:
        g.save(sys.argv[4])
    print(json.dumps({"frames": t, "parts": names, "nodes": len(nodes), "problems": problems}))
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
