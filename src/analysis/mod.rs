//! Pure numerics of the report, no I/O: summary statistics, Spearman rank correlation and PCA.
//! Each matches a reference implementation (`scipy.stats`, `sklearn.decomposition.PCA`);
//! the tests in `tests/python/test_report.py` hold them to it.

pub mod clusters;
pub mod pca;
pub mod spearman;
pub mod summary;
