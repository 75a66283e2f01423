//! `train`: the same as `sip train` (the project's main job).
use clap::Parser;

/// Train a policy fit for the IP02 rig (by default ARS against the rig's imperfections, until a
/// validation under them passes; `--preset nominal` is the paper's VPG). Same flags as `sip train`.
#[derive(Debug, Parser)]
#[command(name = "train", version, about)]
struct Args {
    #[command(flatten)]
    train: sip::cli::TrainCommand,
}

fn main() {
    let args = Args::parse();
    let stdout = std::io::stdout();
    let mut out = sip::term::Lenient::new(stdout.lock());
    let result = sip::run(sip::cli::Cli { command: sip::cli::Command::Train(args.train) }, &mut out);
    sip::exit(result, &mut out);
}
