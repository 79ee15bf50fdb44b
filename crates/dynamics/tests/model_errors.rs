//! Bad model files give errors that name the place and the cause; none panics.

use gaitfind_dynamics::{Model, ModelError};

const GOOD: &str = r#"
name = "pendulum"
[parameters]
m = 1.5
l = 0.5
[root]
body = "rod"
kind = "pinned"
[[body]]
name = "rod"
mass = "m"
inertia = "m*l^2/12"
com = "l/2"
points = { tip = "l" }
[[body]]
name = "bob"
parent = "rod"
joint = "tip"
mass = 0.2
com = 0.1
"#;

fn err(src: &str) -> ModelError {
    match Model::from_toml_str(src) {
        Ok(_) => panic!("expected an error for:\n{src}"),
        Err(e) => e,
    }
}

#[test]
fn good_model_loads() {
    let m = Model::from_toml_str(GOOD).expect("valid model");
    assert_eq!(m.coord_names(), vec!["rod", "bob"]);
    assert_eq!(m.parameters().get("g"), Some(9.81));
}

#[test]
fn malformed_toml_names_line() {
    let e = err("name = \"x\"\n[root\nbody = 1\n");
    let msg = e.to_string();
    assert!(matches!(e, ModelError::Toml { line: 2, .. }), "{msg}");
}

#[test]
fn wrong_type_names_line_and_key() {
    let src = GOOD.replace("mass = 0.2", "mass = [1, 2]");
    let e = err(&src);
    let msg = e.to_string();
    assert!(
        msg.starts_with("line 19:") && msg.contains("mass = [1, 2]"),
        "{msg}"
    );
}

#[test]
fn unknown_key_is_rejected() {
    let src = GOOD.replace("mass = 0.2", "mass = 0.2\nmas = 3");
    let msg = err(&src).to_string();
    assert!(msg.contains("mas"), "{msg}");
}

#[test]
fn unknown_parent_body() {
    let src = GOOD.replace("parent = \"rod\"", "parent = \"rood\"");
    match err(&src) {
        ModelError::UnknownBody {
            name,
            toml_path,
            line,
        } => {
            assert_eq!(
                (name.as_str(), toml_path.as_str(), line),
                ("rood", "body.bob.parent", 17)
            );
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn unknown_joint_point_lists_known_points() {
    let src = GOOD.replace("joint = \"tip\"", "joint = \"top\"");
    let msg = err(&src).to_string();
    assert!(
        msg.contains("no point `top`") && msg.contains("origin, com, tip"),
        "{msg}"
    );
}

#[test]
fn negative_mass() {
    let src = GOOD.replace("mass = 0.2", "mass = -0.2");
    match err(&src) {
        ModelError::Negative {
            toml_path,
            value,
            line,
        } => {
            assert_eq!(
                (toml_path.as_str(), value, line),
                ("body.bob.mass", -0.2, 19)
            );
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn negative_inertia_from_expression() {
    let src = GOOD.replace("inertia = \"m*l^2/12\"", "inertia = \"-m\"");
    assert!(matches!(err(&src), ModelError::Negative { .. }));
}

#[test]
fn unknown_parameter_in_expression() {
    let src = GOOD.replace("com = \"l/2\"", "com = \"len/2\"");
    let msg = err(&src).to_string();
    assert!(
        msg.contains("body.rod.com") && msg.contains("`len`"),
        "{msg}"
    );
}

#[test]
fn nan_parameter_is_rejected() {
    let src = GOOD.replace("m = 1.5", "m = nan");
    let msg = err(&src).to_string();
    assert!(
        msg.contains("parameters.m") || msg.contains("finite"),
        "{msg}"
    );
}

#[test]
fn cycle_in_tree() {
    let src = GOOD.replace("parent = \"rod\"", "parent = \"bob\"");
    let src = src.replace("joint = \"tip\"", "joint = \"origin\"");
    let e = err(&src);
    assert!(
        matches!(
            e,
            ModelError::BadParent { .. } | ModelError::NotATree { .. }
        ),
        "{e}"
    );
    let two_cycle = format!(
        "{}\n[[body]]\nname = \"c\"\nparent = \"d\"\njoint = \"origin\"\nmass = 1\n[[body]]\nname = \"d\"\nparent = \"c\"\njoint = \"origin\"\nmass = 1\n",
        GOOD
    );
    match err(&two_cycle) {
        ModelError::NotATree { bodies, root } => {
            assert_eq!(bodies, vec!["c", "d"]);
            assert_eq!(root, "rod");
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn parameter_cycle() {
    let src = GOOD.replace("l = 0.5", "l = \"2*k\"\nk = \"l\"");
    assert!(matches!(err(&src), ModelError::ParameterCycle { .. }));
}

#[test]
fn all_massless_chain_is_singular() {
    let src = GOOD
        .replace("mass = \"m\"", "mass = 0")
        .replace("inertia = \"m*l^2/12\"", "inertia = 0")
        .replace("mass = 0.2", "mass = 0");
    match err(&src) {
        ModelError::SingularMassMatrix { bodies, .. } => assert_eq!(bodies, vec!["rod", "bob"]),
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn massless_link_carrying_mass_is_fine() {
    let src = GOOD
        .replace("mass = \"m\"", "mass = 0")
        .replace("inertia = \"m*l^2/12\"", "inertia = 0")
        .replace("com = 0.1", "com = 0.1\ninertia = 0.01");
    Model::from_toml_str(&src).expect("massless rod carrying a rigid bob is positive definite");
}

#[test]
fn point_mass_on_massless_link_names_the_body() {
    // The bob has no inertia of its own, so its angle is free: the matrix is singular.
    let src = GOOD
        .replace("mass = \"m\"", "mass = 0")
        .replace("inertia = \"m*l^2/12\"", "inertia = 0");
    match err(&src) {
        ModelError::SingularMassMatrix { bodies, .. } => assert_eq!(bodies, vec!["bob"]),
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn unknown_override() {
    match Model::from_toml_str_with(GOOD, &[("mass".into(), 1.0)]) {
        Err(ModelError::UnknownParameter { name, known }) => {
            assert_eq!(name, "mass");
            assert!(known.contains('m') && known.contains('l'));
        }
        r => panic!("expected unknown parameter, got {r:?}"),
    }
}

#[test]
fn override_changes_derived_values() {
    let m = Model::from_toml_str_with(GOOD, &[("l".into(), 1.0)]).expect("valid");
    assert_eq!(m.bodies()[0].com, [0.5, 0.0]);
    assert_eq!(m.bodies()[1].joint, [1.0, 0.0]);
}

#[test]
fn root_with_parent_rejected() {
    let src = GOOD.replace("body = \"rod\"\nkind", "body = \"bob\"\nkind");
    assert!(matches!(err(&src), ModelError::BadParent { .. }));
}

#[test]
fn duplicate_body() {
    let src = GOOD.replace("name = \"bob\"", "name = \"rod\"");
    assert!(matches!(
        err(&src),
        ModelError::DuplicateBody { line: 16, .. }
    ));
}

#[test]
fn garbage_never_panics() {
    for src in [
        "",
        "[[body]]",
        "name = 1",
        "root = 3\n[[body]]\nname='a'\nmass=1",
        "\u{0}\u{1}",
    ] {
        assert!(Model::from_toml_str(src).is_err());
    }
}

#[test]
fn negative_coupling_inertia_is_named_in_the_singular_matrix_error() {
    // docs/physics.md §5: the inertial homotopy I_c = I(1 − ε)/ε breaks down for negative I_c; the
    // error says which coupling did it.
    let src = GOOD.to_string() + "\n[[coupling]]\nbodies = [\"rod\", \"bob\"]\ninertia = -1000\n";
    match err(&src) {
        e @ ModelError::SingularMassMatrix { .. } => {
            let ModelError::SingularMassMatrix {
                negative_couplings, ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!(negative_couplings.len(), 1, "{e}");
            let msg = e.to_string();
            assert!(
                msg.contains("rod–bob (I_c = -1000)") && msg.contains("negative I_c"),
                "{msg}"
            );
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn scientific_notation_is_a_number() {
    let src = GOOD
        .replace("l = 0.5", "l = \"5e-1\"\nk = \"2.5E+4\"\nx_e = \"1e0*2\"")
        .replace("mass = 0.2", "mass = \"x_e/1E1\"");
    let m = Model::from_toml_str(&src).expect("scientific notation parses");
    let p = m.parameters();
    assert_eq!(
        (p.get("l"), p.get("k"), p.get("x_e")),
        (Some(0.5), Some(25000.0), Some(2.0))
    );
    assert_eq!(m.bodies()[1].mass, 0.2);
}

#[test]
fn parse_errors_describe_the_cause_not_the_parser() {
    for bad in ["2 3", "2e", "1.2.3"] {
        let src = GOOD.replace("l = 0.5", &format!("l = \"{bad}\""));
        let msg = err(&src).to_string();
        assert!(
            msg.starts_with("line 5:")
                && msg.contains("parameters.l")
                && msg.contains("without an operator"),
            "{bad}: {msg}"
        );
        assert!(!msg.contains("node"), "{msg}");
    }
}

#[test]
fn an_expression_beyond_the_length_limit_is_refused_at_its_line() {
    let huge = format!("1{}", "+1".repeat(100_000));
    let src = GOOD.replace("mass = 0.2", &format!("mass = \"{huge}\""));
    let t = std::time::Instant::now();
    match err(&src) {
        ModelError::Expression {
            toml_path, line, ..
        } => assert_eq!((toml_path.as_str(), line), ("body.bob.mass", 19)),
        e => panic!("wrong error {e}"),
    }
    assert!(t.elapsed().as_secs_f64() < 1.0, "{:?}", t.elapsed());
}

#[test]
fn point_names_that_join_to_the_same_quantity_are_refused() {
    // Body `rod` with point `x_c` and body `rod_x` with point `c`: both `rod_x_c`.
    let src = GOOD
        .replace(
            "points = { tip = \"l\" }",
            "points = { tip = \"l\", x_c = 0.1 }",
        )
        .replace("name = \"bob\"", "name = \"rod_x\"")
        .replace("com = 0.1", "com = 0.1\npoints = { c = 0.2 }");
    match err(&src) {
        ModelError::NameClash {
            name,
            first,
            second,
            line,
        } => {
            assert_eq!(name, "rod_x_c");
            assert_eq!(first, "point `x_c` of body `rod`");
            assert_eq!(second, "point `c` of body `rod_x`");
            assert_eq!(line, 21);
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn a_parameter_named_like_a_parser_constant_is_refused() {
    let src = GOOD.replace("l = 0.5", "l = 0.5\ne = 3");
    match err(&src) {
        ModelError::Invalid {
            toml_path, line, ..
        } => assert_eq!((toml_path.as_str(), line), ("parameters.e", 6)),
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn errors_of_models_built_in_code_have_no_line_zero() {
    let m = Model::from_toml_str(GOOD).expect("valid model");
    let e = m
        .rerooted("bobb", "origin", gaitfind_dynamics::Root::Floating, &[])
        .expect_err("unknown body");
    let msg = e.to_string();
    assert_eq!(msg, "`phase.root.body` names unknown body `bobb`");
}
