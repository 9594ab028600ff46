//! Flat tables of named, typed, nullable columns, written as Parquet (zstd)
//! in row groups: the sweep manifests and `export --parquet`. Column names
//! carry their units (`time_s`, `planet_1.sun.drive_force_n`), as every
//! other output of the program.

use parquet::basic::{Compression, IntType, LogicalType, Repetition, Type as PhysicalType, ZstdLevel};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use thiserror::Error;

/// Errors of writing tables.
#[derive(Debug, Error)]
pub enum TableError {
    #[error("cannot create {path}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}")]
    Parquet {
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: cannot rename into place")]
    Rename { path: PathBuf, source: std::io::Error },
    #[error("{path}: column {column} has {rows} rows, the table {expected}")]
    Ragged {
        path: PathBuf,
        column: String,
        rows: usize,
        expected: usize,
    },
}

/// The value type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    F64,
    I64,
    /// Stored as INT64 annotated unsigned (seeds use all 64 bits).
    U64,
    Bool,
    Str,
}

/// A value of one cell (`None`: null).
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    F64(f64),
    I64(i64),
    U64(u64),
    Bool(bool),
    Str(String),
}

/// The buffered values of one column; nulls are kept out of `values` and
/// marked in `valid` (Parquet's definition levels).
#[derive(Debug, Clone)]
enum Values {
    F64(Vec<f64>),
    I64(Vec<i64>),
    Bool(Vec<bool>),
    Str(Vec<ByteArray>),
}

/// One column: name, type and the rows buffered for the next row group.
#[derive(Debug, Clone)]
pub struct Column {
    pub name: String,
    pub kind: Kind,
    values: Values,
    valid: Vec<bool>,
}

impl Column {
    pub fn new(name: impl Into<String>, kind: Kind) -> Self {
        let values = match kind {
            Kind::F64 => Values::F64(vec![]),
            Kind::I64 | Kind::U64 => Values::I64(vec![]),
            Kind::Bool => Values::Bool(vec![]),
            Kind::Str => Values::Str(vec![]),
        };
        Column {
            name: name.into(),
            kind,
            values,
            valid: vec![],
        }
    }

    /// Rows buffered.
    pub fn len(&self) -> usize {
        self.valid.len()
    }

    pub fn is_empty(&self) -> bool {
        self.valid.is_empty()
    }

    /// Appends a cell; a cell of another type than the column's is stored
    /// converted (numbers to strings in a string column), else as null.
    pub fn push(&mut self, cell: Option<Cell>) {
        let ok = match (&mut self.values, cell) {
            (Values::F64(v), Some(Cell::F64(x))) => {
                v.push(x);
                true
            }
            (Values::F64(v), Some(Cell::I64(x))) => {
                v.push(x as f64);
                true
            }
            (Values::I64(v), Some(Cell::I64(x))) if self.kind == Kind::I64 => {
                v.push(x);
                true
            }
            // Two's complement: readers see the u64 through the UINT_64 annotation.
            (Values::I64(v), Some(Cell::U64(x))) if self.kind == Kind::U64 => {
                v.push(x as i64);
                true
            }
            (Values::Bool(v), Some(Cell::Bool(x))) => {
                v.push(x);
                true
            }
            (Values::Str(v), Some(c)) => {
                v.push(ByteArray::from(c.to_string().as_str()));
                true
            }
            _ => false,
        };
        self.valid.push(ok);
    }

    fn clear(&mut self) {
        self.valid.clear();
        match &mut self.values {
            Values::F64(v) => v.clear(),
            Values::I64(v) => v.clear(),
            Values::Bool(v) => v.clear(),
            Values::Str(v) => v.clear(),
        }
    }

    fn parquet_type(&self) -> parquet::errors::Result<Type> {
        let (physical, logical) = match self.kind {
            Kind::F64 => (PhysicalType::DOUBLE, None),
            Kind::I64 => (PhysicalType::INT64, None),
            Kind::U64 => (
                PhysicalType::INT64,
                Some(LogicalType::Integer(IntType {
                    bit_width: 64,
                    is_signed: false,
                })),
            ),
            Kind::Bool => (PhysicalType::BOOLEAN, None),
            Kind::Str => (PhysicalType::BYTE_ARRAY, Some(LogicalType::String)),
        };
        Type::primitive_type_builder(&self.name, physical)
            .with_repetition(Repetition::OPTIONAL)
            .with_logical_type(logical)
            .build()
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            // `{:?}` is the shortest text that reads back as the same f64.
            Cell::F64(x) => write!(f, "{x:?}"),
            Cell::I64(x) => write!(f, "{x}"),
            Cell::U64(x) => write!(f, "{x}"),
            Cell::Bool(x) => write!(f, "{x}"),
            Cell::Str(s) => f.write_str(s),
        }
    }
}

/// Rows per row group: bounds the memory of a long export.
pub const ROW_GROUP_ROWS: usize = 64 * 1024;

/// A Parquet file being written into `<path>.partial`, renamed to `path`
/// by [`TableWriter::finish`], so a reader never sees half a file.
pub struct TableWriter {
    path: PathBuf,
    partial: PathBuf,
    writer: SerializedFileWriter<std::fs::File>,
    pub columns: Vec<Column>,
}

impl TableWriter {
    /// `metadata`: key-value pairs of the file footer (what produced it).
    pub fn create(path: &Path, columns: Vec<Column>, metadata: Vec<(String, String)>) -> Result<Self, TableError> {
        let partial = PathBuf::from(format!("{}.partial", path.display()));
        let pq = |source| TableError::Parquet {
            path: path.into(),
            source,
        };
        let fields = columns
            .iter()
            .map(|c| c.parquet_type().map(Arc::new))
            .collect::<Result<Vec<_>, _>>()
            .map_err(pq)?;
        let schema = Type::group_type_builder("schema")
            .with_fields(fields)
            .build()
            .map_err(pq)?;
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::default()))
            .set_created_by(format!("gearbox-sim {}", env!("CARGO_PKG_VERSION")))
            .set_key_value_metadata(Some(metadata.into_iter().map(|(k, v)| KeyValue::new(k, v)).collect()))
            .build();
        let file = std::fs::File::create(&partial).map_err(|source| TableError::Create {
            path: partial.clone(),
            source,
        })?;
        let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props)).map_err(pq)?;
        Ok(TableWriter {
            path: path.into(),
            partial,
            writer,
            columns,
        })
    }

    /// Rows buffered in the columns.
    pub fn buffered_rows(&self) -> usize {
        self.columns.first().map_or(0, Column::len)
    }

    /// Writes a row group once enough rows are buffered.
    pub fn maybe_flush(&mut self) -> Result<(), TableError> {
        if self.buffered_rows() >= ROW_GROUP_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the buffered rows as one row group.
    pub fn flush(&mut self) -> Result<(), TableError> {
        let rows = self.buffered_rows();
        if rows == 0 {
            return Ok(());
        }
        if let Some(c) = self.columns.iter().find(|c| c.len() != rows) {
            return Err(TableError::Ragged {
                path: self.path.clone(),
                column: c.name.clone(),
                rows: c.len(),
                expected: rows,
            });
        }
        let path = self.path.clone();
        let pq = |source| TableError::Parquet {
            path: path.clone(),
            source,
        };
        let mut group = self.writer.next_row_group().map_err(pq)?;
        for c in &mut self.columns {
            let mut w = group.next_column().map_err(pq)?.expect("one writer per schema column");
            let def: Vec<i16> = c.valid.iter().map(|&v| v as i16).collect();
            match &c.values {
                Values::F64(v) => w.typed::<DoubleType>().write_batch(v, Some(&def), None),
                Values::I64(v) => w.typed::<Int64Type>().write_batch(v, Some(&def), None),
                Values::Bool(v) => w.typed::<BoolType>().write_batch(v, Some(&def), None),
                Values::Str(v) => w.typed::<ByteArrayType>().write_batch(v, Some(&def), None),
            }
            .map_err(pq)?;
            w.close().map_err(pq)?;
            c.clear();
        }
        group.close().map_err(pq)?;
        Ok(())
    }

    /// Writes the rest, the footer, and moves the file into place.
    pub fn finish(mut self) -> Result<PathBuf, TableError> {
        self.flush()?;
        let path = self.path.clone();
        self.writer.finish().map_err(|source| TableError::Parquet {
            path: path.clone(),
            source,
        })?;
        self.writer.inner().sync_all().map_err(|source| TableError::Create {
            path: self.partial.clone(),
            source,
        })?;
        std::fs::rename(&self.partial, &path).map_err(|source| TableError::Rename {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }
}

/// Writes `columns` (all of the same length) as one Parquet file.
pub fn write_table(path: &Path, columns: Vec<Column>, metadata: Vec<(String, String)>) -> Result<PathBuf, TableError> {
    TableWriter::create(path, columns, metadata)?.finish()
}
