//! CSV: `W{l}.csv` (outputs x inputs) and `b{l}.csv` (outputs x 1) of every layer without
//! headers, `layers.csv` (`layer,inputs,outputs,activation`) and `scaling.csv` (`name,value`:
//! the input layout, `obs_scale_i`, the head's scales), every number in shortest round-trip
//! form.

use super::ExportFile;
use crate::Error;
use sip_policy::file::Network;

pub(super) fn csv_matrix(rows: impl IntoIterator<Item = Vec<f64>>) -> Result<Vec<u8>, Error> {
    let mut wr = ::csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
    for r in rows {
        wr.write_record(r.iter().map(|v| format!("{v:?}")))?;
    }
    wr.into_inner().map_err(|e| Error::Csv(e.into_error().into()))
}

/// Every layer's `W{l}.csv` and `b{l}.csv`, `layers.csv` and `scaling.csv` of `n`.
pub(super) fn files(n: &Network) -> Result<Vec<ExportFile>, Error> {
    // File names must be 'static: at most MAX_LAYERS layers.
    const W: [&str; 8] = ["W1.csv", "W2.csv", "W3.csv", "W4.csv", "W5.csv", "W6.csv", "W7.csv", "W8.csv"];
    const B: [&str; 8] = ["b1.csv", "b2.csv", "b3.csv", "b4.csv", "b5.csv", "b6.csv", "b7.csv", "b8.csv"];
    let mut out = Vec::new();
    let mut table = ::csv::Writer::from_writer(Vec::new());
    table.write_record(["layer", "inputs", "outputs", "activation"])?;
    for (l, layer) in n.layers.iter().enumerate() {
        let name_w = W.get(l).ok_or_else(|| Error::config("layers", "more than 8 layers"))?;
        out.push(ExportFile { name: name_w, bytes: csv_matrix(layer.w.iter().cloned())? });
        out.push(ExportFile { name: B[l], bytes: csv_matrix(layer.b.iter().map(|v| vec![*v]))? });
        let cols = layer.w.first().map_or(0, |r| r.len());
        table.write_record([
            (l + 1).to_string(),
            cols.to_string(),
            layer.b.len().to_string(),
            layer.activation.name().into(),
        ])?;
    }
    let mut scaling = ::csv::Writer::from_writer(Vec::new());
    scaling.write_record(["name", "value"])?;
    scaling.write_record(["inputs".to_string(), n.inputs.name().to_string()])?;
    for (i, v) in n.obs_scale.iter().enumerate() {
        scaling.write_record([format!("obs_scale_{i}"), format!("{v:?}")])?;
    }
    for (k, v) in [("mean_scale", n.head.mean_scale), ("std_scale", n.head.std_scale), ("std_floor", n.head.std_floor)]
    {
        scaling.write_record([k.to_string(), format!("{v:?}")])?;
    }
    let done = |w: ::csv::Writer<Vec<u8>>| w.into_inner().map_err(|e| Error::Csv(e.into_error().into()));
    out.push(ExportFile { name: "layers.csv", bytes: done(table)? });
    out.push(ExportFile { name: "scaling.csv", bytes: done(scaling)? });
    Ok(out)
}
