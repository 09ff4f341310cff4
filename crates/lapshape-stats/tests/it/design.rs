//! The variables table, the formula, the design matrix and the contrasts.

use lapshape::error::ErrorKind;
use lapshape_stats::design::{parse_formula, Design, Variables};

fn table() -> Variables {
    Variables::parse(
        b"id,group,age,sex\n\
          s1,control,60,f\n s2,patient,70,m\n s3,control,65,m\n s4,patient,72,f\n\
          s5,other,58,f\n s6,other,61,m\n s7,control,59,f\n s8,patient,69,m\n",
    )
    .unwrap()
}

#[test]
fn formula_terms_expand_crossings_and_drop_duplicates() {
    let t: Vec<String> = parse_formula("group*age + sex + age")
        .unwrap()
        .iter()
        .map(|t| t.name())
        .collect();
    assert_eq!(t, ["group", "age", "group:age", "sex"]);
    assert!(parse_formula("1").unwrap().is_empty());
    for bad in ["", "group +", "a b", "age:age"] {
        let e = parse_formula(bad).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput, "{bad}");
        assert!(e.message().contains("--model"), "{}", e.message());
    }
}

#[test]
fn factors_get_treatment_coding_with_the_first_sorted_level_as_reference() {
    let d = Design::new("group + age + group:age", &table()).unwrap();
    assert_eq!(
        d.columns,
        [
            "(Intercept)",
            "group[other]",
            "group[patient]",
            "age",
            "group[other]:age",
            "group[patient]:age"
        ]
    );
    // s2 is a 70-year-old patient.
    let row = &d.x[d.p()..2 * d.p()];
    assert_eq!(row, [1.0, 0.0, 1.0, 70.0, 0.0, 70.0]);
    assert_eq!(d.terms[1], ("group".to_string(), vec![1, 2]));
}

#[test]
fn contrasts_name_terms_columns_and_reference_levels() {
    let d = Design::new("group + age", &table()).unwrap();
    let c = d.contrast("group").unwrap();
    assert_eq!(c.rank(), 2, "a three-level factor is an F-test");
    let c = d.contrast("pvc=group[patient] - group[control]").unwrap();
    assert_eq!(c.name, "pvc");
    assert_eq!(c.rows, vec![vec![0.0, 0.0, 1.0, 0.0]]);
    let c = d.contrast("group[patient] - group[other]; 2*age").unwrap();
    assert_eq!(
        c.rows,
        vec![vec![0.0, -1.0, 1.0, 0.0], vec![0.0, 0.0, 0.0, 2.0]]
    );
    assert_eq!(c.name, "group_patient_-_group_other_2_age");
    let defaults: Vec<String> = d.default_contrasts().into_iter().map(|c| c.name).collect();
    assert_eq!(defaults, ["group", "age"]);
    for bad in ["weight", "group[x]", "age - age", "age; 2*age", "3*"] {
        let e = d.contrast(bad).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput, "{bad}");
        assert!(e.message().contains(bad), "{}", e.message());
    }
}

#[test]
fn bad_tables_and_models_are_refused_with_the_reason() {
    let e = Variables::parse(b"subject,age\ns1,3\n").unwrap_err();
    assert!(e.message().contains("no `id` column"), "{}", e.message());
    let e = Variables::parse(b"id,age\ns1,3\ns1,4\n").unwrap_err();
    assert!(e.message().contains("twice"), "{}", e.message());
    let v = Variables::parse(b"id,age,site\ns1,3,a\ns2,,a\ns3,5,a\ns4,6,a\n").unwrap();
    let e = Design::new("age", &v).unwrap_err();
    assert!(
        e.message().contains("s2") && e.message().contains("age"),
        "{}",
        e.message()
    );
    let e = Design::new("site", &v).unwrap_err();
    assert!(e.message().contains("single level"), "{}", e.message());
    let e = Design::new("weight", &v).unwrap_err();
    assert!(e.message().contains("not a variable"), "{}", e.message());
    let v = Variables::parse(b"id,a,b\ns1,1,2\ns2,2,4\ns3,3,6\ns4,4,8\n").unwrap();
    let e = Design::new("a + b", &v).unwrap_err();
    assert!(e.message().contains("rank deficient"), "{}", e.message());
    let e = v.select(&["s1".into(), "s9".into()]).unwrap_err();
    assert!(e.message().contains("s9"), "{}", e.message());
}
