//! `features/swap_pairs.parquet` and `features/swap_pairs.hdf5`, the two files `pair-swaps`
//! owns: the pair table's schema, its batch builder, and the writer of both (the table task by
//! task, the same pairs as arrays `swap_pairs/{base_chunk,donor_chunk,cost}` at the end).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use serde::Serialize;

use super::Dataset;
use crate::episode::Mode;
use crate::error::{Error, IoContext, Result};

/// How donors are matched in task progress (the table's `strategy` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// Nearest phase = start / (episode length − 1).
    Phase,
    /// The base chunk's centre mapped through the DTW warping path of the two episodes.
    Dtw,
}

impl Strategy {
    pub fn as_str(self) -> &'static str {
        match self {
            Strategy::Phase => "phase",
            Strategy::Dtw => "dtw",
        }
    }
}

/// One pair (a row of the table): a base chunk and one of its donors, as `pairing` matches them.
#[derive(Debug, Clone)]
pub struct Pair {
    pub base: i64,
    pub donor: i64,
    pub base_episode: usize,
    pub donor_episode: usize,
    pub base_phase: f64,
    pub donor_phase: f64,
    pub cost: f64,
    pub rank: usize,
}

/// Arrow schema of `features/swap_pairs.parquet`.
pub fn schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("base_chunk", DataType::Int64, false),
        Field::new("donor_chunk", DataType::Int64, false),
        Field::new("task", DataType::Utf8, false),
        Field::new("base_mode", DataType::Utf8, false),
        Field::new("donor_mode", DataType::Utf8, false),
        Field::new("base_episode", DataType::Int64, false),
        Field::new("donor_episode", DataType::Int64, false),
        Field::new("base_phase", DataType::Float64, false),
        Field::new("donor_phase", DataType::Float64, false),
        Field::new("cost", DataType::Float64, false),
        Field::new("rank", DataType::Int64, false),
        Field::new("strategy", DataType::Utf8, false),
    ]))
}

/// Writer properties of `swap_pairs.parquet` (dictionary-encoded string columns).
pub fn props() -> parquet::file::properties::WriterProperties {
    super::parquet::parquet_properties(Some(&["task", "base_mode", "donor_mode", "strategy"]))
}

/// One task's pairs as rows of `swap_pairs.parquet` (`None` when it has none); `mode_of` gives
/// each episode's mode, `path` names the file in errors.
pub fn batch(
    task: &str,
    strategy: Strategy,
    pairs: &[Pair],
    mode_of: &BTreeMap<usize, Mode>,
    path: &Path,
) -> Result<Option<RecordBatch>> {
    if pairs.is_empty() {
        return Ok(None);
    }
    let n = pairs.len();
    let modes = |ep: &dyn Fn(&Pair) -> usize| -> ArrayRef {
        Arc::new(StringArray::from_iter_values(
            pairs.iter().map(|x| mode_of[&ep(x)].as_str()),
        ))
    };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(pairs.iter().map(|x| x.base))),
        Arc::new(Int64Array::from_iter_values(pairs.iter().map(|x| x.donor))),
        Arc::new(StringArray::from(vec![task; n])),
        modes(&|x| x.base_episode),
        modes(&|x| x.donor_episode),
        Arc::new(Int64Array::from_iter_values(
            pairs.iter().map(|x| x.base_episode as i64),
        )),
        Arc::new(Int64Array::from_iter_values(
            pairs.iter().map(|x| x.donor_episode as i64),
        )),
        Arc::new(Float64Array::from_iter_values(
            pairs.iter().map(|x| x.base_phase),
        )),
        Arc::new(Float64Array::from_iter_values(
            pairs.iter().map(|x| x.donor_phase),
        )),
        Arc::new(Float64Array::from_iter_values(pairs.iter().map(|x| x.cost))),
        Arc::new(Int64Array::from_iter_values(
            pairs.iter().map(|x| x.rank as i64),
        )),
        Arc::new(StringArray::from(vec![strategy.as_str(); n])),
    ];
    RecordBatch::try_new(schema(), cols)
        .map(Some)
        .map_err(|e| Error::input(path, "arrow", crate::error::Invalid::from_error(e)))
}

/// Pairs of one task.
#[derive(Debug, Clone, Serialize)]
pub struct TaskPairs {
    pub pairs: usize,
    pub mean_cost: f64,
}

/// Both files, written task by task into temporary siblings and committed together.
pub struct SwapPairsWriter {
    out_path: PathBuf,
    arrays_path: PathBuf,
    tmp: crate::fsutil::TempPath,
    w: ArrowWriter<File>,
    per_task: BTreeMap<String, TaskPairs>,
    costs: Vec<f64>,
    h_base: Vec<i64>,
    h_donor: Vec<i64>,
}

/// What the writer wrote: each task's pairs and every pair's cost, in file order.
pub struct Written {
    pub per_task: BTreeMap<String, TaskPairs>,
    pub costs: Vec<f64>,
}

impl SwapPairsWriter {
    /// Start both files of `ds` (an existing table is an error without `force`).
    pub fn create(ds: &Dataset, force: bool) -> Result<SwapPairsWriter> {
        let out_path = ds.swap_pairs();
        if out_path.exists() && !force {
            return Err(Error::Exists { path: out_path });
        }
        let tmp = crate::fsutil::TempPath::for_dest(&out_path)?;
        let file = File::create(tmp.path()).at(tmp.path())?;
        let w = ArrowWriter::try_new(file, schema(), Some(props())).map_err(|e| {
            Error::input(&out_path, "parquet", crate::error::Invalid::from_error(e))
        })?;
        Ok(SwapPairsWriter {
            out_path,
            arrays_path: ds.swap_pair_arrays(),
            tmp,
            w,
            per_task: BTreeMap::new(),
            costs: Vec::new(),
            h_base: Vec::new(),
            h_donor: Vec::new(),
        })
    }

    /// Write one task's rows (computed now or read back from a part).
    pub fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        let path = self.out_path.clone();
        let col = |name: &str| {
            batch
                .column_by_name(name)
                .ok_or_else(|| Error::input(&path, name, "missing column"))
        };
        let int = |name: &str| -> Result<Int64Array> {
            col(name)?
                .as_any()
                .downcast_ref::<Int64Array>()
                .cloned()
                .ok_or_else(|| Error::input(&path, name, "not int64"))
        };
        let cost = col("cost")?
            .as_any()
            .downcast_ref::<Float64Array>()
            .cloned()
            .ok_or_else(|| Error::input(&path, "cost", "not float64"))?;
        let task = col("task")?
            .as_any()
            .downcast_ref::<StringArray>()
            .map(|t| t.value(0).to_string())
            .ok_or_else(|| Error::input(&path, "task", "not a string"))?;
        self.w
            .write(batch)
            .map_err(|e| Error::input(&path, "parquet", crate::error::Invalid::from_error(e)))?;
        let tc: Vec<f64> = cost.values().to_vec();
        let n = tc.len();
        self.per_task.insert(
            task,
            TaskPairs {
                pairs: n,
                mean_cost: tc.iter().sum::<f64>() / n as f64,
            },
        );
        self.costs.extend(tc);
        self.h_base.extend(int("base_chunk")?.values().iter());
        self.h_donor.extend(int("donor_chunk")?.values().iter());
        Ok(())
    }

    /// Close both files and commit them (the table last); a signal before the commit leaves
    /// neither.
    pub fn finish(self) -> Result<Written> {
        let out_path = self.out_path.clone();
        self.w.close().map_err(|e| {
            Error::input(&out_path, "parquet", crate::error::Invalid::from_error(e))
        })?;
        // The arrays go to a file of their own: features.hdf5 belongs to `features`.
        let h5_tmp = crate::fsutil::TempPath::for_dest(&self.arrays_path)?;
        write_arrays(
            h5_tmp.path(),
            &self.arrays_path,
            &self.h_base,
            &self.h_donor,
            &self.costs,
        )?;
        crate::interrupt::check()?;
        h5_tmp.persist(&self.arrays_path)?;
        self.tmp.persist(&out_path)?;
        Ok(Written {
            per_task: self.per_task,
            costs: self.costs,
        })
    }
}

/// Write `swap_pairs/{base_chunk,donor_chunk,cost}` to a new HDF5 file at `path` (errors name
/// `shown`, its final place).
fn write_arrays(
    path: &Path,
    shown: &Path,
    base: &[i64],
    donor: &[i64],
    cost: &[f64],
) -> Result<()> {
    let err = |field: &str, e: hdf5_pure::Error| {
        Error::input(shown, field, format!("writing failed: {e}"))
    };
    let f = hdf5_pure::File::create(path).map_err(|e| err("file", e))?;
    f.root()
        .create_group_with("swap_pairs", |g| {
            g.create_dataset("base_chunk", |b| {
                b.with_i64_data(base);
            });
            g.create_dataset("donor_chunk", |b| {
                b.with_i64_data(donor);
            });
            g.create_dataset("cost", |b| {
                b.with_f64_data(cost);
            });
        })
        .map_err(|e| err("/swap_pairs", e))?;
    f.commit().map_err(|e| err("/swap_pairs", e))?;
    f.close().map_err(|e| err("file", e))?;
    Ok(())
}
