//! `sip export`: write a policy in the requested formats.

use crate::cli::{ExportArgs, FormatChoice};
use crate::{CmdResult, Flag};
use sip_policy::file::Network;
use sip_train::export::{Format, export};
use sip_train::output;
use std::io::Write;
use std::path::Path;

/// Run `sip export`: one line per file written.
pub fn run(args: ExportArgs, out: &mut dyn Write) -> CmdResult {
    let mut formats = Vec::new();
    for choice in &args.formats {
        let f = match choice {
            FormatChoice::All => Format::ALL.to_vec(),
            FormatChoice::One(f) => vec![*f],
        };
        for x in f {
            if !formats.contains(&x) {
                formats.push(x);
            }
        }
    }
    let n = Network::load(&args.weights).flag("--weights")?;
    // Build every file before writing any: a failure leaves the directory as it was.
    let mut files = Vec::new();
    for f in formats {
        files.extend(export(&n, f, &args.weights)?);
    }
    let dir = Path::new(&args.out);
    let named: Vec<(String, Vec<u8>)> = files.into_iter().map(|f| (f.name.to_string(), f.bytes)).collect();
    for path in output::write_export(dir, &named).flag("--out")? {
        writeln!(out, "{}", path.display())?;
    }
    Ok(())
}
