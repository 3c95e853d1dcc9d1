#!/usr/bin/env python3
"""Independent cross-check of cams dataset demonstrations with numpy alone. Usage:

    python3 tools/check_dataset.py demo_000000.npz [more.npz ...]

Checks every documented key's shape and dtype against the frame, part and stage counts,
that part poses are unit quaternions, that contact rows with their flag set carry unit
NPCS normals, that point clouds lie in the NPCS unit box with unit normals, that each
part's vertices fill its NPCS box (points are normalised by it) and that `control`
puts the frame-0 wrist back where `hand_trans` has it. Prints one JSON line per file;
exits 1 on any mismatch.
"""
import json
import sys

import numpy as np


def quat_rotate(q, v):
    x, y, z, w = q
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def check(path):
    d = np.load(path)
    t = d["hand_pose"].shape[0]
    p = len(d["part_names"])
    s = len(d["stage_end_frames"])
    expect = {
        "hand_pose": (t, 48), "hand_trans": (t, 3), "keypoints": (t, 21, 3),
        "part_poses": (t, p, 7), "joint_values": (t, p - 1), "contacts": (s, p, 5, 7),
        "control": (p, 51), "joint_parent_child": (p - 1, 2), "joint_rest": (p - 1, 7),
    }
    for key, shape in expect.items():
        assert d[key].shape == shape, (key, d[key].shape, shape)
    for key in ["category", "style", "fps", "penetration_percent", "contact_movement", "articulation"]:
        assert d[key].shape == (), key
    assert d["instance_seed"].dtype == np.uint64
    assert np.allclose(np.linalg.norm(d["part_poses"][..., 3:], axis=-1), 1.0)
    rows = d["contacts"].reshape(-1, 7)
    flagged = rows[rows[:, 0] > 0.5]
    assert np.allclose(np.linalg.norm(flagged[:, 4:], axis=-1), 1.0)
    assert np.all(rows[rows[:, 0] <= 0.5] == 0.0)
    for k in range(s):
        times = d[f"stage{k}_times"]
        assert d[f"stage{k}_states"].shape == (len(times), p, 5, 32)
        assert np.all(np.diff(times) > 0) and times[0] >= 0 and times[-1] <= 1
    for k in range(p):
        pts = d[f"part{k}_points"]
        assert pts.shape[1] == 6 and np.all(pts[:, :3] >= -1e-9) and np.all(pts[:, :3] <= 1 + 1e-9)
        assert np.allclose(np.linalg.norm(pts[:, 3:], axis=-1), 1.0)
        v = d[f"part{k}_vertices"]
        assert d[f"part{k}_triangles"].max() < len(v)
        # Vertices span the box the points were normalised by, so the points' extremes
        # reach (nearly) 0 and 1 on each axis only if they cover the whole part.
        assert np.all(pts[:, :3].min(axis=0) < 0.1) and np.all(pts[:, :3].max(axis=0) > 0.9)
    # control: the frame-0 wrist in each part's frame; back to the world it is hand_trans[0].
    for k in range(p):
        pose = d["part_poses"][0, k]
        wrist = pose[:3] + quat_rotate(pose[3:], d["control"][k, 48:])
        assert np.allclose(wrist, d["hand_trans"][0], atol=1e-12), (wrist, d["hand_trans"][0])
    return {"file": path, "frames": t, "parts": p, "stages": s, "ok": True}


def main():
    for path in sys.argv[1:]:
        try:
            print(json.dumps(check(path)))
        except AssertionError as e:
            print(json.dumps({"file": path, "ok": False, "error": repr(e)}))
            sys.exit(1)


if __name__ == "__main__":
    main()
