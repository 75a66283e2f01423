//! `sip export`: write a policy in the requested formats.

use crate::cli::ExportArgs;
use crate::{CmdResult, Failure, usage};
use sip_policy::file::{Weights, write_atomic};
use sip_train::export::{Format, export};
use std::io::Write;
use std::path::Path;

/// Run `sip export`: one line per file written.
pub fn run(args: ExportArgs, out: &mut dyn Write) -> CmdResult {
    let mut formats = Vec::new();
    for name in &args.formats {
        let f: Vec<Format> = if name == "all" {
            Format::ALL.to_vec()
        } else {
            let all: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
            vec![Format::from_name(name).ok_or_else(|| {
                usage(format!("--format: unknown `{name}` (expected one of {}, or all)", all.join(", ")))
            })?]
        };
        for x in f {
            if !formats.contains(&x) {
                formats.push(x);
            }
        }
    }
    let w = Weights::load(&args.weights).map_err(|e| usage(format!("--weights: {e}")))?;
    // Build every file before writing any: a failure leaves the directory as it was.
    let mut files = Vec::new();
    for f in formats {
        files.extend(export(&w, f, &args.weights).map_err(|e| Failure::Runtime(e.into()))?);
    }
    let dir = Path::new(&args.out);
    std::fs::create_dir_all(dir).map_err(|e| usage(format!("--out {}: {e}", dir.display())))?;
    for f in &files {
        let path = dir.join(f.name);
        write_atomic(&path, &f.bytes).map_err(|e| usage(format!("--out {}: {e}", dir.display())))?;
        writeln!(out, "{}", path.display()).map_err(|e| Failure::Runtime(e.into()))?;
    }
    Ok(())
}
