#!/usr/bin/env python3
"""Cross-check `qpstack kinematics` against Pinocchio (PyPI `pin`) on URDF files.

Usage: python3 scripts/crosscheck_pinocchio.py [--qpstack BIN] [--configs N] URDF [URDF ...]

For each URDF and N seeded random configurations, runs `qpstack kinematics --urdf`
and compares every link's world pose and its frame-origin, world-aligned
Jacobian (Pinocchio's LOCAL_WORLD_ALIGNED) with Pinocchio's. Prints the largest
absolute difference per robot. Optional developer tool: the test suite does not
need Python or Pinocchio.
"""
import argparse, json, subprocess, sys, tempfile
import xml.etree.ElementTree as ET
import numpy as np
import pinocchio as pin

def check(bin_path, urdf, configs):
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    rng = np.random.default_rng(0)
    worst = 0.0
    # Mimic joints are built as independent joints here: set them from their leader.
    mimics = {}
    for j in ET.parse(urdf).getroot().iter("joint"):
        m = j.find("mimic")
        if m is not None:
            mimics[j.get("name")] = (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
    for _ in range(configs):
        q = pin.neutral(model)
        values = {}
        for jid in range(1, model.njoints):
            j = model.joints[jid]
            name = model.names[jid]
            lo = model.lowerPositionLimit[j.idx_q] if j.nq == 1 else -3.0
            hi = model.upperPositionLimit[j.idx_q] if j.nq == 1 else 3.0
            lo, hi = max(lo, -3.0), min(hi, 3.0)
            v = float(rng.uniform(lo, hi)) if hi > lo else 0.0
            if name in mimics:
                continue
            if j.nq == 1:
                q[j.idx_q] = v
            elif j.nq == 2:  # unbounded revolute: (cos, sin)
                q[j.idx_q:j.idx_q + 2] = [np.cos(v), np.sin(v)]
            else:
                continue
            values[name] = v
        for name, (leader, mult, off) in mimics.items():
            if not model.existJointName(name):
                continue
            j = model.joints[model.getJointId(name)]
            q[j.idx_q] = mult * values.get(leader, 0.0) + off
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump(values, f)
        out = subprocess.run([bin_path, "kinematics", "--urdf", urdf, "--config", f.name],
                             capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"{urdf}: qpstack failed: {out.stderr}")
        report = json.loads(out.stdout)
        pin.forwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        # Column map: qpstack joint name -> Pinocchio velocity index.
        cols = [model.joints[model.getJointId(n)].idx_v for n in report["joints"]]
        names = list(report["joints"])
        for fid, frame in enumerate(model.frames):
            if frame.type != pin.FrameType.BODY or frame.name not in report["frames"]:
                continue
            ours = report["frames"][frame.name]
            m = data.oMf[fid]
            worst = max(worst, np.abs(np.array(ours["position"]) - m.translation).max(),
                        np.abs(np.array(ours["rotation"]) - m.rotation).max())
            full = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            jac = full[:, cols].copy()
            # A mimic joint's column adds, scaled, to its leader's.
            for name, (leader, mult, _) in mimics.items():
                if leader in names and model.existJointName(name):
                    jac[:, names.index(leader)] += mult * full[:, model.joints[model.getJointId(name)].idx_v]
            worst = max(worst, np.abs(np.array(ours["jacobian"]) - jac).max())
    return worst

def main():
    p = argparse.ArgumentParser()
    p.add_argument("--qpstack", default="target/release/qpstack")
    p.add_argument("--configs", type=int, default=20)
    p.add_argument("urdfs", nargs="+")
    a = p.parse_args()
    for u in a.urdfs:
        print(f"{check(a.qpstack, u, a.configs):.3e}  {u}")

if __name__ == "__main__":
    main()
