"""Check a samples file against an independent pybullet model (not dvi.world).

    .venv/bin/python benchmarks/verify_samples.py data/samples.h5 [--rows 2000]

Loads the URDF afresh, sets each row's joints with plain pybullet calls, and compares
the catch point (link 11), the hand quaternion (link 8) and the collision flag (exact
getClosestPoints against a sphere of the file's obstacle radius).
"""

from __future__ import annotations

import argparse

import h5py
import numpy as np
import pybullet as p
import pybullet_data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("path")
    ap.add_argument("--rows", type=int, default=2000, help="rows checked (evenly spaced)")
    args = ap.parse_args()
    with h5py.File(args.path, "r") as f:
        data = f["samples"][()].astype(float)
        radius = float(f.attrs["obstacle_radius"])
    rows = data[np.linspace(0, len(data) - 1, min(args.rows, len(data))).astype(int)]
    cid = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=cid)
    ball = p.createMultiBody(
        0, p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=cid), physicsClientId=cid
    )
    ee_err, quat_err, agree = [], [], 0
    for row in rows:
        for j in range(7):
            p.resetJointState(robot, j, row[j], physicsClientId=cid)
        for j in (9, 10):
            p.resetJointState(robot, j, 0.04, physicsClientId=cid)
        ee = np.array(p.getLinkState(robot, 11, computeForwardKinematics=True, physicsClientId=cid)[4])
        quat = np.array(p.getLinkState(robot, 8, computeForwardKinematics=True, physicsClientId=cid)[5])
        ee_err.append(np.linalg.norm(ee - row[7:10]))
        quat_err.append(min(np.abs(quat - row[10:14]).max(), np.abs(quat + row[10:14]).max()))
        p.resetBasePositionAndOrientation(ball, row[14:17].tolist(), [0, 0, 0, 1], physicsClientId=cid)
        hit = any(c[8] < 0 for c in p.getClosestPoints(robot, ball, 0.0, physicsClientId=cid))
        agree += hit == bool(row[17])
    n = len(rows)
    print(f"rows checked: {n} of {len(data)}")
    print(f"catch point error: max {max(ee_err) * 1000:.4f} mm (target < 1 mm)")
    print(f"hand quaternion error: max {max(quat_err):.2e} (target < 1e-3)")
    print(f"collision flag agreement: {agree / n:.2%} (target >= 99%)")
    print(f"colliding fraction (whole file): {data[:, 17].mean():.3f} (target in [0.35, 0.65])")


if __name__ == "__main__":
    main()
