#!/usr/bin/env python3
"""OpenSim 4.6 (PyPI `opensim`) as an oracle for anatomik's coupled models (issue #16).

Run by `tests/opensim_oracle.rs`, which skips with a notice when `import opensim` fails (and
fails under CI=true, where `.ci/run` installs the package in a venv). Every subcommand reads
and writes plain files; nothing here knows anatomik.

  fk MODEL POSES.json OUT.json        OpenSim's forward kinematics at each pose
  synth MODEL FRAMES RATE OUT.trc OUT.mot SEED
                                      a noise-free trial made with OpenSim's FK
  couple-gait2354 SRC.osim OUT.osim   gait2354 with the knee translations and a knee
                                      rotation moved into CoordinateCouplerConstraints
  ik MODEL SETUP.xml TRC OUT.mot [ACCURACY]
                                      OpenSim's InverseKinematicsTool on a trial, with the
                                      setup's tasks and constraint_weight Inf (couplers exact);
                                      ACCURACY overrides the setup's
  setup SETUP.xml OUT.json            how OpenSim reads an IK setup (2.x IKTool included)

Poses and outputs use OpenSim's internal units (radians, metres). A coupled (dependent)
coordinate is set to `scale_factor * f(independent)` with OpenSim's own Function evaluation,
so the pose satisfies every CoordinateCouplerConstraint exactly (model.assemble would leave an
error of ~1e-10).
"""

import json
import math
import random
import sys
import xml.etree.ElementTree as ET

import opensim as osim


def load(path):
    model = osim.Model(path)
    state = model.initSystem()
    return model, state


def couplers(model):
    """(dependent, independent, function, scale) of every enforced one-coordinate coupler."""
    out = []
    cs = model.getConstraintSet()
    for i in range(cs.getSize()):
        c = osim.CoordinateCouplerConstraint.safeDownCast(cs.get(i))
        if c is None or not c.get_isEnforced():
            continue
        names = c.getIndependentCoordinateNames()
        if names.getSize() != 1:
            continue
        scale = osim.PropertyHelper.getValueDouble(c.getPropertyByName("scale_factor"))
        out.append((c.getDependentCoordinateName(), names.get(0), c.getFunction(), scale))
    return out


def set_pose(model, state, pose):
    """Sets the primary coordinates of `pose` (name → value), then every dependent one."""
    cs = model.getCoordinateSet()
    for name, value in pose.items():
        cs.get(name).setValue(state, float(value), False)
    deps = couplers(model)
    # Chains: repeat until the dependents stop changing (a chain of n needs n passes).
    for _ in range(len(deps) + 1):
        for dep, ind, f, scale in deps:
            x = osim.Vector(1, cs.get(ind).getValue(state))
            cs.get(dep).setValue(state, scale * f.calcValue(x), False)
    model.realizePosition(state)


def snapshot(model, state):
    bodies = {}
    bs = model.getBodySet()
    for i in range(bs.getSize()):
        b = bs.get(i)
        x = b.getTransformInGround(state)
        r = x.R()
        p = x.p()
        bodies[b.getName()] = {
            "p": [p.get(k) for k in range(3)],
            "R": [[r.get(i, j) for j in range(3)] for i in range(3)],
        }
    markers = {}
    ms = model.getMarkerSet()
    for i in range(ms.getSize()):
        m = ms.get(i)
        v = m.getLocationInGround(state)
        markers[m.getName()] = [v.get(k) for k in range(3)]
    cs = model.getCoordinateSet()
    coords = {cs.get(i).getName(): cs.get(i).getValue(state) for i in range(cs.getSize())}
    return {"bodies": bodies, "markers": markers, "coordinates": coords}


def cmd_fk(model_path, poses_path, out_path):
    model, state = load(model_path)
    poses = json.load(open(poses_path))
    out = []
    for pose in poses:
        set_pose(model, state, pose)
        out.append(snapshot(model, state))
    json.dump({"opensim": osim.__version__, "poses": out}, open(out_path, "w"))


def primary_coordinates(model):
    """The unlocked coordinates that no coupler makes dependent."""
    dependents = {d for d, _, _, _ in couplers(model)}
    cs = model.getCoordinateSet()
    out = []
    for i in range(cs.getSize()):
        c = cs.get(i)
        if c.getName() in dependents or c.get_locked():
            continue
        out.append(c)
    return out


def cmd_synth(model_path, frames, rate, trc_path, mot_path, seed):
    """Each free coordinate follows a smooth curve inside its range: the middle of the
    central 60 % of the range (the pelvis translations: a 1 m walk along X at 0.94 m height),
    plus a sinusoid of a random phase and frequency (0.5-1.5 Hz) and an amplitude of at most
    25° (5 cm) and 25 % of the range."""
    model, state = load(model_path)
    rng = random.Random(int(seed))
    frames, rate = int(frames), float(rate)
    curves = []
    for c in primary_coordinates(model):
        lo, hi = c.getRangeMin(), c.getRangeMax()
        rotational = c.getMotionType() == osim.Coordinate.Rotational
        name = c.getName()
        if name == "pelvis_tx":
            base, amp, slope = 0.0, 0.0, 1.0 / (frames / rate)
        elif name == "pelvis_ty":
            base, amp, slope = c.getDefaultValue(), 0.02, 0.0
        elif name == "pelvis_tz":
            base, amp, slope = 0.0, 0.03, 0.0
        else:
            base = lo + 0.5 * (hi - lo)
            amp = min(math.radians(25.0) if rotational else 0.05, 0.25 * (hi - lo))
            slope = 0.0
        freq = rng.uniform(0.5, 1.5)
        phase = rng.uniform(0.0, 2.0 * math.pi)
        curves.append((name, base, amp, slope, freq, phase))
    ms = model.getMarkerSet()
    names = [ms.get(i).getName() for i in range(ms.getSize())]
    rows, qrows = [], []
    for k in range(frames):
        t = k / rate
        pose = {n: b + a * math.sin(2 * math.pi * f * t + p) + s * t for n, b, a, s, f, p in curves}
        set_pose(model, state, pose)
        snap = snapshot(model, state)
        rows.append((t, [snap["markers"][n] for n in names]))
        qrows.append((t, snap["coordinates"]))
    with open(trc_path, "w") as f:
        f.write("PathFileType\t4\t(X/Y/Z)\t%s\n" % trc_path.split("/")[-1])
        f.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n")
        f.write("%g\t%g\t%d\t%d\tm\t%g\t1\t%d\n" % (rate, rate, frames, len(names), rate, frames))
        f.write("Frame#\tTime\t" + "\t\t\t".join(names) + "\n")
        f.write("\t\t" + "\t".join("X%d\tY%d\tZ%d" % (i + 1, i + 1, i + 1) for i in range(len(names))) + "\n")
        f.write("\n")
        for k, (t, pts) in enumerate(rows):
            f.write("%d\t%.6f\t" % (k + 1, t) + "\t".join("%.12f\t%.12f\t%.12f" % tuple(p) for p in pts) + "\n")
    cnames = list(qrows[0][1].keys())
    with open(mot_path, "w") as f:
        f.write("truth\nversion=1\nnRows=%d\nnColumns=%d\ninDegrees=no\nendheader\n" % (frames, len(cnames) + 1))
        f.write("time\t" + "\t".join(cnames) + "\n")
        for t, q in qrows:
            f.write("%.6f\t" % t + "\t".join("%.15g" % q[n] for n in cnames) + "\n")


def cmd_couple_gait2354(src, out):
    """gait2354 with couplers on a translation and a rotation, on both knees:

    - the knee's translation1 and translation2 (SimmSplines of knee_angle) become identity
      functions of new translational coordinates knee_tx_S, knee_ty_S, which
      CoordinateCouplerConstraints tie to knee_angle_S through the original splines;
    - the knee's rotation3 (a constant 0 about X in gait2354) becomes an identity function of a
      new rotational coordinate knee_add_S, tied to knee_angle_S by a LinearFunction
      (−0.05 rad per rad: 5.7° of knee adduction at 114° of flexion) with scale_factor 1.
    """
    tree = ET.parse(src)
    root = tree.getroot()
    model = root.find("Model")
    cset = model.find("ConstraintSet")
    if cset is None:
        cset = ET.SubElement(model, "ConstraintSet", {"name": "constraintset"})
    objs = cset.find("objects")
    if objs is None:
        objs = ET.SubElement(cset, "objects")
    for side in "rl":
        joint = None
        for j in model.iter("CustomJoint"):
            if j.get("name") == "knee_" + side:
                joint = j
        assert joint is not None, "knee_" + side
        coords = joint.find("coordinates")
        angle = "knee_angle_" + side
        for axis_name, new, kind in [
            ("translation1", "knee_tx_" + side, "translational"),
            ("translation2", "knee_ty_" + side, "translational"),
            ("rotation3", "knee_add_" + side, "rotational"),
        ]:
            axis = [a for a in joint.iter("TransformAxis") if a.get("name") == axis_name][0]
            fn = [e for e in axis if e.tag not in ("coordinates", "axis")][0]
            if kind == "translational":
                coupling = fn  # the original SimmSpline of knee_angle
            else:
                coupling = ET.fromstring("<LinearFunction><coefficients> -0.05 0</coefficients></LinearFunction>")
            axis.remove(fn)
            ET.SubElement(axis, "LinearFunction", {"name": "function"}).append(
                ET.fromstring("<coefficients> 1 0</coefficients>"))
            axis.find("coordinates").text = new
            c = ET.SubElement(coords, "Coordinate", {"name": new})
            ET.SubElement(c, "default_value").text = "0"
            ET.SubElement(c, "range").text = "-1 1"
            ET.SubElement(c, "clamped").text = "false"
            ET.SubElement(c, "locked").text = "false"
            con = ET.SubElement(objs, "CoordinateCouplerConstraint", {"name": new + "_con"})
            ET.SubElement(con, "isEnforced").text = "true"
            f = ET.SubElement(con, "coupled_coordinates_function")
            coupling.attrib.pop("name", None)
            f.append(coupling)
            ET.SubElement(con, "independent_coordinate_names").text = angle
            ET.SubElement(con, "dependent_coordinate_name").text = new
            ET.SubElement(con, "scale_factor").text = "1"
    tree.write(out)
    # OpenSim must accept it, and at a flexed pose the couplers must hold.
    m, s = load(out)
    set_pose(m, s, {"knee_angle_r": -1.0})
    assert abs(m.getCoordinateSet().get("knee_add_r").getValue(s) - 0.05) < 1e-12


def cmd_ik(model_path, setup_path, trc_path, out_path, accuracy=None):
    tool = osim.InverseKinematicsTool(setup_path)
    if accuracy is not None:
        tool.set_accuracy(float(accuracy))
    tool.set_model_file(model_path)
    tool.set_marker_file(trc_path)
    tool.set_output_motion_file(out_path)
    tool.set_constraint_weight(math.inf)
    tool.set_report_errors(False)
    tool.setResultsDir("")
    if not tool.run():
        sys.exit("OpenSim IK failed")


def cmd_setup(setup_path, out_path):
    tool = osim.InverseKinematicsTool(setup_path)
    tr = tool.getPropertyByName("time_range")
    tasks = tool.getIKTaskSet()
    out = {
        "name": tool.getName(),
        "model_file": tool.get_model_file() if hasattr(tool, "get_model_file") else tool.getPropertyByName("model_file").toString(),
        "marker_file": tool.get_marker_file(),
        "coordinate_file": tool.get_coordinate_file(),
        "output_motion_file": tool.get_output_motion_file(),
        "time_range": [osim.PropertyHelper.getValueDouble(tr, 0), osim.PropertyHelper.getValueDouble(tr, 1)],
        "accuracy": tool.get_accuracy(),
        "constraint_weight": tool.get_constraint_weight(),
        "tasks": [
            {
                "kind": tasks.get(i).getConcreteClassName(),
                "name": tasks.get(i).getName(),
                "apply": tasks.get(i).getApply(),
                "weight": tasks.get(i).getWeight(),
            }
            for i in range(tasks.getSize())
        ],
    }
    json.dump(out, open(out_path, "w"))


if __name__ == "__main__":
    cmds = {
        "fk": cmd_fk,
        "synth": cmd_synth,
        "couple-gait2354": cmd_couple_gait2354,
        "ik": cmd_ik,
        "setup": cmd_setup,
    }
    if len(sys.argv) < 2 or sys.argv[1] not in cmds:
        sys.exit(__doc__)
    cmds[sys.argv[1]](*sys.argv[2:])
