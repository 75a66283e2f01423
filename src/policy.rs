//! `sip policy`: query a weight file, or write a fresh one.

use crate::cli::PolicyArgs;
use crate::{CmdResult, Flag, parse_floats, usage};
use rand::SeedableRng;
use sip_policy::file::Network;
use sip_policy::gaussian::GaussianPolicy;
use sip_policy::net::{Activation, GaussianHead, InputLayout, MAX_WIDTH};
use sip_train::output;
use std::io::Write;

/// Run `sip policy`.
pub fn run(args: PolicyArgs, out: &mut dyn Write) -> CmdResult {
    match (&args.obs, args.init) {
        (Some(obs), None) => {
            let f = Network::load(&args.weights).flag("--weights")?.to_f32();
            f.as_ref().check().map_err(|e| usage(format!("--weights: layers: {e}")))?;
            // Four numbers for a single-pendulum policy, six for a double-pendulum one.
            let obs: Vec<f64> = match f.inputs.state_len() {
                6 => parse_floats::<6>("--obs", obs)?.to_vec(),
                _ => parse_floats::<4>("--obs", obs)?.to_vec(),
            };
            if obs.iter().any(|v| !(*v as f32).is_finite()) {
                return Err(usage("--obs: beyond the f32 range of the inference"));
            }
            // The observation rounded to f32, as the deployed loop sees it.
            let obs: Vec<f64> = obs.iter().map(|v| *v as f32 as f64).collect();
            let (mean, std) = f.as_ref().distribution(&obs);
            let line = serde_json::json!({"mean": mean as f64, "std": std as f64});
            writeln!(out, "{line}")?;
            Ok(())
        }
        (None, Some(seed)) => {
            if !(1..=MAX_WIDTH).contains(&args.hidden) {
                return Err(usage(format!("--hidden: must be in 1..={MAX_WIDTH} units")));
            }
            let head = GaussianHead { mean_scale: args.mean_scale, std_scale: args.std_scale, ..GaussianHead::PAPER };
            if !head.is_valid() {
                return Err(usage("--mean-scale/--std-scale: must be finite and > 0"));
            }
            let file = output::PendingFile::new(&args.weights).flag("--weights")?;
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let p = GaussianPolicy::<f64>::init(
                InputLayout::State,
                &[args.hidden],
                Activation::Relu,
                args.init_scheme,
                1.0,
                vec![1.0; 4],
                head,
                &mut rng,
            )
            .map_err(|e| usage(format!("--hidden: {e}")))?;
            let mut n = p.to_network();
            n.metadata.insert("init".into(), serde_json::json!({"seed": seed, "scheme": args.init_scheme.name()}));
            file.write(n.to_json().as_bytes())?;
            Ok(())
        }
        _ => Err(usage("give exactly one of --obs X,ALPHA,XDOT,ALPHADOT or --init SEED")),
    }
}
