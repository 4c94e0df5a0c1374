//! Issue #16: OpenSim `CoordinateCouplerConstraint`s become coupled (dependent) coordinates:
//! the dependent coordinate leaves `q`, the motions it drives become secondary motions of the
//! independent one (laws composed), and it is reported with the secondary values. Model-level
//! checks without OpenSim; the comparison with OpenSim itself is `opensim_oracle`.

use anatomik::io::osim::{OsimError, parse_osim};
use anatomik::kinematics::{forward_kinematics, secondary_values};
use anatomik::model::{Figure, ModelError, ModelFile};

/// A two-body model: a hinge `q` on `thigh`, and `shank` on a CustomJoint whose rotation1 is
/// a function of `dep` and whose translation1 is the identity of `slide`; couplers make `dep`
/// and `slide` functions of `q`. `CONSTRAINTS` is spliced into the ConstraintSet.
const MODEL: &str = r#"<OpenSimDocument Version="40000"><Model name="coupled">
  <BodySet><objects><Body name="thigh"/><Body name="shank"/></objects></BodySet>
  <JointSet><objects>
    <PinJoint name="hip">
      <socket_parent_frame>/ground</socket_parent_frame><socket_child_frame>/bodyset/thigh</socket_child_frame>
      <coordinates><Coordinate name="q"><range>-2 2</range></Coordinate></coordinates>
    </PinJoint>
    <CustomJoint name="knee">
      <socket_parent_frame>/bodyset/thigh</socket_parent_frame><socket_child_frame>/bodyset/shank</socket_child_frame>
      <coordinates>
        <Coordinate name="dep"><range>-9 9</range></Coordinate>
        <Coordinate name="slide"><range>-1 1</range></Coordinate>
      </coordinates>
      <SpatialTransform>
        <TransformAxis name="rotation1"><coordinates>dep</coordinates><axis>0 0 1</axis>
          <PolynomialFunction name="function"><coefficients>0.5 1 0</coefficients></PolynomialFunction></TransformAxis>
        <TransformAxis name="translation1"><coordinates>slide</coordinates><axis>1 0 0</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
        <TransformAxis name="translation2"><coordinates></coordinates><axis>0 1 0</axis>
          <Constant name="function"><value>-0.4</value></Constant></TransformAxis>
      </SpatialTransform>
    </CustomJoint>
  </objects></JointSet>
  <ConstraintSet><objects>CONSTRAINTS</objects></ConstraintSet>
  <MarkerSet><objects>
    <Marker name="toe"><socket_parent_frame>/bodyset/shank</socket_parent_frame><location>0.1 -0.3 0.05</location></Marker>
  </objects></MarkerSet>
</Model></OpenSimDocument>"#;

fn coupler(name: &str, dep: &str, ind: &str, function: &str, scale: f64) -> String {
    format!(
        "<CoordinateCouplerConstraint name=\"{name}\"><isEnforced>true</isEnforced>\
         <coupled_coordinates_function>{function}</coupled_coordinates_function>\
         <independent_coordinate_names>{ind}</independent_coordinate_names>\
         <dependent_coordinate_name>{dep}</dependent_coordinate_name>\
         <scale_factor>{scale}</scale_factor></CoordinateCouplerConstraint>"
    )
}

const LINEAR: &str = "<LinearFunction><coefficients>0.7 0.1</coefficients></LinearFunction>";
const SPLINE: &str = "<SimmSpline><x>-2 -1 0 1 2</x><y>0.02 0.01 0 0.015 0.03</y></SimmSpline>";

fn build(constraints: &str) -> Result<(Figure, anatomik::io::ImportReport), OsimError> {
    let text = MODEL.replace("CONSTRAINTS", constraints);
    let (file, report) = parse_osim(&text, "coupled.osim")?;
    let (fig, _) = file.build("coupled.osim").unwrap_or_else(|e| panic!("{e}"));
    Ok((fig, report))
}

fn both() -> String {
    coupler("c1", "dep", "q", LINEAR, 2.0) + &coupler("c2", "slide", "q", SPLINE, 1.0)
}

#[test]
fn issue_0016_couplers_leave_q_and_drive_secondary_motions() {
    let (fig, report) = build(&both()).unwrap();
    assert!(report.is_exact(), "{:#?}", report.unsupported);
    let names: Vec<&str> = fig.coordinates().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        ["q"],
        "only the independent coordinate is solved for"
    );
    let deps: Vec<&str> = fig.dependents().iter().map(|d| d.name.as_str()).collect();
    assert_eq!(deps, ["dep", "slide"]);
    let err = fig.coordinate_id("dep").unwrap_err().to_string();
    assert!(err.contains("coupled coordinate, a function of q"), "{err}");

    // dep = 2 (0.7 q + 0.1); the knee angle = 0.5 dep² + dep; the slide = spline(q).
    let q = 0.8;
    let mut data = fig.data();
    forward_kinematics(&fig, &mut data, &[q]);
    let dep = 2.0 * (0.7 * q + 0.1);
    let spline = anatomik::model::CubicSpline::new(
        anatomik::model::SplineKind::Fmm,
        vec![-2.0, -1.0, 0.0, 1.0, 2.0],
        vec![0.02, 0.01, 0.0, 0.015, 0.03],
    )
    .unwrap();
    let slide = spline.eval(q).0;
    let sec = secondary_values(&fig, &data);
    let get = |n: &str| sec.iter().find(|s| s.name == n).map(|s| s.value);
    assert!((get("dep").unwrap() - dep).abs() < 1e-15);
    // `slide` drives translation1 directly: reported once, as that motion.
    assert_eq!(sec.iter().filter(|s| s.name == "slide").count(), 1);
    assert!((get("slide").unwrap() - slide).abs() < 1e-15);
    assert!((get("knee_rotation1").unwrap() - (0.5 * dep * dep + dep)).abs() < 1e-14);

    // The toe by hand: hip Rz(q) · Trans(slide, −0.4, 0) · Rz(angle) · toe offset.
    let angle = 0.5 * dep * dep + dep;
    let rz = |a: f64| nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), a);
    let toe = rz(q)
        * (nalgebra::Vector3::new(slide, -0.4, 0.0)
            + rz(angle) * nalgebra::Vector3::new(0.1, -0.3, 0.05));
    let got = data.marker(fig.marker_id("toe").unwrap());
    assert!((got - toe).amax() < 1e-15, "{got} vs {toe}");

    // The Jacobian (one column, q) goes through both laws: central differences agree.
    crate::kinematics::check_jacobian(&fig, &[q]).unwrap();
    crate::kinematics::check_jacobian(&fig, &[-1.3]).unwrap();
}

#[test]
fn issue_0016_coupled_models_convert_to_toml_and_back() {
    let text = MODEL.replace("CONSTRAINTS", &both());
    let (file, _) = parse_osim(&text, "coupled.osim").unwrap();
    let toml = file.to_toml();
    assert!(toml.contains("[link.joint.coordinate.coupled]"), "{toml}");
    let back = ModelFile::parse(&toml, "coupled.toml").unwrap();
    assert_eq!(back, file);
    let (a, _) = file.build("a").unwrap();
    let (b, _) = back.build("b").unwrap();
    let (mut da, mut db) = (a.data(), b.data());
    forward_kinematics(&a, &mut da, &[0.3]);
    forward_kinematics(&b, &mut db, &[0.3]);
    assert_eq!(da.markers(), db.markers());
}

#[test]
fn issue_0016_coupler_chains_compose_and_cycles_are_refused() {
    // slide = spline(dep), dep = linear(q): a chain resolved to q.
    let chain =
        coupler("c1", "dep", "q", LINEAR, 1.0) + &coupler("c2", "slide", "dep", SPLINE, 1.0);
    let (fig, _) = build(&chain).unwrap();
    let mut data = fig.data();
    forward_kinematics(&fig, &mut data, &[0.4]);
    let slide = fig
        .dependents()
        .iter()
        .position(|d| d.name == "slide")
        .unwrap();
    let expect = anatomik::model::CubicSpline::new(
        anatomik::model::SplineKind::Fmm,
        vec![-2.0, -1.0, 0.0, 1.0, 2.0],
        vec![0.02, 0.01, 0.0, 0.015, 0.03],
    )
    .unwrap()
    .eval(0.7 * 0.4 + 0.1)
    .0;
    assert!((data.dependent_values()[slide] - expect).abs() < 1e-15);
    crate::kinematics::check_jacobian(&fig, &[0.4]).unwrap();

    // A cycle (dep ← slide ← dep) never reaches a primary coordinate: an error naming it.
    let cycle =
        coupler("c1", "dep", "slide", LINEAR, 1.0) + &coupler("c2", "slide", "dep", SPLINE, 1.0);
    let text = MODEL.replace("CONSTRAINTS", &cycle);
    let (file, _) = parse_osim(&text, "cycle.osim").unwrap();
    let err = file.build("cycle.osim").unwrap_err();
    assert!(
        matches!(&err, ModelError::Invalid { reason, .. } if reason.contains("cycle")),
        "{err}"
    );
}

#[test]
fn issue_0016_coupler_errors_and_unsupported_forms_are_reported() {
    // An unknown coordinate: an error with the line and the constraint.
    let bad = coupler("c1", "nope", "q", LINEAR, 1.0);
    let e = build(&bad).unwrap_err().to_string();
    assert!(
        e.contains("coupled.osim:") && e.contains("\"c1\"") && e.contains("\"nope\""),
        "{e}"
    );
    // Two couplers on one dependent.
    let twice = coupler("c1", "dep", "q", LINEAR, 1.0) + &coupler("c2", "dep", "q", SPLINE, 1.0);
    let e = build(&twice).unwrap_err().to_string();
    assert!(e.contains("already coupled"), "{e}");
    // Two independent coordinates: reported unsupported; the dependent stays free.
    let two = coupler("c1", "dep", "q slide", LINEAR, 1.0);
    let (fig, report) = build(&two).unwrap();
    assert!(!report.is_exact() && report.mentions("c1"), "{:#?}", report);
    assert!(fig.coordinate_id("dep").is_ok());
    // A disabled coupler: a warning; the dependent stays free.
    let off = coupler("c1", "dep", "q", LINEAR, 1.0).replace(
        "<isEnforced>true</isEnforced>",
        "<isEnforced>false</isEnforced>",
    );
    let (fig, report) = build(&off).unwrap();
    assert!(report.is_exact() && report.mentions("c1"));
    assert!(fig.coordinate_id("dep").is_ok());
    // A motion named like a coupled coordinate that it does not carry: refused.
    let text = r#"
[figure]
name = "clash"
[[link]]
name = "a"
[link.joint]
name = "j"
[[link.joint.coordinate]]
name = "q"
[[link.joint.coordinate]]
name = "d"
coupled = { coordinate = "q", law = { linear = [2.0, 0.0] } }
[[link.joint.motion]]
name = "d"
coordinate = "q"
rotation = { axis = [0, 0, 1] }
"#;
    let e = Figure::from_toml_str(text, "clash.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("coupled coordinate") && e.contains("\"d\""),
        "{e}"
    );
}

#[test]
fn issue_0016_scaling_scales_coupled_lengths_with_their_joints_parent() {
    let text = MODEL.replace("CONSTRAINTS", &both());
    let (file, _) = parse_osim(&text, "coupled.osim").unwrap();
    let scaled = anatomik::ik::scale_model(
        &file,
        &std::collections::HashMap::from([("thigh".to_string(), 1.2)]),
    );
    let (a, _) = file.build("a").unwrap();
    let (b, _) = scaled.build("b").unwrap();
    let (mut da, mut db) = (a.data(), b.data());
    for q in [-1.5, 0.3, 1.1] {
        forward_kinematics(&a, &mut da, &[q]);
        forward_kinematics(&b, &mut db, &[q]);
        let k = a
            .dependents()
            .iter()
            .position(|d| d.name == "slide")
            .unwrap();
        // The coupled translation scales with the knee's parent (the thigh), once.
        let (sa, sb) = (da.dependent_values()[k], db.dependent_values()[k]);
        assert!((sb - 1.2 * sa).abs() < 1e-15, "{sb} vs 1.2 × {sa}");
        // The angle coupling does not scale.
        let d = a.dependents().iter().position(|d| d.name == "dep").unwrap();
        assert!((da.dependent_values()[d] - db.dependent_values()[d]).abs() < 1e-15);
        let t = |fig: &Figure, data: &anatomik::kinematics::FigureData| {
            data.world_from_link(fig.link_id("shank").unwrap())
                .translation
                .vector
        };
        // The shank's origin: Rz(q) · (slide, −0.4 · 1.2, 0): everything below the thigh × 1.2.
        assert!((t(&b, &db) - 1.2 * t(&a, &da)).amax() < 1e-15);
    }
}
