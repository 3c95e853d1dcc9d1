#!/usr/bin/env python3
"""Render a mesh file (.glb/.gltf/.obj) to a PNG with a tiny numpy z-buffer rasterizer.

An independent reader and renderer for the README's pictures: trimesh loads the file,
this script shades it (Lambert + ambient, per-vertex normals) from a few viewpoints and
writes one PNG with the views side by side. Usage:

    python3 tools/render_mesh.py hand.glb docs/hand-flat.png [--size 360] [--views palmar,side,dorsal]
"""
import argparse

import numpy as np
import trimesh
from PIL import Image, ImageDraw

VIEWS = {
    # (camera direction pointing from the object to the eye, up vector), MANO frame:
    # x toward the wrist, y out of the back of the hand, z toward the thumb.
    "dorsal": ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0)),
    "palmar": ((0.0, -1.0, 0.0), (-1.0, 0.0, 0.0)),
    "side": ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0)),
    "three-quarter": ((0.35, -0.75, 0.55), (-1.0, 0.0, 0.0)),
}


def load(path):
    scene = trimesh.load(path, force="scene")
    meshes = [g.copy().apply_transform(scene.graph.get(n)[0]) for n in scene.graph.nodes_geometry
              for g in [scene.geometry[scene.graph.get(n)[1]]]]
    return trimesh.util.concatenate(meshes)


def render(mesh, view, size, centre, radius):
    eye_dir, up = (np.array(v, dtype=float) for v in VIEWS[view])
    fwd = -eye_dir / np.linalg.norm(eye_dir)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    v = mesh.vertices - centre
    cam = np.stack([v @ right, v @ true_up, v @ fwd], axis=1)
    scale = size / (2.3 * radius)
    px = cam[:, 0] * scale + size / 2
    py = -cam[:, 1] * scale + size / 2
    depth = cam[:, 2]
    normals = mesh.vertex_normals
    light = -fwd + 0.4 * true_up + 0.3 * right
    light /= np.linalg.norm(light)
    shade = np.clip(normals @ light, 0.0, 1.0) * 0.75 + 0.25
    img = np.full((size, size, 3), 245.0)
    zbuf = np.full((size, size), np.inf)
    base = np.array([222.0, 172.0, 140.0])
    for tri in mesh.faces:
        xs, ys, zs = px[tri], py[tri], depth[tri]
        x0, x1 = int(max(np.floor(xs.min()), 0)), int(min(np.ceil(xs.max()), size - 1))
        y0, y1 = int(max(np.floor(ys.min()), 0)), int(min(np.ceil(ys.max()), size - 1))
        if x1 < x0 or y1 < y0:
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        (ax, bx, cx), (ay, by, cy) = xs, ys
        den = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
        if abs(den) < 1e-12:
            continue
        l0 = ((by - cy) * (gx - cx) + (cx - bx) * (gy - cy)) / den
        l1 = ((cy - ay) * (gx - cx) + (ax - cx) * (gy - cy)) / den
        l2 = 1 - l0 - l1
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        if not inside.any():
            continue
        z = l0 * zs[0] + l1 * zs[1] + l2 * zs[2]
        s = l0 * shade[tri[0]] + l1 * shade[tri[1]] + l2 * shade[tri[2]]
        sub = zbuf[y0:y1 + 1, x0:x1 + 1]
        win = inside & (z < sub)
        sub[win] = z[win]
        img[y0:y1 + 1, x0:x1 + 1][win] = base * s[win][:, None]
    return img.astype(np.uint8)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh")
    ap.add_argument("png")
    ap.add_argument("--size", type=int, default=360)
    ap.add_argument("--views", default="palmar,side,dorsal")
    ap.add_argument("--title", default="")
    args = ap.parse_args()
    mesh = load(args.mesh)
    centre = (mesh.bounds[0] + mesh.bounds[1]) / 2
    radius = np.linalg.norm(mesh.bounds[1] - mesh.bounds[0]) / 2
    views = args.views.split(",")
    tiles = [render(mesh, v, args.size, centre, radius) for v in views]
    out = Image.fromarray(np.concatenate(tiles, axis=1))
    draw = ImageDraw.Draw(out)
    for i, v in enumerate(views):
        draw.text((i * args.size + 8, 6), f"{args.title} {v}".strip(), fill=(60, 60, 60))
    out.save(args.png)


if __name__ == "__main__":
    main()
