//! The inference: bits pinned against the earlier 4-H-2 inference, agreement with an f64
//! reference, conversions, weight files (both versions) and their errors.

use sip_policy::file::{Dense, FileError, Network};
use sip_policy::net::{Activation, GaussianHead, InputLayout};

fn fixture(name: &str) -> String {
    std::fs::read_to_string(format!("{}/../../tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// The version-1 fixture (a 4-16-2 network) through the one inference.
fn h16() -> Network {
    Network::from_json(&fixture("policy_h16.json")).unwrap()
}

/// `(state, mean bits, std bits)` of the 4-16-2 fixture, computed once by the `Policy<16>`
/// inference that version 1 files used before the one model (crates/sip-policy/src/infer.rs
/// at commit 209c984): the one inference must give the same bits for the paper's network.
#[rustfmt::skip]
const H16_GOLDEN: [([f32; 4], u32, u32); 12] = [
    ([0.0, 0.2, 0.8, 0.0], 0x4057a221, 0x40e04668),
    ([0.10848464, 0.19332932, 0.7458619, 1.1566648], 0x411f2ffe, 0x410adf9e),
    ([0.20228638, 0.17376225, 0.59077483, 2.0508423], 0x4185a367, 0x411be410),
    ([0.2687096, 0.14260404, 0.3557292, 2.4796128], 0x419efb83, 0x41247899),
    ([0.29876426, 0.10193316, 0.07253729, 2.3456736], 0x4195c3a1, 0x411d4615),
    ([0.2883826, 0.05446266, -0.22047222, 1.6794195], 0x41536a03, 0x410af090),
    ([0.23896965, 0.0033591036, -0.48364183, 0.63204736], 0x40a0341c, 0x40e8b0e9),
    ([0.15721327, -0.04796853, -0.68135285, -0.55875885], 0xc05e741c, 0x40b832bb),
    ([0.05417887, -0.09609631, -0.78684586, -1.6227622], 0xc1072eee, 0x40af3e21),
    ([-0.05618838, -0.13781379, -0.7858431, -2.3185053], 0xc12dfd46, 0x40a92963),
    ([-0.15895087, -0.1703382, -0.67848, -2.4880996], 0xc1321709, 0x40a9cfd1),
    ([-0.24020007, -0.19149986, -0.47928783, -2.0930579], 0xc112bcb7, 0x40b19a01)
];

#[test]
fn the_paper_networks_bits_are_those_of_the_earlier_inference() {
    let f = h16().to_f32();
    let r = f.as_ref();
    r.check().unwrap();
    for (s, m, sd) in H16_GOLDEN {
        let (gm, gs) = r.distribution(&s.map(f64::from));
        assert_eq!((gm.to_bits(), gs.to_bits()), (m, sd), "at {s:?}: {gm} {gs}");
    }
}

/// f64 reference of the formula in the module docs, from the f32 weights.
fn reference(n: &Network, s: &[f64]) -> (f64, f64) {
    let f = n.to_f32();
    let r = f.as_ref();
    let mut h: Vec<f64> = match n.inputs {
        InputLayout::State | InputLayout::DipState => s.to_vec(),
        InputLayout::SinCos => vec![s[0], s[1].sin(), s[1].cos(), s[2], s[3]],
        InputLayout::DipSinCos => vec![s[0], s[1].sin(), s[1].cos(), s[2].sin(), s[2].cos(), s[3], s[4], s[5]],
    };
    for (v, k) in h.iter_mut().zip(r.obs_scale) {
        *v = (*v as f32 * k) as f64;
    }
    let (mut wi, mut bi) = (0, 0);
    for (l, act) in r.activations.iter().enumerate() {
        let (i, o) = (r.widths[l], r.widths[l + 1]);
        h = (0..o)
            .map(|j| {
                let z = r.biases[bi + j] as f64 + (0..i).map(|k| r.weights[wi + j * i + k] as f64 * h[k]).sum::<f64>();
                match act {
                    Activation::Relu => z.max(0.0),
                    Activation::Tanh => z.tanh(),
                    Activation::Identity => z,
                }
            })
            .collect();
        wi += i * o;
        bi += o;
    }
    (h[0] * r.mean_scale as f64, sip_policy::softplus_f64(h[1]) * r.std_scale as f64 + r.std_floor as f64)
}

fn states(n: usize) -> Vec<[f64; 4]> {
    (0..n)
        .map(|i| {
            let x = i as f64 * 0.173;
            [0.3 * x.sin(), 0.2 * (1.7 * x).cos(), 1.5 * (0.3 * x).sin(), 3.0 * (2.1 * x).cos()]
        })
        .collect()
}

/// A 4-`h`-2 ReLU network with deterministic weights.
fn shallow(h: usize, head: GaussianHead) -> Network {
    shallow_on(InputLayout::State, h, head)
}

/// A `layout`-`h`-2 ReLU network with deterministic weights.
fn shallow_on(layout: InputLayout, h: usize, head: GaussianHead) -> Network {
    let n = layout.len();
    let w1 = (0..h).map(|j| (0..n).map(|i| ((j * n + i) as f64 * 0.37).sin() * 0.8).collect()).collect();
    let b1 = (0..h).map(|j| (j as f64 * 0.11).cos() * 0.1).collect();
    let w2 = (0..2).map(|k| (0..h).map(|j| ((j + 7 * k) as f64 * 0.23).cos() * 0.3).collect()).collect();
    Network {
        inputs: layout,
        layers: vec![
            Dense { w: w1, b: b1, activation: Activation::Relu },
            Dense { w: w2, b: vec![0.05, -0.2], activation: Activation::Identity },
        ],
        obs_scale: vec![1.0; n],
        head,
        task: None,
        sample_period_s: None,
        metadata: Default::default(),
    }
}

#[test]
fn f32_inference_is_deterministic_and_within_1e5_of_f64_at_any_width() {
    for h in [1, 7, 8, 13, 64, 256] {
        for head in [GaussianHead::PAPER, GaussianHead::volts(10.0)] {
            let n = shallow(h, head);
            let f = n.to_f32();
            let r = f.as_ref();
            for s in states(300) {
                let (m, sd) = r.distribution(&s);
                assert_eq!((m.to_bits(), sd.to_bits()), {
                    let (a, b) = r.distribution(&s);
                    (a.to_bits(), b.to_bits())
                });
                assert_eq!(r.mean_action(&s).to_bits(), m.to_bits());
                let (rm, rs) = reference(&n, &s);
                assert!((m as f64 - rm).abs() < 1e-5 * rm.abs().max(1.0), "h {h}: mean {m} vs {rm} at {s:?}");
                assert!((sd as f64 - rs).abs() < 1e-5 * rs.max(1.0), "h {h}: std {sd} vs {rs}");
                assert!(sd > 0.0);
            }
        }
    }
}

#[test]
fn the_double_pendulums_layout_reads_its_six_states_and_nothing_else() {
    let n = shallow_on(InputLayout::DipState, 16, GaussianHead::volts(10.0));
    let f = n.to_f32();
    let r = f.as_ref();
    r.check().unwrap();
    assert_eq!((InputLayout::DipState.len(), InputLayout::DipState.state_len()), (6, 6));
    assert_eq!(InputLayout::from_name("dip_state"), Some(InputLayout::DipState));
    for s4 in states(200) {
        let s = [s4[0], s4[1], -0.5 * s4[1], s4[2], s4[3], 0.7 * s4[3]];
        let (m, sd) = r.distribution(&s);
        let (rm, rs) = reference(&n, &s);
        assert!((m as f64 - rm).abs() < 1e-5 * rm.abs().max(1.0), "mean {m} vs {rm} at {s:?}");
        assert!((sd as f64 - rs).abs() < 1e-5 * rs.max(1.0));
        // A single pendulum's state is not one: NaN, and an error where it is checked.
        assert!(r.mean_action(&s4).is_nan());
        assert_eq!(r.try_mean_action(&s4), Err(sip_policy::Error::HiddenSizeMismatch));
    }
    // And the single pendulum's policy refuses a double pendulum's state the same way.
    let single = shallow(8, GaussianHead::PAPER).to_f32();
    assert!(single.as_ref().mean_action(&[0.0; 6]).is_nan());
}

#[test]
fn the_double_swing_ups_layout_reads_both_links_sines_and_cosines_over_whole_turns() {
    let n = shallow_on(InputLayout::DipSinCos, 16, GaussianHead::volts(10.0));
    let f = n.to_f32();
    let r = f.as_ref();
    r.check().unwrap();
    let l = InputLayout::DipSinCos;
    assert_eq!((l.len(), l.state_len(), l.plant()), (8, 6, "double"));
    assert_eq!(InputLayout::from_name("dip_sin_cos"), Some(l));
    let mut feats = [0.0; 8];
    l.features_f64(&[0.1, 0.5, -2.0, 0.3, 4.0, -5.0], &mut feats);
    assert_eq!(feats, [0.1, 0.5f64.sin(), 0.5f64.cos(), (-2.0f64).sin(), (-2.0f64).cos(), 0.3, 4.0, -5.0]);
    for (k, s4) in states(200).into_iter().enumerate() {
        // Both links anywhere on several turns.
        let s = [s4[0], 30.0 * s4[1], -20.0 * s4[1] + k as f64, s4[2], s4[3], 0.7 * s4[3]];
        let (m, sd) = r.distribution(&s);
        let (rm, rs) = reference(&n, &s);
        assert!((m as f64 - rm).abs() < 1e-5 * rm.abs().max(1.0), "mean {m} vs {rm} at {s:?}");
        assert!((sd as f64 - rs).abs() < 1e-5 * rs.max(1.0));
        // A whole turn of either link is the same input.
        let turned = [s[0], s[1] + 2.0 * std::f64::consts::PI, s[2] - 2.0 * std::f64::consts::PI, s[3], s[4], s[5]];
        assert!((r.mean_action(&turned) - m).abs() < 1e-4 * m.abs().max(1.0));
        assert!(r.mean_action(&s4).is_nan());
    }
    // It saves and loads as itself.
    let back = sip_policy::file::Network::from_json(&n.to_json()).unwrap();
    assert_eq!(back.inputs, l);
    assert_eq!(back, n);
}

#[test]
fn std_floor_keeps_std_positive_and_non_finite_states_are_errors() {
    let mut n = shallow(8, GaussianHead::PAPER);
    n.layers[1].w[1] = vec![-1e4; 8];
    n.layers[0].w = vec![vec![0.0; 4]; 8];
    n.layers[0].b = vec![1.0; 8];
    n.layers[1].b = vec![0.0, -1e5];
    let f = n.to_f32();
    let (_, s) = f.as_ref().distribution(&[1.0, 1.0, 1.0, 1.0]);
    assert_eq!(s, 1e-3f32);
    assert!(f.as_ref().try_mean_action(&[f64::NAN, 0.0, 0.0, 0.0]).is_err());
    assert!(f.as_ref().try_distribution(&[0.0, f64::INFINITY, 0.0, 0.0]).is_err());
    let mut bad = f.clone();
    bad.weights[3] = f32::NAN;
    assert!(bad.as_ref().check().is_err());
    let mut bad = f.clone();
    bad.mean_scale = 0.0;
    assert!(bad.as_ref().check().is_err());
}

#[test]
fn weight_files_round_trip_exactly_and_version_1_converts_on_loading() {
    let mut n = shallow(64, GaussianHead::volts(10.0));
    n.task = Some("balance".into());
    n.sample_period_s = Some(0.02);
    n.metadata.insert("training".into(), serde_json::json!({"seed": 3}));
    let text = n.to_json();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!((v["format"].as_str(), v["version"].as_u64()), (Some("sip-policy"), Some(2)));
    assert_eq!((v["task"].as_str(), v["sample_period_s"].as_f64()), (Some("balance"), Some(0.02)));
    assert_eq!(Network::from_json(&text).unwrap(), n);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.json");
    std::fs::write(&path, &text).unwrap();
    assert_eq!(Network::load(&path).unwrap(), n);
    // Version 1: the same network in the layout of the 4-H-2 file.
    let v1 = h16();
    assert_eq!((v1.inputs, v1.widths(), v1.task.as_deref()), (InputLayout::State, vec![4, 16, 2], None));
    assert_eq!(Network::from_json(&v1.to_json()).unwrap(), v1, "written again as version 2, unchanged");
}

fn check(good: &serde_json::Value, edit: &dyn Fn(&mut serde_json::Value), field: &str) -> String {
    let mut v = good.clone();
    edit(&mut v);
    match Network::from_json(&v.to_string()) {
        Err(FileError::Field { field: f, problem }) => {
            assert_eq!(f, field, "problem: {problem}");
            problem
        }
        other => panic!("expected an error on {field}, got {other:?}"),
    }
}

#[test]
fn bad_version_1_files_name_the_field() {
    let good: serde_json::Value = serde_json::from_str(&fixture("policy_h16.json")).unwrap();
    let check = |e: &dyn Fn(&mut serde_json::Value), f: &str| check(&good, e, f);
    check(&|v| v["format"] = "other".into(), "format");
    check(&|v| v["version"] = 3.into(), "version");
    check(&|v| v["hidden"] = 0.into(), "hidden");
    check(&|v| v["hidden"] = 300.into(), "hidden");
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
    // A key of version 2 in a version-1 file.
    check(&|v| v["layers"] = serde_json::json!([]), "layers");
    // Finite in f64 but beyond f32: the inference would see infinity. Named, with the value.
    let p = check(&|v| v["W1"][3][2] = 3.5e38.into(), "W1[3][2]");
    assert!(p.contains("f32 range"), "{p}");
    check(&|v| v["mean_scale"] = 1e39.into(), "mean_scale");
    // 1e999 is not representable: serde_json rejects it as JSON.
    assert!(matches!(Network::from_json("{\"format\": 1e999}"), Err(FileError::Json(_))));
    assert!(matches!(Network::from_json("not json"), Err(FileError::Json(_))));
    assert!(matches!(Network::load("/nonexistent/policy.json"), Err(FileError::Io { .. })));
}

/// Issue 26.5: files that change what reaches the motor without a word are refused at load,
/// naming the key: a key given twice (a second `mean_scale` turned a policy into +-10 V
/// bang-bang), version-1 fields in a version-2 file, outputs that overflow the f32 inference.
#[test]
fn issue_26_5_duplicate_keys_foreign_keys_and_overflowing_outputs_are_refused() {
    let text = fixture("policy_h16.json");
    let twice = text.replacen("\"mean_scale\"", "\"mean_scale\": 1000.0, \"mean_scale\"", 1);
    let e = Network::from_json(&twice).unwrap_err().to_string();
    assert!(e.contains("`mean_scale` is given twice"), "{e}");
    let twice_inner = text.replacen("\"metadata\": {", "\"metadata\": {\"seed\": 1, \"seed\": 2, ", 1);
    assert!(Network::from_json(&twice_inner).unwrap_err().to_string().contains("given twice"));
    let v2: serde_json::Value = serde_json::from_str(&shallow(4, GaussianHead::PAPER).to_json()).unwrap();
    let p = check(&v2, &|v| v["W1"] = serde_json::json!([[1, 2, 3, 4]]), "W1");
    assert!(p.contains("not a key of a version-2"), "{p}");
    check(&v2, &|v| v["hidden"] = 4.into(), "hidden");
    check(&v2, &|v| v["layers"][0]["scale"] = 4.into(), "layers[0].scale");
    // Every weight finite in f32, the outputs not: refused, naming the layer.
    let p = check(
        &v2,
        &|v| {
            for r in v["layers"][0]["W"].as_array_mut().unwrap() {
                *r = serde_json::json!([3e37, 3e37, 3e37, 3e37]);
            }
        },
        "layers[0]",
    );
    assert!(p.contains("overflow"), "{p}");
    check(&v2, &|v| v["mean_scale"] = 3e37.into(), "mean_scale");
    check(&v2, &|v| v["sample_period_s"] = (-1.0).into(), "sample_period_s");
    check(&v2, &|v| v["task"] = 7.into(), "task");
}

/// Issue 13 (unbounded memory) and 26.4 (a FIFO blocks): a stream or device is refused before
/// it is read, and a regular file larger than MAX_FILE_BYTES after that much, not read whole.
#[cfg(unix)]
#[test]
fn an_endless_weight_file_is_refused_after_the_size_cap() {
    let err = Network::load("/dev/zero").unwrap_err();
    assert!(matches!(err, FileError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("not a regular file"), "{err}");
    let d = std::env::temp_dir().join(format!("sip-huge-{}.json", std::process::id()));
    std::fs::File::create(&d).unwrap().set_len(1 << 30).unwrap(); // sparse: 1 GiB of zeros
    let err = Network::load(&d).unwrap_err();
    let _ = std::fs::remove_file(&d);
    assert!(err.to_string().contains("larger than"), "{err}");
}
