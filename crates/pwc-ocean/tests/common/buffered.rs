//! A NetCDF-3 writer through a buffer, for the test files' writers (cf3.rs, nc3.rs: each
//! includes this file, since other test crates include them alone by path).

/// A NetCDF-3 writer to `path` through a buffer (netcdf3's `create_new` writes each value with
/// its own system call: seconds per test file). Flushed when the writer is dropped.
pub fn buffered_nc_writer(path: &std::path::Path) -> netcdf3::FileWriter<'static> {
    let file = std::fs::File::create(path).unwrap();
    netcdf3::FileWriter::open_seek_write(
        &path.to_string_lossy(),
        Box::new(std::io::BufWriter::new(file)),
    )
    .unwrap()
}
