//! A unique temporary directory per test.

/// A directory unique to one test, removed on drop; kept (and named on stderr) when
/// `PTSWARM_REPORT_KEEP_TEST_DIRS` is set, to look at the files a test wrote.
pub(crate) fn temp_dir(name: &str) -> tempfile::TempDir {
    let mut dir = tempfile::Builder::new()
        .prefix(&format!("ptswarm-report-test-{name}-"))
        .tempdir()
        .expect("temporary directory");
    if std::env::var_os("PTSWARM_REPORT_KEEP_TEST_DIRS").is_some() {
        dir.disable_cleanup(true);
        eprintln!("kept {}", dir.path().display());
    }
    dir
}
