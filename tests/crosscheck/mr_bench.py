#!/usr/bin/env python3
"""Times the real modern_robotics library on the same cases as benches/kinematics.rs.

    python3 -m venv /tmp/mr && /tmp/mr/bin/pip install modern-robotics==1.1.1 numpy
    /tmp/mr/bin/python tests/crosscheck/mr_bench.py ../shared/kinematics/vx300s_reference_public.json
Prints the median over repeats, per call, for FK, Jacobian and the small-noise IK cases.
"""
import json
import statistics
import sys
import time

import modern_robotics as mr
import numpy as np

ref = json.load(open(sys.argv[1]))
Slist = np.array(ref["robot"]["Slist"])
M = np.array(ref["robot"]["M"])
fk_q = [np.array(c["thetalist"]) for c in ref["fk_cases"]]
ik = [(np.array(c["T_target"]), np.array(c["thetalist0"])) for c in ref["ik_cases"] if c["noise"] == "small"]


def per_call(fn, items, repeats=15):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for it in items:
            fn(it)
        times.append((time.perf_counter() - t0) / len(items))
    return statistics.median(times)


fk = per_call(lambda q: mr.FKinSpace(M, Slist, q), fk_q)
jac = per_call(lambda q: mr.JacobianSpace(Slist, q), fk_q)
iks = per_call(lambda c: mr.IKinSpace(Slist, M, c[0], c[1], 0.01, 0.001), ik, repeats=7)
print(json.dumps({"fk_us": fk * 1e6, "jacobian_us": jac * 1e6, "ik_small_us": iks * 1e6, "ik_cases": len(ik)}))
