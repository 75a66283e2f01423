//! Weight file version 2: deeper networks with declared activations and input layout.

use sip_policy::file::Network;
use sip_policy::net::{Activation, InputLayout};

fn tanh_net() -> Network {
    let text = r#"{"format": "sip-policy", "version": 2, "inputs": "sin_cos",
      "layers": [
        {"W": [[0.1, -0.2, 0.3, 0.05, -0.1], [0.2, 0.1, -0.3, 0.4, 0.02], [-0.5, 0.3, 0.1, -0.2, 0.2]], "b": [0.01, -0.02, 0.03], "activation": "tanh"},
        {"W": [[0.3, -0.1, 0.2], [0.1, 0.4, -0.2]], "b": [0.0, 0.1], "activation": "relu"},
        {"W": [[1.5, -0.7], [0.2, 0.3]], "b": [0.05, -1.0], "activation": "identity"}],
      "obs_scale": [1, 1, 1, 0.5, 0.2], "mean_scale": 10.0, "std_scale": 1.0, "std_floor": 0.001}"#;
    Network::from_json(text).unwrap()
}

/// The same network of a single-pendulum layout evaluated independently, in f64, with plain
/// loops.
fn reference(n: &Network, s: [f64; 4]) -> (f64, f64) {
    let mut h: Vec<f64> = match n.inputs {
        InputLayout::SinCos => vec![s[0], s[1].sin(), s[1].cos(), s[2], s[3]],
        _ => s.to_vec(),
    };
    for (v, k) in h.iter_mut().zip(&n.obs_scale) {
        *v *= k;
    }
    for l in &n.layers {
        h =
            l.w.iter()
                .zip(&l.b)
                .map(|(row, b)| {
                    let z = b + row.iter().zip(&h).map(|(w, x)| w * x).sum::<f64>();
                    match l.activation {
                        Activation::Relu => z.max(0.0),
                        Activation::Tanh => z.tanh(),
                        Activation::Identity => z,
                    }
                })
                .collect();
    }
    (h[0] * n.head.mean_scale, sip_policy::softplus_f64(h[1]) * n.head.std_scale + n.head.std_floor)
}

#[test]
fn a_deeper_network_infers_as_an_independent_f64_evaluation() {
    let n = tanh_net();
    let f = n.to_f32();
    let r = f.as_ref();
    r.check().unwrap();
    for k in 0..200 {
        let t = k as f64 * 0.37;
        let s = [0.2 * t.sin(), 3.0 * (0.7 * t).cos() + t, 0.5 * t.cos(), 2.0 * (1.3 * t).sin()];
        let (m, sd) = r.distribution(&s);
        let (mr, sr) = reference(&n, s);
        assert!((m as f64 - mr).abs() < 1e-5 * (1.0 + mr.abs()), "{s:?}: {m} vs {mr}");
        assert!((sd as f64 - sr).abs() < 1e-5 * (1.0 + sr.abs()));
        assert_eq!(r.mean_action(&s), m);
    }
    // The sin/cos layout sees the angle modulo a turn.
    let s = [0.1, 0.3, 0.0, 0.0];
    let turned = [0.1, 0.3 + 2.0 * std::f64::consts::PI, 0.0, 0.0];
    assert!((r.mean_action(&s) - r.mean_action(&turned)).abs() < 1e-5);
}

/// The f32 inference's sums in the order its module docs fix, written out independently: a
/// unit with fewer than 8 inputs from its bias, input after input; a wider one in 8 lanes
/// (lane `l` takes inputs `l`, `l + 8`, ...), then `((l0 + l4) + (l2 + l6)) + ((l1 + l5) +
/// (l3 + l7))`, then the bias.
fn reference_f32(n: &Network, s: &[f64]) -> [f32; 2] {
    let mut f = [0.0f32; sip_policy::net::MAX_FEATURES];
    n.inputs.features(s, &mut f);
    let mut h: Vec<f32> = f[..n.inputs.len()].iter().zip(&n.obs_scale).map(|(v, k)| v * *k as f32).collect();
    for l in &n.layers {
        h =
            l.w.iter()
                .zip(&l.b)
                .map(|(row, b)| {
                    let row: Vec<f32> = row.iter().map(|w| *w as f32).collect();
                    let b = *b as f32;
                    let z = if row.len() < 8 {
                        let mut acc = b;
                        for (w, x) in row.iter().zip(&h) {
                            acc += w * x;
                        }
                        acc
                    } else {
                        let mut lanes = [0.0f32; 8];
                        for (i, (w, x)) in row.iter().zip(&h).enumerate() {
                            lanes[i % 8] += w * x;
                        }
                        let t = ((lanes[0] + lanes[4]) + (lanes[2] + lanes[6]))
                            + ((lanes[1] + lanes[5]) + (lanes[3] + lanes[7]));
                        b + t
                    };
                    match l.activation {
                        Activation::Relu => {
                            if z > 0.0 {
                                z
                            } else {
                                0.0
                            }
                        }
                        Activation::Tanh => libm::tanhf(z),
                        Activation::Identity => z,
                    }
                })
                .collect();
    }
    [h[0], h[1]]
}

#[test]
fn the_f32_inference_sums_in_its_documented_order_bit_for_bit() {
    // Every layer width from 1 to 9 in and out, the narrow (< 8 inputs) and the lane-wise sums,
    // each activation, and networks wider than the narrow buffers (up to 200 units).
    let chains: [(&str, &[usize]); 7] = [
        ("state", &[4, 7, 9, 3, 2]),
        ("state", &[4, 1, 2, 5, 6, 8, 2]),
        ("sin_cos", &[5, 64, 64, 2]),
        ("dip_state", &[6, 16, 2]),
        ("state", &[4, 200, 9, 2]),
        ("dip_state", &[6, 65, 2]),
        ("dip_sin_cos", &[8, 24, 9, 2]),
    ];
    let mut seed = 12345u64;
    let mut next = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    for (c, (inputs, widths)) in chains.iter().enumerate() {
        let acts = ["relu", "tanh", "relu", "tanh", "relu", "relu"];
        let layers: Vec<String> = widths
            .windows(2)
            .enumerate()
            .map(|(l, w)| {
                let rows: Vec<String> = (0..w[1])
                    .map(|_| format!("[{}]", (0..w[0]).map(|_| format!("{:.6}", next())).collect::<Vec<_>>().join(",")))
                    .collect();
                let b: Vec<String> = (0..w[1]).map(|_| format!("{:.6}", 0.3 * next())).collect();
                let act = if l + 2 == widths.len() { "identity" } else { acts[(l + c) % acts.len()] };
                format!(r#"{{"W": [{}], "b": [{}], "activation": "{act}"}}"#, rows.join(","), b.join(","))
            })
            .collect();
        let text = format!(
            r#"{{"format": "sip-policy", "version": 2, "inputs": "{inputs}", "layers": [{}], "obs_scale": [{}],
              "mean_scale": 10.0, "std_scale": 1.0, "std_floor": 0.001}}"#,
            layers.join(","),
            (0..widths[0]).map(|i| format!("{}", 0.5 + 0.25 * i as f64)).collect::<Vec<_>>().join(",")
        );
        let n = Network::from_json(&text).unwrap();
        let f = n.to_f32();
        let r = f.as_ref();
        r.check().unwrap();
        for _ in 0..100 {
            let s: Vec<f64> = (0..n.inputs.state_len()).map(|_| 2.0 * next()).collect();
            let got = r.raw_outputs(&s);
            let want = reference_f32(&n, &s);
            assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits), "{widths:?} at {s:?}: {got:?} vs {want:?}");
        }
    }
}

#[test]
fn bad_version_2_files_name_their_field() {
    let good = tanh_net().to_json();
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut w = v.clone();
        f(&mut w);
        Network::from_json(&w.to_string()).unwrap_err().to_string()
    };
    assert!(with(&|w| w["inputs"] = "polar".into()).contains("`inputs`"));
    assert!(with(&|w| w["layers"][0]["activation"] = "swish".into()).contains("layers[0].activation"));
    assert!(with(&|w| w["layers"][2]["activation"] = "tanh".into()).contains("layers[2].activation"));
    assert!(with(&|w| w["layers"][1]["W"][0] = serde_json::json!([1.0])).contains("layers[1].W[0]"));
    assert!(with(&|w| w["layers"][2]["b"] = serde_json::json!([0.0, 0.0, 0.0])).contains("2 outputs"));
    assert!(with(&|w| w["layers"][0]["b"][1] = serde_json::json!(1e300)).contains("f32 range"));
    assert!(with(&|w| w["obs_scale"] = serde_json::json!([1, 1, 1, 1])).contains("obs_scale"));
    assert!(with(&|w| w["mean_scale"] = serde_json::json!(0)).contains("mean_scale"));
    assert!(with(&|w| w["layers"] = serde_json::json!([])).contains("layers"));
    // A network that fails the no-alloc check is refused there too.
    let mut f = tanh_net().to_f32();
    f.weights.pop();
    assert!(f.as_ref().check().is_err());
    let _ = f.as_ref().mean_action(&[0.0; 4]); // and evaluating it anyway does not panic
}
