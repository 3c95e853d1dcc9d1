#!/usr/bin/env python3
"""Independent cross-check of cams-geom's signed distances, by trimesh.

Loads an OBJ mesh (as written, no vertex merging) and a text file of query points (one
"x y z" per line), and prints trimesh.proximity.signed_distance for each point, one per
line. trimesh's convention is POSITIVE INSIDE (cams-geom's is negative inside). Usage:

    python3 tools/check_penetration.py mesh.obj points.txt

Needs numpy, trimesh and rtree (trimesh's closest-point and ray queries use it).
"""
import sys

import numpy as np
import trimesh


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    mesh = trimesh.load(sys.argv[1], file_type="obj", force="mesh", process=False)
    points = np.loadtxt(sys.argv[2], ndmin=2)
    distances = trimesh.proximity.signed_distance(mesh, points)
    np.savetxt(sys.stdout, distances, fmt="%.17g")


if __name__ == "__main__":
    main()
