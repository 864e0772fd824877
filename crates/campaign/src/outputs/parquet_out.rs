//! `runs.parquet` (`tcs campaign export --format parquet`): the table of
//! [`crate::outputs::table`] as typed Parquet columns (DOUBLE, INT64, UTF-8 strings;
//! OPTIONAL where a value may be missing, REQUIRED otherwise), Snappy
//! compressed, written as a stream: the journal is read line by line and
//! every [`ROWS_PER_GROUP`] rows become one row group, so memory does not
//! grow with the journal.

use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, LogicalType, Repetition, Type as Physical};
use parquet::column::writer::ColumnWriter;
use parquet::data_type::ByteArray;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use crate::design::spec::Campaign;
use crate::outputs::table::{columns, for_each_row, Cell, Column, Kind, TableError};

/// The default file name.
pub const RUNS_PARQUET: &str = "runs.parquet";
/// Rows per row group (the rows buffered at a time).
pub const ROWS_PER_GROUP: usize = 32_768;

fn schema(cols: &[Column]) -> parquet::errors::Result<Type> {
    let mut fields = Vec::new();
    for c in cols {
        let (physical, logical) = match c.kind {
            Kind::U64 => (Physical::INT64, None),
            Kind::F64 => (Physical::DOUBLE, None),
            Kind::Text => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
        };
        let rep = if c.nullable { Repetition::OPTIONAL } else { Repetition::REQUIRED };
        fields.push(Arc::new(
            Type::primitive_type_builder(&c.name, physical).with_repetition(rep).with_logical_type(logical).build()?,
        ));
    }
    Type::group_type_builder("runs").with_fields(fields).build()
}

/// One column's buffered values of the current row group.
enum Buffer {
    I64(Vec<i64>),
    F64(Vec<f64>),
    Text(Vec<ByteArray>),
}

struct Group {
    cols: Vec<Column>,
    values: Vec<Buffer>,
    defs: Vec<Vec<i16>>,
    rows: usize,
}

fn perr(e: parquet::errors::ParquetError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

impl Group {
    fn new(cols: Vec<Column>) -> Self {
        let values = cols
            .iter()
            .map(|c| match c.kind {
                Kind::U64 => Buffer::I64(Vec::new()),
                Kind::F64 => Buffer::F64(Vec::new()),
                Kind::Text => Buffer::Text(Vec::new()),
            })
            .collect();
        let defs = cols.iter().map(|_| Vec::new()).collect();
        Self { cols, values, defs, rows: 0 }
    }

    fn push(&mut self, cells: &[Cell]) -> std::io::Result<()> {
        if cells.len() != self.cols.len() {
            return Err(std::io::Error::other("row of the wrong width"));
        }
        for (k, cell) in cells.iter().enumerate() {
            let present = match (&mut self.values[k], cell) {
                (Buffer::I64(v), Cell::U64(x)) => {
                    v.push(i64::try_from(*x).map_err(|_| std::io::Error::other("integer beyond i64"))?);
                    true
                }
                (Buffer::F64(v), Cell::F64(x)) => {
                    v.push(*x);
                    true
                }
                (Buffer::Text(v), Cell::Text(s)) => {
                    v.push(ByteArray::from(s.as_str()));
                    true
                }
                (_, Cell::Null) if self.cols[k].nullable => false,
                _ => {
                    return Err(std::io::Error::other(format!("column {}: cell of the wrong type", self.cols[k].name)))
                }
            };
            self.defs[k].push(i16::from(present));
        }
        self.rows += 1;
        Ok(())
    }

    fn flush<W: std::io::Write + Send>(&mut self, w: &mut SerializedFileWriter<W>) -> std::io::Result<()> {
        if self.rows == 0 {
            return Ok(());
        }
        let mut rg = w.next_row_group().map_err(perr)?;
        let mut k = 0;
        while let Some(mut col) = rg.next_column().map_err(perr)? {
            let defs = self.cols[k].nullable.then_some(self.defs[k].as_slice());
            match (col.untyped(), &self.values[k]) {
                (ColumnWriter::Int64ColumnWriter(cw), Buffer::I64(v)) => cw.write_batch(v, defs, None),
                (ColumnWriter::DoubleColumnWriter(cw), Buffer::F64(v)) => cw.write_batch(v, defs, None),
                (ColumnWriter::ByteArrayColumnWriter(cw), Buffer::Text(v)) => cw.write_batch(v, defs, None),
                _ => return Err(std::io::Error::other("column type mismatch")),
            }
            .map_err(perr)?;
            col.close().map_err(perr)?;
            k += 1;
        }
        rg.close().map_err(perr)?;
        for b in &mut self.values {
            match b {
                Buffer::I64(v) => v.clear(),
                Buffer::F64(v) => v.clear(),
                Buffer::Text(v) => v.clear(),
            }
        }
        self.defs.iter_mut().for_each(Vec::clear);
        self.rows = 0;
        Ok(())
    }
}

/// Writes the journal as Parquet to `out` (a unique temporary renamed into
/// place, never through a link). Returns the rows written.
pub fn write_parquet(c: &Campaign, journal: &Path, out: &Path) -> Result<u64, TableError> {
    let cols = columns(c);
    let schema = Arc::new(schema(&cols).map_err(|e| TableError::Bad(format!("parquet schema: {e}")))?);
    let props = Arc::new(WriterProperties::builder().set_compression(Compression::SNAPPY).build());
    let mut result = Ok(0);
    let written = tcs_io::fsio::write_with(out, |w| {
        let mut fw = SerializedFileWriter::new(w, schema, props).map_err(perr)?;
        let mut group = Group::new(cols);
        result = for_each_row(c, journal, |cells| {
            group.push(cells)?;
            if group.rows >= ROWS_PER_GROUP {
                group.flush(&mut fw)?;
            }
            Ok(())
        });
        if result.is_err() {
            return Err(std::io::Error::other("journal error"));
        }
        group.flush(&mut fw)?;
        fw.close().map_err(perr)?;
        Ok(())
    });
    let rows = result.map_err(|e| e.on(out))?;
    written?;
    Ok(rows)
}
