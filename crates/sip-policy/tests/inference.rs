//! The f32 inference path: determinism, agreement with an f64 reference, conversions, files.

use sip_policy::file::{FileError, Weights};
use sip_policy::{Policy, Scaling};

#[cfg(feature = "train")]
fn fresh(seed: u64, scaling: Scaling) -> sip_policy::train::TrainPolicy {
    use rand::SeedableRng;
    sip_policy::train::TrainPolicy::init(
        64,
        sip_policy::InitScheme::Pytorch,
        scaling,
        &mut rand_pcg::Pcg64::seed_from_u64(seed),
    )
}

fn observations(n: usize) -> Vec<[f32; 4]> {
    (0..n)
        .map(|i| {
            let x = i as f32 * 0.173;
            [0.3 * x.sin(), 0.2 * (1.7 * x).cos(), 1.5 * (0.3 * x).sin(), 3.0 * (2.1 * x).cos()]
        })
        .collect()
}

/// f64 reference of the formula in the crate docs, from the f32 weights.
fn reference<const H: usize>(p: &Policy<H>, obs: [f32; 4]) -> (f64, f64) {
    let sc = p.scaling();
    let s: Vec<f64> = (0..4).map(|i| obs[i] as f64 * sc.obs_scale[i]).collect();
    let mut o = [p.b2()[0] as f64, p.b2()[1] as f64];
    for j in 0..H {
        let z = p.b1()[j] as f64 + (0..4).map(|i| p.w1()[j][i] as f64 * s[i]).sum::<f64>();
        let a = z.max(0.0);
        o[0] += p.w2()[0][j] as f64 * a;
        o[1] += p.w2()[1][j] as f64 * a;
    }
    (o[0] * sc.mean_scale, (1.0 + o[1].exp()).ln() * sc.std_scale + sc.std_floor)
}

#[cfg(feature = "train")]
#[test]
fn f32_inference_is_deterministic_and_within_1e5_of_f64() {
    for scaling in [Scaling::paper(), Scaling::output_volts(10.0)] {
        let p: Policy<64> = fresh(9, scaling).to_policy().unwrap();
        for obs in observations(2000) {
            let (m, s) = p.distribution(obs);
            let (m2, s2) = p.distribution(obs);
            assert_eq!((m.to_bits(), s.to_bits()), (m2.to_bits(), s2.to_bits()));
            assert_eq!(p.mean_action(obs).to_bits(), m.to_bits());
            let (rm, rs) = reference(&p, obs);
            let tol = 1e-5 * rm.abs().max(1.0);
            assert!((m as f64 - rm).abs() < tol, "mean {m} vs {rm} at {obs:?}");
            assert!((s as f64 - rs).abs() < 1e-5 * rs.max(1.0), "std {s} vs {rs} at {obs:?}");
            assert!(s > 0.0);
        }
    }
}

#[cfg(feature = "train")]
#[test]
fn odd_hidden_sizes_work() {
    use rand::SeedableRng;
    let t = sip_policy::train::TrainPolicy::init(
        13,
        sip_policy::InitScheme::Glorot,
        Scaling::paper(),
        &mut rand_pcg::Pcg64::seed_from_u64(2),
    );
    let p: Policy<13> = t.to_policy().unwrap();
    for obs in observations(100) {
        let (m, _) = p.distribution(obs);
        let (rm, _) = reference(&p, obs);
        assert!((m as f64 - rm).abs() < 1e-5 * rm.abs().max(1.0));
        // The f64 training forward agrees with f32 inference.
        let (tm, _) = t.distribution(&obs.map(f64::from));
        assert!((m as f64 - tm).abs() < 1e-4 * tm.abs().max(1.0));
    }
    assert!(t.to_policy::<64>().is_err());
}

#[test]
fn std_floor_keeps_std_positive_and_non_finite_obs_is_an_error() {
    let mut w2 = [[0.0f32; 8]; 2];
    w2[1] = [-1e4; 8];
    let p = Policy::<8>::from_parts([[1.0; 4]; 8], [1.0; 8], w2, [0.0, -1e5], Scaling::paper()).unwrap();
    let (_, s) = p.distribution([1.0, 1.0, 1.0, 1.0]);
    assert_eq!(s, 1e-3f32);
    assert!(p.try_mean_action([f32::NAN, 0.0, 0.0, 0.0]).is_err());
    assert!(p.try_distribution([0.0, f32::INFINITY, 0.0, 0.0]).is_err());
    assert!(Policy::<8>::from_parts([[f32::NAN; 4]; 8], [0.0; 8], [[0.0; 8]; 2], [0.0; 2], Scaling::paper()).is_err());
    let bad = Scaling { mean_scale: 0.0, ..Scaling::paper() };
    assert!(Policy::<8>::from_parts([[0.0; 4]; 8], [0.0; 8], [[0.0; 8]; 2], [0.0; 2], bad).is_err());
}

#[cfg(feature = "train")]
#[test]
fn weight_file_round_trips_exactly() {
    let t = fresh(4, Scaling::output_volts(10.0));
    let w = Weights::from_train(&t);
    let text = w.to_json();
    let back = Weights::from_json(&text).unwrap();
    assert_eq!(back, w);
    assert_eq!(back.to_train().unwrap(), t);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format"], "sip-policy");
    assert_eq!(v["version"], 1);
    assert_eq!(v["hidden"], 64);
    assert_eq!(v["activation"], "relu");
    assert_eq!(v["W1"].as_array().unwrap().len(), 64);
    assert_eq!(v["W1"][0].as_array().unwrap().len(), 4);
    assert_eq!(v["W2"].as_array().unwrap().len(), 2);
    assert_eq!(v["W2"][1].as_array().unwrap().len(), 64);
    assert_eq!(v["mean_scale"], 10.0);

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.json");
    std::fs::write(&path, w.to_json()).unwrap();
    assert_eq!(Weights::load(&path).unwrap(), w);
    // The inference policies agree whether built from the file or from the training copy.
    let p1: Policy<64> = t.to_policy().unwrap();
    let p2: Policy<64> = Weights::load(&path).unwrap().to_policy().unwrap();
    assert_eq!(p1, p2);
    assert_eq!(Weights::from_policy(&p1).to_policy::<64>().unwrap(), p1);
    assert_eq!(w.distribution_f32([0.1, 0.0, 0.0, 0.0]).unwrap(), p1.distribution([0.1, 0.0, 0.0, 0.0]));
}

#[cfg(feature = "train")]
#[test]
fn bad_weight_files_name_the_field() {
    let good: serde_json::Value =
        serde_json::from_str(&Weights::from_train(&fresh(1, Scaling::paper())).to_json()).unwrap();
    let check = |edit: &dyn Fn(&mut serde_json::Value), field: &str| {
        let mut v = good.clone();
        edit(&mut v);
        match Weights::from_json(&v.to_string()) {
            Err(FileError::Field { field: f, problem }) => assert_eq!(f, field, "problem: {problem}"),
            other => panic!("expected an error on {field}, got {other:?}"),
        }
    };
    check(&|v| v["format"] = "other".into(), "format");
    check(&|v| v["version"] = 2.into(), "version");
    check(&|v| v["hidden"] = 0.into(), "hidden");
    check(&|v| v["activation"] = "tanh".into(), "activation");
    check(&|v| v["W1"].as_array_mut().unwrap().truncate(10), "W1");
    check(&|v| v["W1"][3] = serde_json::json!([1, 2, 3]), "W1[3]");
    check(&|v| v["W1"][3][2] = "x".into(), "W1[3][2]");
    check(&|v| v["b1"][5] = serde_json::Value::Null, "b1[5]");
    check(&|v| v["W2"][1].as_array_mut().unwrap().pop().map(|_| ()).unwrap(), "W2[1]");
    check(&|v| v["b2"] = serde_json::json!([1.0]), "b2");
    check(&|v| v["std_scale"] = (-1.0).into(), "std_scale");
    check(
        &|v| {
            v.as_object_mut().unwrap().remove("mean_scale");
        },
        "mean_scale",
    );
    // Finite in f64 but beyond f32: the inference would see infinity. Named, with the value.
    let mut v = good.clone();
    v["W1"][3][2] = 3.5e38.into();
    match Weights::from_json(&v.to_string()) {
        Err(FileError::Field { field, problem }) => {
            assert_eq!(field, "W1[3][2]");
            assert!(problem.contains("f32 range"), "{problem}");
        }
        other => panic!("expected an f32 range error, got {other:?}"),
    }
    check(&|v| v["mean_scale"] = 1e39.into(), "mean_scale");
    // 1e999 is not representable: serde_json rejects it as JSON.
    assert!(matches!(Weights::from_json("{\"format\": 1e999}"), Err(FileError::Json(_))));
    assert!(matches!(Weights::from_json("not json"), Err(FileError::Json(_))));
    assert!(matches!(Weights::load("/nonexistent/policy.json"), Err(FileError::Io { .. })));
}

/// Issue 13 (unbounded memory): an endless stream is refused after MAX_FILE_BYTES, not read whole.
#[cfg(unix)]
#[test]
fn an_endless_weight_file_is_refused_after_the_size_cap() {
    let err = Weights::load("/dev/zero").unwrap_err();
    assert!(matches!(err, FileError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("MiB"), "{err}");
}
