//! CSV files whose rows are made of several serde structs side by side, each a flat struct of
//! a learner's or the study's own logged values (`(key, &eval, &stats, episodes)`), so that the
//! columns are the logged structs' fields and nothing copies them one by one.
//!
//! The `csv` crate flattens nested structs in a row but cannot name their fields in a header
//! (rust-csv issues 98 and 155), so the header is each part's own header, joined, and the rows
//! are written without one.

use anyhow::Result;
use serde::Serialize;

/// A row of flat serde structs (a tuple of 1 to 4 of them).
pub trait Row: Serialize {
    /// The columns: every part's field names, in order.
    fn header(&self) -> Result<Vec<String>>;
}

/// The field names of a flat struct, as `csv` writes its header.
fn names<T: Serialize>(part: &T) -> Result<Vec<String>> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    w.serialize(part)?;
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    let mut r = ::csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(bytes.as_slice());
    let header = r
        .records()
        .next()
        .transpose()?
        .ok_or_else(|| anyhow::anyhow!("a CSV part serialised no header"))?;
    Ok(header.iter().map(str::to_string).collect())
}

macro_rules! row {
    ($($part:ident $i:tt),+) => {
        impl<$($part: Serialize),+> Row for ($($part,)+) {
            fn header(&self) -> Result<Vec<String>> {
                let mut h = Vec::new();
                $(h.extend(names(&self.$i)?);)+
                Ok(h)
            }
        }
    };
}

row!(A 0);
row!(A 0, B 1);
row!(A 0, B 1, C 2);
row!(A 0, B 1, C 2, D 3);

/// The CSV of `rows`: a header (the first row's parts' field names), then one line per row;
/// nothing at all for no rows.
pub fn table<R: Row>(rows: impl IntoIterator<Item = R>) -> Result<Vec<u8>> {
    let mut w = ::csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    for (i, row) in rows.into_iter().enumerate() {
        if i == 0 {
            w.write_record(row.header()?)?;
        }
        w.serialize(row)?;
    }
    Ok(w.into_inner().map_err(|e| e.into_error())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Key {
        agent: &'static str,
        step: usize,
    }

    #[derive(Serialize)]
    struct Stats {
        loss: f64,
        #[serde(skip)]
        _secs: f64,
        kl: f64,
    }

    #[derive(Serialize, serde::Deserialize, PartialEq, Debug)]
    struct Flat {
        agent: String,
        step: usize,
        loss: f64,
        kl: f64,
    }

    #[test]
    fn parts_side_by_side_equal_one_flat_struct() {
        let rows = [(1, 0.5, f64::NAN), (2, -1.25, 3.0)];
        let parts = table(rows.iter().map(|&(step, loss, kl)| {
            (
                Key {
                    agent: "pbrl",
                    step,
                },
                Stats {
                    loss,
                    _secs: 9.0,
                    kl,
                },
            )
        }))
        .unwrap();
        let mut w = ::csv::Writer::from_writer(Vec::new());
        for &(step, loss, kl) in &rows {
            w.serialize(Flat {
                agent: "pbrl".into(),
                step,
                loss,
                kl,
            })
            .unwrap();
        }
        let flat = w.into_inner().unwrap();
        assert_eq!(
            String::from_utf8(parts).unwrap(),
            String::from_utf8(flat).unwrap()
        );
        assert!(table(std::iter::empty::<(Key,)>()).unwrap().is_empty());
    }
}
