//! The writer properties of every Parquet table momo-data writes (the dataset's, a run's and the
//! rollouts'): one place, so every table has the same compression and `created_by`.

use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

/// Properties of every Parquet file momo-data writes: snappy (as LeRobot writes), our
/// `created_by`, and dictionary encoding on `dictionary` columns only, or on all with `None`
/// (LeRobot's choice). On float columns a dictionary costs time and falls back to plain anyway.
pub fn parquet_properties(dictionary: Option<&[&str]>) -> WriterProperties {
    parquet_properties_with(dictionary, &[])
}

/// [`parquet_properties`], with the `uncompressed` leaf columns (dotted paths) left plain:
/// snappy gains nothing on dense floats such as DCT coefficients.
pub fn parquet_properties_with(
    dictionary: Option<&[&str]>,
    uncompressed: &[&str],
) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("momo-data {}", env!("CARGO_PKG_VERSION")))
        .set_dictionary_enabled(dictionary.is_none());
    for c in dictionary.unwrap_or_default() {
        b = b.set_column_dictionary_enabled((*c).into(), true);
    }
    for c in uncompressed {
        let parts: Vec<String> = c.split('.').map(str::to_string).collect();
        b = b.set_column_compression(
            parquet::schema::types::ColumnPath::new(parts),
            Compression::UNCOMPRESSED,
        );
    }
    b.build()
}
