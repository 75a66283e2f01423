//! `sip policy`: query a weight file, or write a fresh one.

use crate::cli::PolicyArgs;
use crate::{CmdResult, Flag, parse_floats, usage};
use rand::SeedableRng;
use sip_policy::Scaling;
use sip_policy::file::{AnyWeights, RUNTIME_HIDDEN_SIZES, Weights};
use sip_policy::train::TrainPolicy;
use sip_train::output;
use std::io::Write;

/// Run `sip policy`.
pub fn run(args: PolicyArgs, out: &mut dyn Write) -> CmdResult {
    match (&args.obs, args.init) {
        (Some(obs), None) => {
            let obs = parse_floats::<4>("--obs", obs)?;
            if obs.iter().any(|v| !(*v as f32).is_finite()) {
                return Err(usage("--obs: beyond the f32 range of the inference"));
            }
            let (mean, std) = match AnyWeights::load(&args.weights).flag("--weights")? {
                AnyWeights::V1(w) => w.distribution_f32(obs.map(|v| v as f32)).map_err(|_| {
                    usage(format!("--weights: hidden size {} is not one of {RUNTIME_HIDDEN_SIZES:?}", w.hidden()))
                })?,
                AnyWeights::V2(n) => {
                    let f = n.to_f32();
                    f.as_ref().check().map_err(|e| usage(format!("--weights: layers: {e}")))?;
                    // The deeper network takes the observation in f64 (its features are computed
                    // from it); the same rounding to f32 as version 1 first.
                    f.as_ref().distribution(obs.map(|v| v as f32 as f64))
                }
            };
            let line = serde_json::json!({"mean": mean as f64, "std": std as f64});
            writeln!(out, "{line}")?;
            Ok(())
        }
        (None, Some(seed)) => {
            if !RUNTIME_HIDDEN_SIZES.contains(&args.hidden) {
                return Err(usage(format!("--hidden: must be one of {RUNTIME_HIDDEN_SIZES:?}")));
            }
            let scaling = Scaling { mean_scale: args.mean_scale, std_scale: args.std_scale, ..Scaling::paper() };
            if !scaling.is_valid() {
                return Err(usage("--mean-scale/--std-scale: must be finite and > 0"));
            }
            let file = output::PendingFile::new(&args.weights).flag("--weights")?;
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let p = TrainPolicy::init(args.hidden, args.init_scheme, scaling, &mut rng);
            let mut w = Weights::from_train(&p);
            w.metadata.insert("init".into(), serde_json::json!({"seed": seed, "scheme": args.init_scheme.name()}));
            file.write(w.to_json().as_bytes())?;
            Ok(())
        }
        _ => Err(usage("give exactly one of --obs X,ALPHA,XDOT,ALPHADOT or --init SEED")),
    }
}
