use clap::Parser;

fn main() {
    let cli = sip::cli::Cli::parse();
    let stdout = std::io::stdout();
    let mut out = sip::term::Lenient::new(stdout.lock());
    sip::exit(sip::run(cli, &mut out), &mut out);
}
