//! `sip lqr` and `sip eval`.

use crate::cli::{sip, text};

fn golden() -> serde_json::Value {
    serde_json::from_str(include_str!("../crates/sip-control/tests/golden/lqr.json")).unwrap()
}

#[test]
fn lqr_prints_one_json_line_matching_scipy() {
    let g = golden();
    for (flags, key) in [(vec![], "k_continuous"), (vec!["--discrete"], "k_discrete")] {
        let mut args = vec!["lqr"];
        args.extend(flags);
        let out = sip(&args, "");
        assert!(out.status.success(), "{}", text(&out.stderr));
        let s = text(&out.stdout);
        assert_eq!(s.lines().count(), 1);
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        let k: Vec<f64> = v["K"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let gk = &g["cases"][0][key];
        for i in 0..4 {
            let want = gk[i].as_f64().unwrap();
            assert!((k[i] - want).abs() < 1e-8 * (1.0 + want.abs()), "{key}[{i}]: {} vs {want}", k[i]);
        }
        let eig = v["closed_loop_eigenvalues"].as_array().unwrap();
        assert_eq!(eig.len(), 4);
        for e in eig {
            let (re, im) = (e[0].as_f64().unwrap(), e[1].as_f64().unwrap());
            if key == "k_continuous" {
                assert!(re < 0.0);
            } else {
                assert!(re.hypot(im) < 1.0);
            }
        }
    }
    let out = sip(&["lqr", "--q", "35,350,0.1,0.1", "--r", "0.02"], "");
    let v: serde_json::Value = serde_json::from_str(&text(&out.stdout)).unwrap();
    let want = g["cases"][1]["k_continuous"][1].as_f64().unwrap();
    assert!((v["K"][1].as_f64().unwrap() - want).abs() < 1e-6);
}

#[test]
fn lqr_rejects_singular_and_non_stabilising_weights() {
    for (args, needle) in [
        (vec!["lqr", "--r", "0"], "--r"),
        (vec!["lqr", "--q", "0,4,0,0"], "Q1 = 0"),
        (vec!["lqr", "--q", "0,0,0,0"], "no stabilising solution"),
        (vec!["lqr", "--q", "1,-1,0,0"], "--q"),
        (vec!["lqr", "--q", "1,2,3"], "--q"),
        (vec!["lqr", "--q", "1,nan,0,0"], "--q"),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn eval_runs_scenarios_and_writes_json() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("eval.json");
    let plots = dir.path().join("plots");
    let out = sip(
        &[
            "eval",
            "--controller",
            "lqr",
            "--scenario",
            "nominal",
            "--scenario",
            "tap",
            "--episodes",
            "3",
            "--json",
            json.to_str().unwrap(),
            "--plot",
            plots.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("| nominal | 3 | 100 % |"), "{s}");
    assert!(s.contains("| tap | 3 | 100 % |"), "{s}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let sc = v["scenarios"].as_array().unwrap();
    assert_eq!(sc.len(), 2);
    assert_eq!(sc[0]["scenario"], "nominal");
    assert_eq!(sc[0]["survived"], 3);
    assert!(sc[1]["settle_s"].as_f64().unwrap() > 0.0);
    assert!(std::fs::read_to_string(plots.join("tap.svg")).unwrap().starts_with("<svg"));
}

#[test]
fn eval_of_a_policy_file_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("p.json");
    assert!(sip(&["policy", "--weights", w.to_str().unwrap(), "--init", "3"], "").status.success());
    // An untrained policy runs (and fails the pendulum): the command itself succeeds.
    let out = sip(&["eval", "--weights", w.to_str().unwrap(), "--scenario", "nominal", "--episodes", "2"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("| nominal | 2 |"));
    std::fs::write(dir.path().join("bad.json"), "{\"w1\": 3}").unwrap();
    let bad = dir.path().join("bad.json");
    for (args, needle) in [
        (vec!["eval", "--controller", "mpc"], "invalid value 'mpc'"),
        (vec!["eval", "--controller", "lqr", "--scenario", "windy"], "invalid value 'windy'"),
        (vec!["eval", "--controller", "lqr", "--episodes", "0"], "episodes"),
        (vec!["eval", "--weights", "/nonexistent/p.json"], "--weights"),
        (vec!["eval", "--weights", bad.to_str().unwrap()], "--weights"),
        (vec!["eval"], "required"),
        (vec!["eval", "--controller", "lqr", "--weights", w.to_str().unwrap()], "cannot be used"),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
}
