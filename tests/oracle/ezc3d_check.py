#!/usr/bin/env python3
"""ezc3d (PyPI) re-reads a C3D written back by anatomik (issue #16).

    ezc3d_check.py ORIGINAL.c3d WRITTEN.c3d EXPECTED.json

EXPECTED.json: {"angles": {label: [[x, y, z] or null, ...] per frame}, "tolerance": t,
"events": [[context, label, time], ...]}. Checks that ezc3d opens the written file; that
every original point's data (and the analog data) equal the original's exactly; that each
angle point is listed in POINT:ANGLES with POINT:ANGLE_UNITS, with its values within the
tolerance (missing = NaN in ezc3d); and that EVENT holds the events. Prints one JSON line.
"""
import json
import math
import sys

import ezc3d
import numpy as np

orig, written, expected = sys.argv[1], sys.argv[2], json.load(open(sys.argv[3]))
a, b = ezc3d.c3d(orig), ezc3d.c3d(written)
pa, pb = a["data"]["points"], b["data"]["points"]
n = pa.shape[1]
same_points = bool(np.array_equal(pa, pb[:, :n, :], equal_nan=True))
meta_a, meta_b = a["data"]["meta_points"], b["data"]["meta_points"]
same_residuals = bool(np.array_equal(meta_a["residuals"], meta_b["residuals"][:, :n, :], equal_nan=True))
same_analogs = bool(np.array_equal(a["data"]["analogs"], b["data"]["analogs"], equal_nan=True))
labels = b["parameters"]["POINT"]["LABELS"]["value"]
angles = b["parameters"]["POINT"]["ANGLES"]["value"]
unit = b["parameters"]["POINT"]["ANGLE_UNITS"]["value"]
worst, missing_ok = 0.0, True
for label, values in expected["angles"].items():
    assert label in angles, (label, angles)
    k = labels.index(label)
    for f, v in enumerate(values):
        got = pb[:3, k, f]
        if v is None:
            missing_ok &= bool(np.all(np.isnan(got)))
        else:
            worst = max(worst, float(np.max(np.abs(got - np.array(v)))))
ev = b["parameters"].get("EVENT", {})
events = []
if "TIMES" in ev:
    t = ev["TIMES"]["value"]
    for i in range(ev["USED"]["value"][0]):
        events.append([ev["CONTEXTS"]["value"][i], ev["LABELS"]["value"][i], float(t[0][i] * 60 + t[1][i])])
ev_ok = len(events) == len(expected["events"]) and all(
    x[0] == y[0] and x[1] == y[1] and abs(x[2] - y[2]) < 1e-5 for x, y in zip(events, expected["events"])
)
print(json.dumps({
    "ezc3d": ezc3d.__version__ if hasattr(ezc3d, "__version__") else "?",
    "points": [n, pb.shape[1]],
    "same_points": same_points,
    "same_residuals": same_residuals,
    "same_analogs": same_analogs,
    "angle_units": unit,
    "worst_angle": worst,
    "missing_ok": missing_ok,
    "events_ok": ev_ok,
}))
ok = same_points and same_residuals and same_analogs and missing_ok and ev_ok and worst <= expected["tolerance"]
sys.exit(0 if ok else 1)
