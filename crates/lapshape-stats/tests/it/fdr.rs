//! Benjamini–Hochberg q-values against the step-up rule written out.

use lapshape_stats::fdr::bh_qvalues;

#[test]
fn q_values_match_the_step_up_rule() {
    let p = [
        0.042, 0.001, 0.216, 0.039, 0.008, 0.06, 0.205, 0.041, 0.212, 0.074,
    ];
    let q = bh_qvalues(&p);
    // Sorted p: .001 .008 .039 .041 .042 .06 .074 .205 .212 .216; m·p/k then the running min
    // from the top: .01 .04 .084 .084 .084 .1 .10571 .216 .216 .216.
    let expect = [
        0.084,
        0.01,
        0.216,
        0.084,
        0.04,
        0.1,
        0.216,
        0.084,
        0.216,
        0.074 * 10.0 / 7.0,
    ];
    for (a, b) in q.iter().zip(expect.iter()) {
        assert!((a - b).abs() < 1e-12, "{q:?}");
    }
    // Rejecting at q ≤ 0.05 equals the BH procedure: largest k with p(k) ≤ k·0.05/m.
    let rejected = q.iter().filter(|&&x| x <= 0.05).count();
    assert_eq!(rejected, 2);
    assert!(bh_qvalues(&[1.0, 1.0]).iter().all(|&x| x == 1.0));
}
