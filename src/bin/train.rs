//! `train`: the same as `sip train` (the project's main job).
use clap::Parser;

/// Train a policy that balances the IP02 pendulum (Vanilla Policy Gradient, the paper's
/// Algorithm 1). Same flags as `sip train`.
#[derive(Debug, Parser)]
#[command(name = "train", version, about)]
struct Args {
    #[command(flatten)]
    train: sip::cli::TrainCommand,
}

fn main() {
    let args = Args::parse();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if let Err(e) = sip::run(sip::cli::Cli { command: sip::cli::Command::Train(args.train) }, &mut out) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
