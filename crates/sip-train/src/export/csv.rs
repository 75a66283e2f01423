//! CSV: `W1.csv` (H x 4), `b1.csv` (H x 1), `W2.csv` (2 x H), `b2.csv` (2 x 1) without headers,
//! and `scaling.csv` (`name,value`), every number in shortest round-trip form.

use super::ExportFile;
use crate::Error;
use sip_policy::file::Weights;

pub(super) fn csv_matrix(rows: impl IntoIterator<Item = Vec<f64>>) -> Result<Vec<u8>, Error> {
    let mut wr = ::csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
    for r in rows {
        wr.write_record(r.iter().map(|v| format!("{v:?}")))?;
    }
    wr.into_inner().map_err(|e| Error::Csv(e.into_error().into()))
}

pub(super) fn files(w: &Weights) -> Result<Vec<ExportFile>, Error> {
    let s = w.scaling;
    let mut scaling = ::csv::Writer::from_writer(Vec::new());
    scaling.write_record(["name", "value"])?;
    for (i, v) in s.obs_scale.iter().enumerate() {
        scaling.write_record([format!("obs_scale_{i}"), format!("{v:?}")])?;
    }
    for (k, v) in [("mean_scale", s.mean_scale), ("std_scale", s.std_scale), ("std_floor", s.std_floor)] {
        scaling.write_record([k.to_string(), format!("{v:?}")])?;
    }
    Ok(vec![
        ExportFile { name: "W1.csv", bytes: csv_matrix(w.w1.iter().map(|r| r.to_vec()))? },
        ExportFile { name: "b1.csv", bytes: csv_matrix(w.b1.iter().map(|v| vec![*v]))? },
        ExportFile { name: "W2.csv", bytes: csv_matrix(w.w2.iter().cloned())? },
        ExportFile { name: "b2.csv", bytes: csv_matrix(w.b2.iter().map(|v| vec![*v]))? },
        ExportFile { name: "scaling.csv", bytes: scaling.into_inner().map_err(|e| Error::Csv(e.into_error().into()))? },
    ])
}
