//! `sip export`: every format checked against the Rust inference, not just written.

use crate::cli::{sip, text};
use rand::{Rng, SeedableRng};
use std::path::Path;
use std::process::Command;

const FIXTURE: &str = "tests/fixtures/policy_h16.json";
/// A version-2 weight file: a 5-16-8-2 network (tanh, relu) on the sin/cos input layout.
const DEEP: &str = "tests/fixtures/policy_deep.json";

/// The generated Rust module of the fixture, compiled into this test binary.
mod generated {
    include!("fixtures/sip_policy_weights_h16.rs");
}

/// The generated Rust module of the version-2 fixture.
mod generated_deep {
    include!("fixtures/sip_policy_weights_deep.rs");
}

/// A hand-made 6-8-2 network on the double pendulum's layout (`dip_state`).
const DIP: &str = "tests/fixtures/policy_dip.json";

/// The generated Rust module of the double-pendulum fixture.
mod generated_dip {
    include!("fixtures/sip_policy_weights_dip.rs");
}

/// A hand-made 8-12-8-2 network (tanh, relu) on the double pendulum's sin/cos layout
/// (`dip_sin_cos`, the double swing-up's).
const DIP_SWING: &str = "tests/fixtures/policy_dip_swingup.json";

/// The generated Rust module of the double swing-up fixture.
mod generated_dip_swing {
    include!("fixtures/sip_policy_weights_dip_swingup.rs");
}

/// Double-pendulum states: `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`, the angles
/// within `+-angle` rad.
fn dip_observations(n: usize, angle: f32) -> Vec<[f32; 6]> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    (0..n)
        .map(|_| {
            [
                rng.random_range(-0.4..0.4),
                rng.random_range(-angle..angle),
                rng.random_range(-angle..angle),
                rng.random_range(-1.0..1.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            ]
        })
        .collect()
}

#[test]
fn the_double_pendulums_policy_exports_and_its_rust_and_c_are_its_inference() {
    assert_eq!(generated_dip::WIDTHS, [6, 8, 2]);
    assert_eq!(generated_dip::POLICY.inputs, sip_policy::net::InputLayout::DipState);
    dip_export_matches(DIP, "tests/fixtures/sip_policy_weights_dip.rs", &generated_dip::POLICY, 0.2);
}

#[test]
fn the_double_swing_ups_policy_exports_and_its_rust_and_c_are_its_inference_over_whole_turns() {
    assert_eq!(generated_dip_swing::WIDTHS, [8, 12, 8, 2]);
    assert_eq!(generated_dip_swing::POLICY.inputs, sip_policy::net::InputLayout::DipSinCos);
    // Both links over several turns: the features are each angle's sine and cosine.
    dip_export_matches(
        DIP_SWING,
        "tests/fixtures/sip_policy_weights_dip_swingup.rs",
        &generated_dip_swing::POLICY,
        10.0,
    );
}

/// The double-pendulum weight file `path` exports to the committed Rust module `committed`
/// (compiled in as `module`), whose bits are the file's, and to C whose numbers are the Rust
/// inference's, on states with angles within `+-angle` rad; every other format writes.
fn dip_export_matches(path: &str, committed: &str, module: &sip_policy::net::NetRef<'static>, angle: f32) {
    // Rust: the committed module is what the exporter writes, and its bits are the file's.
    let dir = tempfile::tempdir().unwrap();
    export(path, "rust", dir.path());
    let fresh = std::fs::read_to_string(dir.path().join("sip_policy_weights.rs")).unwrap();
    let kept = std::fs::read_to_string(committed).unwrap();
    assert_eq!(fresh, kept, "regenerate {committed} with `sip export --format rust`");
    module.check().unwrap();
    let f = sip_policy::file::Network::load(path).unwrap().to_f32();
    let obs = dip_observations(1000, angle);
    for o in &obs {
        let s = o.map(|v| v as f64);
        let (a, b) = (module.distribution(&s), f.as_ref().distribution(&s));
        assert_eq!((a.0.to_bits(), a.1.to_bits()), (b.0.to_bits(), b.1.to_bits()));
    }
    // C: six numbers in, the Rust inference's numbers out.
    export(path, "c", dir.path());
    let header = std::fs::read_to_string(dir.path().join("sip_policy.h")).unwrap();
    assert!(header.contains("sip_policy_mean_action(const float s[6])") && header.contains("alpha2_dot"), "{header}");
    let harness = r#"
#include <stdio.h>
#include "sip_policy.h"
int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "r");
    float s[6], m, sd;
    (void)argc;
    if (!f) return 2;
    while (fscanf(f, "%f %f %f %f %f %f", &s[0], &s[1], &s[2], &s[3], &s[4], &s[5]) == 6) {
        sip_policy_distribution(s, &m, &sd);
        if (m != sip_policy_mean_action(s)) return 3;
        printf("%.9g %.9g\n", m, sd);
    }
    fclose(f);
    return 0;
}
"#;
    std::fs::write(dir.path().join("main.c"), harness).unwrap();
    let exe = dir.path().join("policy");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args(["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o"])
        .arg(&exe)
        .arg(dir.path().join("main.c"))
        .arg(dir.path().join("sip_policy.c"))
        .arg(format!("-I{}", dir.path().display()))
        .arg("-lm")
        .output()
        .expect("a C compiler (cc) is needed for this test");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let lines: String = obs.iter().map(|o| o.iter().map(|v| format!("{v:?} ")).collect::<String>() + "\n").collect();
    let p = dir.path().join("obs6.txt");
    std::fs::write(&p, lines).unwrap();
    let run = Command::new(&exe).arg(&p).output().unwrap();
    assert!(run.status.success());
    let got = parse_pairs(&text(&run.stdout));
    assert_eq!(got.len(), 1000);
    for (i, ((gm, gs), o)) in got.iter().zip(&obs).enumerate() {
        let (wm, ws) = f.as_ref().distribution(&o.map(|v| v as f64));
        assert!(close(*gm, wm as f64) && close(*gs, ws as f64), "obs {i}: C ({gm}, {gs}) vs Rust ({wm}, {ws})");
    }
    // Every other format writes.
    for format in ["matlab", "onnx", "csv"] {
        export(path, format, dir.path());
    }
}

fn observations(n: usize) -> Vec<[f32; 4]> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(42);
    (0..n)
        .map(|_| {
            [
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.25..0.25),
                rng.random_range(-1.0..1.0),
                rng.random_range(-3.0..3.0),
            ]
        })
        .collect()
}

fn reference(path: &str, obs: &[[f32; 4]]) -> Vec<(f32, f32)> {
    let f = sip_policy::file::Network::load(path).unwrap().to_f32();
    obs.iter().map(|o| f.as_ref().distribution(&o.map(|v| v as f64))).collect()
}

/// Observations for `path`: the balance range, or the whole circle for a sin/cos network.
fn observations_for(path: &str, n: usize) -> Vec<[f32; 4]> {
    let mut obs = observations(n);
    if path == DEEP {
        for (k, o) in obs.iter_mut().enumerate() {
            o[1] *= 12.5 * (1.0 + (k % 3) as f32); // up to about +-9.4 rad: every turn of the circle
        }
    }
    obs
}

fn export(path: &str, format: &str, dir: &Path) {
    let out = sip(&["export", "--weights", path, "--format", format, "--out", dir.to_str().unwrap()], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * (1.0 + b.abs())
}

fn obs_file(dir: &Path, obs: &[[f32; 4]]) -> std::path::PathBuf {
    let p = dir.join("obs.txt");
    let s: String = obs.iter().map(|o| format!("{:?} {:?} {:?} {:?}\n", o[0], o[1], o[2], o[3])).collect();
    std::fs::write(&p, s).unwrap();
    p
}

fn parse_pairs(s: &str) -> Vec<(f64, f64)> {
    s.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            (v[0], v[1])
        })
        .collect()
}

#[test]
fn generated_rust_module_is_current_and_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    export(FIXTURE, "rust", dir.path());
    let fresh = std::fs::read_to_string(dir.path().join("sip_policy_weights.rs")).unwrap();
    let committed = std::fs::read_to_string("tests/fixtures/sip_policy_weights_h16.rs").unwrap();
    assert_eq!(fresh, committed, "regenerate tests/fixtures/sip_policy_weights_h16.rs with `sip export --format rust`");
    let f = sip_policy::file::Network::load(FIXTURE).unwrap().to_f32();
    assert_eq!(generated::WIDTHS, [4, 16, 2]);
    generated::POLICY.check().unwrap();
    for o in observations(1000) {
        let s = o.map(|v| v as f64);
        let (a, b) = (generated::POLICY.distribution(&s), f.as_ref().distribution(&s));
        assert_eq!((a.0.to_bits(), a.1.to_bits()), (b.0.to_bits(), b.1.to_bits()));
    }
}

#[test]
fn c_export_compiles_and_matches_the_rust_inference() {
    for path in [FIXTURE, DEEP] {
        c_export_matches(path);
    }
}

fn c_export_matches(path: &str) {
    let dir = tempfile::tempdir().unwrap();
    export(path, "c", dir.path());
    let harness = r#"
#include <stdio.h>
#include "sip_policy.h"
int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "r");
    float s[4], m, sd;
    (void)argc;
    if (!f) return 2;
    while (fscanf(f, "%f %f %f %f", &s[0], &s[1], &s[2], &s[3]) == 4) {
        sip_policy_distribution(s, &m, &sd);
        if (m != sip_policy_mean_action(s)) return 3;
        printf("%.9g %.9g\n", m, sd);
    }
    fclose(f);
    return 0;
}
"#;
    std::fs::write(dir.path().join("main.c"), harness).unwrap();
    let exe = dir.path().join("policy");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args(["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o"])
        .arg(&exe)
        .arg(dir.path().join("main.c"))
        .arg(dir.path().join("sip_policy.c"))
        .arg(format!("-I{}", dir.path().display()))
        .arg("-lm")
        .output()
        .expect("a C compiler (cc) is needed for this test");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let obs = observations_for(path, 1000);
    let run = Command::new(&exe).arg(obs_file(dir.path(), &obs)).output().unwrap();
    assert!(run.status.success());
    let got = parse_pairs(&text(&run.stdout));
    let want = reference(path, &obs);
    assert_eq!(got.len(), 1000);
    for (i, ((gm, gs), (wm, ws))) in got.iter().zip(&want).enumerate() {
        assert!(
            close(*gm, *wm as f64) && close(*gs, *ws as f64),
            "{path} obs {i}: C ({gm}, {gs}) vs Rust ({wm}, {ws})"
        );
    }
}

fn octave() -> Option<&'static str> {
    ["octave-cli", "octave"]
        .into_iter()
        .find(|o| Command::new(o).arg("--version").output().map(|r| r.status.success()).unwrap_or(false))
}

#[test]
fn matlab_export_runs_in_octave_and_the_mat_file_reads_back() {
    let Some(oct) = octave() else {
        assert!(
            std::env::var_os("SIP_REQUIRE_OCTAVE").is_none(),
            "SIP_REQUIRE_OCTAVE is set but GNU Octave is not installed"
        );
        eprintln!(
            "NOT RUN: GNU Octave (octave-cli) is not installed, so the MATLAB export was not executed here \
             (scripts/test.sh installs it from Debian's packages when it can)"
        );
        return;
    };
    for path in [FIXTURE, DEEP] {
        octave_matches(oct, path);
    }
    // The double pendulum's layouts: six states in, both links' sines and cosines over several
    // turns for the swing-up's.
    for (path, angle) in [(DIP, 0.2), (DIP_SWING, 10.0)] {
        let dir = tempfile::tempdir().unwrap();
        export(path, "matlab", dir.path());
        let obs = dip_observations(300, angle);
        let p = dir.path().join("obs6.txt");
        let lines: String =
            obs.iter().map(|o| o.iter().map(|v| format!("{v:?} ")).collect::<String>() + "\n").collect();
        std::fs::write(&p, lines).unwrap();
        let script = format!(
            "S = load('{}'); for k = 1:rows(S), [m, s] = sip_policy(S(k, :)'); printf('%.12g %.12g\\n', m, s); end",
            p.display()
        );
        let run = Command::new(oct)
            .args(["--no-gui", "--quiet", "--eval", &script])
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(run.status.success(), "{}\n{}", text(&run.stdout), text(&run.stderr));
        let got = parse_pairs(&text(&run.stdout));
        assert_eq!(got.len(), 300);
        let f = sip_policy::file::Network::load(path).unwrap().to_f32();
        for (i, ((gm, gs), o)) in got.iter().zip(&obs).enumerate() {
            let (wm, ws) = f.as_ref().distribution(&o.map(|v| v as f64));
            assert!(
                close(*gm, wm as f64) && close(*gs, ws as f64),
                "{path} obs {i}: Octave ({gm}, {gs}) vs Rust ({wm}, {ws})"
            );
        }
    }
}

fn octave_matches(oct: &str, path: &str) {
    let dir = tempfile::tempdir().unwrap();
    export(path, "matlab", dir.path());
    let obs = observations_for(path, 1000);
    let obs_path = obs_file(dir.path(), &obs);
    let mat_probe = if path == DEEP {
        "printf('MAT %d %d %d %d %.17g %.17g %d\\n', rows(W1), columns(W1), rows(W3), columns(W3), W1(2, 3), b3(2), layers);"
    } else {
        "printf('MAT %d %d %d %d %.17g %.17g %d\\n', rows(W1), columns(W1), rows(W2), columns(W2), W1(2, 3), b2(2), layers);"
    };
    let script = format!(
        "S = load('{}'); load('{}'); \
         for k = 1:rows(S), [m, s] = sip_policy(S(k, :)'); u = sip_policy_action(S(k, :)'); \
         if u ~= m, exit(3); end; printf('%.12g %.12g\\n', m, s); end; {mat_probe}",
        obs_path.display(),
        dir.path().join("sip_policy.mat").display()
    );
    let run =
        Command::new(oct).args(["--no-gui", "--quiet", "--eval", &script]).current_dir(dir.path()).output().unwrap();
    assert!(run.status.success(), "{}\n{}", text(&run.stdout), text(&run.stderr));
    let stdout = text(&run.stdout);
    let (mat, rows): (Vec<&str>, Vec<&str>) = stdout.lines().partition(|l| l.starts_with("MAT "));
    let got = parse_pairs(&rows.join("\n"));
    let want = reference(path, &obs);
    assert_eq!(got.len(), 1000);
    for (i, ((gm, gs), (wm, ws))) in got.iter().zip(&want).enumerate() {
        assert!(
            close(*gm, *wm as f64) && close(*gs, *ws as f64),
            "{path} obs {i}: Octave ({gm}, {gs}) vs Rust ({wm}, {ws})"
        );
    }
    let f: Vec<&str> = mat[0].split_whitespace().collect();
    if path == DEEP {
        let n = sip_policy::file::Network::from_json(&std::fs::read_to_string(DEEP).unwrap()).unwrap();
        assert_eq!(&f[1..5], ["16", "5", "2", "8"]);
        assert_eq!(f[5].parse::<f64>().unwrap(), n.layers[0].w[1][2]);
        assert_eq!(f[6].parse::<f64>().unwrap(), n.layers[2].b[1]);
        assert_eq!(f[7], "3");
    } else {
        let n = sip_policy::file::Network::load(FIXTURE).unwrap();
        assert_eq!(&f[1..5], ["16", "4", "2", "16"]);
        assert_eq!(f[5].parse::<f64>().unwrap(), n.layers[0].w[1][2]);
        assert_eq!(f[6].parse::<f64>().unwrap(), n.layers[1].b[1]);
        assert_eq!(f[7], "2");
    }
}

/// A version-2 network's Rust module: current, and bit-identical to loading the weight file;
/// its CSV files read back exactly.
#[test]
fn the_deeper_networks_rust_module_is_current_and_bit_identical_and_its_csv_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    export(DEEP, "rust", dir.path());
    let fresh = std::fs::read_to_string(dir.path().join("sip_policy_weights.rs")).unwrap();
    let committed = std::fs::read_to_string("tests/fixtures/sip_policy_weights_deep.rs").unwrap();
    assert_eq!(
        fresh, committed,
        "regenerate tests/fixtures/sip_policy_weights_deep.rs with `sip export --format rust`"
    );
    let n = sip_policy::file::Network::from_json(&std::fs::read_to_string(DEEP).unwrap()).unwrap();
    let f = n.to_f32();
    generated_deep::POLICY.check().unwrap();
    for o in observations_for(DEEP, 1000) {
        let s = o.map(|v| v as f64);
        let (a, b) = (generated_deep::POLICY.distribution(&s), f.as_ref().distribution(&s));
        assert_eq!((a.0.to_bits(), a.1.to_bits()), (b.0.to_bits(), b.1.to_bits()));
    }
    export(DEEP, "csv", dir.path());
    let read = |name: &str| -> Vec<Vec<f64>> {
        let mut rd = csv::ReaderBuilder::new().has_headers(false).from_path(dir.path().join(name)).unwrap();
        rd.records().map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect()).collect()
    };
    for (l, layer) in n.layers.iter().enumerate() {
        assert_eq!(read(&format!("W{}.csv", l + 1)), layer.w);
        assert_eq!(read(&format!("b{}.csv", l + 1)), layer.b.iter().map(|v| vec![*v]).collect::<Vec<_>>());
    }
    let table = std::fs::read_to_string(dir.path().join("layers.csv")).unwrap();
    assert_eq!(table, "layer,inputs,outputs,activation\n1,5,16,tanh\n2,16,8,relu\n3,8,2,identity\n");
    assert!(std::fs::read_to_string(dir.path().join("scaling.csv")).unwrap().contains("inputs,sin_cos"));
}

#[test]
fn csv_export_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    export(FIXTURE, "csv", dir.path());
    let n = sip_policy::file::Network::load(FIXTURE).unwrap();
    let read = |name: &str| -> Vec<Vec<f64>> {
        let mut rd = csv::ReaderBuilder::new().has_headers(false).from_path(dir.path().join(name)).unwrap();
        rd.records().map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect()).collect()
    };
    assert_eq!(read("W1.csv"), n.layers[0].w);
    assert_eq!(read("b1.csv"), n.layers[0].b.iter().map(|v| vec![*v]).collect::<Vec<_>>());
    assert_eq!(read("W2.csv"), n.layers[1].w);
    assert_eq!(read("b2.csv"), n.layers[1].b.iter().map(|v| vec![*v]).collect::<Vec<_>>());
    let sc = std::fs::read_to_string(dir.path().join("scaling.csv")).unwrap();
    assert!(sc.contains("mean_scale,10.0"), "{sc}");
}

#[test]
fn export_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"W1\": []}").unwrap();
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "x").unwrap();
    let out_dir = dir.path().join("out");
    let o = out_dir.to_str().unwrap();
    for (args, needle) in [
        (vec!["export", "--weights", bad.to_str().unwrap(), "--format", "c", "--out", o], "--weights"),
        (vec!["export", "--weights", "/nonexistent.json", "--format", "c", "--out", o], "--weights"),
        (vec!["export", "--weights", FIXTURE, "--format", "simulink", "--out", o], "invalid value 'simulink'"),
        (
            vec!["export", "--weights", FIXTURE, "--format", "c", "--out", blocker.join("sub").to_str().unwrap()],
            "--out",
        ),
        (vec!["export", "--weights", FIXTURE, "--out", o], "--format"),
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", text(&r.stderr));
        assert!(text(&r.stderr).contains(needle), "{args:?}: {}", text(&r.stderr));
    }
    assert!(!out_dir.exists(), "nothing written on bad input");
    // A read-only directory (when not running as root, which ignores permissions).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        if std::fs::write(ro.join("probe"), "x").is_err() {
            let r = sip(&["export", "--weights", FIXTURE, "--format", "onnx", "--out", ro.to_str().unwrap()], "");
            assert_eq!(r.status.code(), Some(2));
            assert!(text(&r.stderr).contains("--out"));
        }
    }
}

#[test]
fn all_formats_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = sip(&["export", "--weights", FIXTURE, "--format", "all", "--out", dir.path().to_str().unwrap()], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    for f in [
        "sip_policy.m",
        "sip_policy_action.m",
        "sip_policy.mat",
        "sip_policy.h",
        "sip_policy.c",
        "sip_policy_weights.rs",
        "sip_policy.onnx",
        "W1.csv",
    ] {
        assert!(names.iter().any(|n| n == f), "{f} missing from {names:?}");
    }
    assert_eq!(text(&out.stdout).lines().count(), 13);
    assert!(!names.iter().any(|n| n.starts_with(".sip-tmp")), "no temporary files left: {names:?}");
}
