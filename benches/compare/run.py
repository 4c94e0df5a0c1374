#!/usr/bin/env python3
"""Side-by-side speed of anatomik, biorbd and OpenSim on the same models and trials.

Each case is run by each tool in turn (alternating, so that machine load hits all tools alike),
`--repeats` times, one thread each. For every tool the script records the solve's wall time
(frames/s, the tool's own solve only: anatomik's `seconds` from its summary, biorbd's
`InverseKinematics.solve`, OpenSim's `InverseKinematicsTool.run`), anatomik's whole-process
time as well, and the mean per-frame marker RMS each tool reaches. It prints the median and
range over repeats and the ratios.

Run through `benches/compare/run.sh`, which makes the venv (biorbd and opensim from PyPI).
This is a benchmark, not a test: CI does not run it. Figures go in docs/benchmarks.md.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# One thread each, for every library that might spawn more.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ[var] = "1"

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def data_root():
    return Path(os.environ.get("ANATOMIK_DATA", ROOT.parent / "shared" / "datasets"))


def anatomik(bin_path, args, out):
    """Runs `anatomik solve`; returns (solve frames/s, process frames/s, mean RMS mm, frames)."""
    cmd = [str(bin_path), "solve", *args, "--quiet", "--out", str(out)]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, encoding="utf-8", errors="replace")
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr}")
    summary = next(Path(out).glob("*_summary.json"))
    s = json.loads(summary.read_text(encoding="utf-8"))
    frames = s["frames"]
    return frames / s["seconds"], frames / wall, s["mean_rms_mm"], frames


def c3d_markers(c3d_path, names, frames=None):
    """(3, markers, frames) in metres, NaN where missing, in `names` order."""
    import ezc3d

    c = ezc3d.c3d(str(c3d_path))
    labels = [l.strip() for l in c["parameters"]["POINT"]["LABELS"]["value"]]
    units = c["parameters"]["POINT"]["UNITS"]["value"][0].strip().lower()
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}.get(units, 1e-3)
    pts = c["data"]["points"][:3] * scale
    if frames is not None:
        pts = pts[:, :, frames[0] : frames[1]]
    out = np.full((3, len(names), pts.shape[2]), np.nan)
    for k, n in enumerate(names):
        if n in labels:
            out[:, k, :] = pts[:, labels.index(n), :]
    # ezc3d gives NaN for invalid samples already; biorbd's IK drops NaN markers per frame.
    return out


def biorbd_ik(model_path, c3d_path, frames):
    """biorbd's `InverseKinematics(...).solve("lm")`; returns (frames/s, mean RMS mm, frames)."""
    import biorbd

    m = biorbd.Model(str(model_path))
    names = [n.to_string() for n in m.markerNames()]
    xp = c3d_markers(c3d_path, names, frames)
    ik = biorbd.InverseKinematics(m, xp)
    t0 = time.perf_counter()
    q = ik.solve("lm")
    dt = time.perf_counter() - t0
    n = xp.shape[2]
    rms = []
    for f in range(n):
        model = np.array([mk.to_array() for mk in m.markers(q[:, f])]).T
        e = np.linalg.norm(model - xp[:, :, f], axis=0)
        e = e[np.isfinite(e)]
        rms.append(np.sqrt(np.mean(e**2)))
    return n / dt, 1e3 * float(np.mean(rms)), n


def opensim_ik(model_path, setup_path, trc_path, out):
    """OpenSim's InverseKinematicsTool; returns (frames/s, mean RMS mm, frames)."""
    import opensim as osim

    osim.Logger.setLevelString("error")
    model = osim.Model(str(model_path))
    tool = osim.InverseKinematicsTool(str(setup_path))
    tool.setModel(model)
    tool.setMarkerDataFileName(str(trc_path))
    tool.setResultsDir(str(out))
    tool.setOutputMotionFileName(str(Path(out) / "ik.mot"))
    tool.set_report_errors(True)
    t0 = time.perf_counter()
    tool.run()
    dt = time.perf_counter() - t0
    errors = sorted(Path(out).glob("*_ik_marker_errors.sto"))
    table = osim.TimeSeriesTable(str(errors[0]))
    col = table.getDependentColumn("marker_error_RMS").to_numpy()
    return len(col) / dt, 1e3 * float(np.mean(col)), len(col)


def cases(data):
    b = data / "biorbd"
    o = data / "opensim_gait2354"
    return {
        "leg": {
            "what": "leg_with_ghost_parents.bioMod (10 DOF) + right_hip.c3d frames 0-599",
            "anatomik": [str(b / "right_hip.c3d"), "--model", str(b / "leg_with_ghost_parents.bioMod"), "--to", "5.99"],
            "other": ("biorbd lm", lambda out: biorbd_ik(b / "leg_with_ghost_parents.bioMod", b / "right_hip.c3d", (0, 600))),
        },
        "walker": {
            "what": "walker_fixed_nomesh.bioMod (34 DOF) + walker_gait_synth100.c3d",
            "anatomik": [str(b / "walker_gait_synth100.c3d"), "--model", str(b / "walker_fixed_nomesh.bioMod")],
            "other": ("biorbd lm", lambda out: biorbd_ik(b / "walker_fixed_nomesh.bioMod", b / "walker_gait_synth100.c3d", None)),
        },
        "subject01": {
            "what": "subject01_simbody.osim + subject01_Setup_IK.xml + subject01_walk1.trc (0.4-1.6 s)",
            "anatomik": [str(o / "subject01_walk1.trc"), "--model", str(o / "subject01_simbody.osim"), "--setup", str(o / "subject01_Setup_IK.xml")],
            "other": ("OpenSim 4.6 IK", lambda out: opensim_ik(o / "subject01_simbody.osim", o / "subject01_Setup_IK.xml", o / "subject01_walk1.trc", out)),
        },
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bin", default=str(ROOT / "target" / "release" / "anatomik"))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--cases", default="leg,walker,subject01")
    p.add_argument("--json", help="write the raw figures here")
    a = p.parse_args()
    data = data_root()
    all_cases = cases(data)
    results = {}
    for name in a.cases.split(","):
        c = all_cases[name]
        tool, run_other = c["other"]
        rows = {"anatomik solve": [], "anatomik process": [], tool: []}
        rms = {"anatomik": None, tool: None}
        for _ in range(a.repeats):
            with tempfile.TemporaryDirectory() as d:
                fps, pfps, r, frames = anatomik(a.bin, c["anatomik"], d)
                rows["anatomik solve"].append(fps)
                rows["anatomik process"].append(pfps)
                rms["anatomik"] = r
            with tempfile.TemporaryDirectory() as d:
                fps, r, frames_other = run_other(d)
                rows[tool].append(fps)
                rms[tool] = r
        med = {k: statistics.median(v) for k, v in rows.items()}
        results[name] = {"what": c["what"], "frames": frames, "fps": rows, "rms_mm": rms}
        print(f"\n{name}: {c['what']} ({frames} frames, {a.repeats} repeats, alternating, 1 thread)")
        for k, v in rows.items():
            print(f"  {k:<18} median {med[k]:>10.0f} frames/s  (range {min(v):.0f}-{max(v):.0f})")
        print(f"  mean RMS: anatomik {rms['anatomik']:.2f} mm, {tool} {rms[tool]:.2f} mm")
        ratios = [x / y for x, y in zip(rows["anatomik solve"], rows[tool])]
        print(
            f"  ratio anatomik solve / {tool}: median {statistics.median(ratios):.0f}x "
            f"(range {min(ratios):.0f}-{max(ratios):.0f}x); whole process "
            f"{med['anatomik process'] / med[tool]:.0f}x"
        )
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=2), encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
