//! One home for file output: every file the workspace writes goes through here.
//!
//! Libraries produce bytes (policies, exports, reports); this module decides how they reach a
//! path, by what the path is:
//!
//! | the path | how it is written |
//! |---|---|
//! | `-` | standard output, directly |
//! | an existing character device or FIFO (`/dev/null`, a pipe, a tty) | written in place, never replaced |
//! | a symbolic link (dangling or not, up to 40 deep) | its final target is written as below; the link stays |
//! | a regular file, or a name that does not exist yet | atomically: a temporary file beside it, then a rename |
//! | a directory, block device or socket | refused with an error naming the path |
//!
//! An atomically replaced file keeps its permissions; a new one gets `0644` less the umask.
//!
//! A reader of a regular file therefore sees the whole old file or the whole new one. Streams
//! cannot be atomic; they are written in one go at the end.
//!
//! [`PendingFile`] and [`CsvLog`] are created *before* the work starts (they resolve the path
//! and, for regular files, create the temporary file at once), so a bad destination is found
//! before a long run rather than after it.
//!
//! [`RunDir`] makes a whole directory atomic: files are written into a hidden staging directory
//! beside the target (`.NAME.sip-stage-PID-XXXXXX`), which replaces the target in one step at
//! [`RunDir::commit`] (on Linux `renameat2(RENAME_EXCHANGE)`, elsewhere two renames with a moment
//! in which no directory is there). Readers see one whole run or none, two runs into the same
//! directory never mix, and a run that is stopped before it commits leaves the old directory as
//! it was. An existing directory is only replaced when it is empty or holds the run's marker file
//! (`summary.json` for a training run, `sweep.csv` for a sweep), so that `--out .` can never
//! delete a user's files.

use crate::Error;
use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Where a path's bytes go (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// `-`: standard output.
    Stdout,
    /// An existing character device or FIFO, written in place.
    Stream(PathBuf),
    /// A regular file (existing or not) at this final path (symbolic links followed); written
    /// atomically.
    File(PathBuf),
}

fn out_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::Output { path: path.to_path_buf(), problem: problem.into() }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_path_buf(), source }
}

/// Follow symbolic links from `path` to the final name (which need not exist).
fn follow_links(path: &Path) -> Result<PathBuf, Error> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let t = fs::read_link(&p).map_err(io_err(&p))?;
                p = if t.is_absolute() { t } else { p.parent().unwrap_or(Path::new("")).join(t) };
            }
            _ => return Ok(p),
        }
    }
    Err(out_err(path, "too many levels of symbolic links"))
}

/// What `path` is and how it will be written (see the [module docs](self)).
pub fn resolve(path: &Path) -> Result<Target, Error> {
    if path.as_os_str() == "-" {
        return Ok(Target::Stdout);
    }
    if path.as_os_str().is_empty() {
        return Err(out_err(path, "empty path"));
    }
    let p = follow_links(path)?;
    match fs::metadata(&p) {
        Ok(m) => {
            let ft = m.file_type();
            if ft.is_file() {
                return Ok(Target::File(p));
            }
            if ft.is_dir() {
                return Err(out_err(path, "is a directory (give a file name)"));
            }
            #[cfg(unix)]
            {
                use std::os::unix::fs::FileTypeExt;
                if ft.is_char_device() || ft.is_fifo() {
                    return Ok(Target::Stream(p));
                }
            }
            Err(out_err(path, "is not a regular file, character device or FIFO"))
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            if p.file_name().is_none() || path.to_string_lossy().ends_with('/') {
                return Err(out_err(path, "names a directory, not a file"));
            }
            let dir = parent_dir(&p);
            match fs::metadata(&dir) {
                Ok(m) if m.is_dir() => Ok(Target::File(p)),
                Ok(_) => Err(out_err(path, format!("{} is not a directory", dir.display()))),
                Err(e) => Err(out_err(path, format!("directory {}: {e}", dir.display()))),
            }
        }
        Err(e) => Err(io_err(path)(e)),
    }
}

fn parent_dir(p: &Path) -> PathBuf {
    match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A temporary file in the directory of `path` (so that persisting it onto `path` is a rename),
/// with `path`'s permissions when it exists, else `0644` less the umask.
fn temp_beside(path: &Path) -> io::Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    builder.prefix(".sip-tmp-");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = fs::metadata(path).map(|m| m.permissions().mode() & 0o7777).unwrap_or(0o644);
        builder.permissions(fs::Permissions::from_mode(mode));
    }
    builder.tempfile_in(parent_dir(path))
}

fn open_stream(p: &Path) -> io::Result<fs::File> {
    // Never create or truncate: the device or FIFO exists and stays what it is.
    fs::OpenOptions::new().write(true).open(p)
}

/// A file to be written once the work is done, resolved (and for regular files its temporary
/// file created) when the work starts.
#[derive(Debug)]
pub struct PendingFile {
    path: PathBuf,
    target: Target,
    tmp: Option<tempfile::NamedTempFile>,
}

impl PendingFile {
    /// Resolve `path` and, for a regular file, create its temporary file now: an unwritable or
    /// wrong destination is an error before any work is done.
    pub fn new(path: impl AsRef<Path>) -> Result<Self, Error> {
        let path = path.as_ref();
        let target = resolve(path)?;
        let tmp = match &target {
            Target::File(p) => Some(temp_beside(p).map_err(io_err(path))?),
            _ => None,
        };
        Ok(Self { path: path.to_path_buf(), target, tmp })
    }

    /// The target.
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// Write `bytes` (atomically for a regular file) and finish.
    pub fn write(self, bytes: &[u8]) -> Result<(), Error> {
        let Self { path, target, tmp } = self;
        let io = io_err(&path);
        match (target, tmp) {
            (Target::Stdout, _) => {
                let mut o = io::stdout().lock();
                o.write_all(bytes).and_then(|_| o.flush()).map_err(io)
            }
            (Target::Stream(p), _) => open_stream(&p).and_then(|mut f| f.write_all(bytes)).map_err(io),
            (Target::File(p), Some(mut t)) => {
                t.write_all(bytes).and_then(|_| t.as_file().sync_all()).map_err(io_err(&path))?;
                t.persist(&p).map_err(|e| io_err(&path)(e.error))?;
                Ok(())
            }
            (Target::File(p), None) => Err(out_err(&p, "internal: no temporary file")),
        }
    }
}

/// Write `bytes` to `path` as the [module docs](self) describe.
pub fn write(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), Error> {
    PendingFile::new(path)?.write(bytes)
}

/// Read at most `max_bytes` of a text file (a configuration, a list of numbers): a larger file
/// or an endless stream is refused after reading that much.
pub fn read_text(path: impl AsRef<Path>, max_bytes: u64) -> Result<String, Error> {
    use std::io::Read;
    let path = path.as_ref();
    let mut bytes = Vec::new();
    fs::File::open(path).and_then(|f| f.take(max_bytes + 1).read_to_end(&mut bytes)).map_err(io_err(path))?;
    if bytes.len() as u64 > max_bytes {
        return Err(out_err(path, format!("larger than {max_bytes} bytes")));
    }
    String::from_utf8(bytes).map_err(|_| out_err(path, "not UTF-8 text"))
}

enum Sink {
    File(fs::File),
    Stdout(io::Stdout),
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Sink::File(f) => f.write(buf),
            Sink::Stdout(s) => s.write(buf),
        }
    }
    fn flush(&mut self) -> io::Result<()> {
        match self {
            Sink::File(f) => f.flush(),
            Sink::Stdout(s) => s.flush(),
        }
    }
}

/// A CSV log written row by row while a long command runs (the deploy and rig logs): to a
/// temporary file renamed into place by [`CsvLog::finish`] (a regular file), or straight to a
/// stream. A failed row write does not stop the caller (a real-time loop keeps running); the
/// first error is reported by `finish`. Dropped without `finish`, a regular file's temporary
/// file is removed and the destination is left as it was.
pub struct CsvLog {
    path: PathBuf,
    writer: csv::Writer<Sink>,
    tmp: Option<(tempfile::TempPath, PathBuf)>,
    error: Option<csv::Error>,
    rows: u64,
}

impl CsvLog {
    /// Resolve `path`, open it and write the header.
    pub fn create(path: impl AsRef<Path>, header: &[&str]) -> Result<Self, Error> {
        let path = path.as_ref();
        let (sink, tmp) = match resolve(path)? {
            Target::Stdout => (Sink::Stdout(io::stdout()), None),
            Target::Stream(p) => (Sink::File(open_stream(&p).map_err(io_err(path))?), None),
            Target::File(p) => {
                let (file, tmp_path) = temp_beside(&p).map_err(io_err(path))?.into_parts();
                (Sink::File(file), Some((tmp_path, p)))
            }
        };
        let mut writer = csv::Writer::from_writer(sink);
        writer.write_record(header)?;
        Ok(Self { path: path.to_path_buf(), writer, tmp, error: None, rows: 0 })
    }

    /// Append one row (errors are kept for [`CsvLog::finish`]).
    pub fn row<I, T>(&mut self, fields: I)
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        if self.error.is_none() {
            match self.writer.write_record(fields) {
                Ok(()) => self.rows += 1,
                Err(e) => self.error = Some(e),
            }
        }
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flush, sync and (for a regular file) rename into place; reports the first write error.
    pub fn finish(self) -> Result<(), Error> {
        let Self { path, writer, tmp, error, .. } = self;
        if let Some(e) = error {
            return Err(out_err(&path, format!("writing the log: {e}")));
        }
        let sink = writer.into_inner().map_err(|e| io_err(&path)(io::Error::other(e.error().to_string())))?;
        if let Sink::File(f) = &sink {
            if tmp.is_some() {
                f.sync_all().map_err(io_err(&path))?;
            }
        }
        drop(sink);
        if let Some((tmp_path, target)) = tmp {
            tmp_path.persist(&target).map_err(|e| io_err(&path)(e.error))?;
        }
        Ok(())
    }
}

/// A run directory built in a hidden staging directory and put in place as a whole by
/// [`RunDir::commit`] (see the [module docs](self)). Dropped without `commit` (an error, a
/// panic), the staging directory is removed and the target is left as it was.
#[derive(Debug)]
pub struct RunDir {
    target: PathBuf,
    stage: PathBuf,
    marker: &'static str,
    committed: bool,
}

const STAGE_TAG: &str = ".sip-stage-";

fn stage_prefix(target: &Path) -> String {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    format!(".{name}{STAGE_TAG}")
}

/// Remove staging directories of `target` left by processes that no longer exist (killed before
/// they committed). Linux only (process liveness from `/proc`); elsewhere they stay (hidden).
fn remove_stale_stages(target: &Path) {
    #[cfg(target_os = "linux")]
    {
        let prefix = stage_prefix(target);
        let Ok(entries) = fs::read_dir(parent_dir(target)) else { return };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(rest) = name.strip_prefix(&prefix) else { continue };
            let pid = rest.split('-').next().and_then(|p| p.parse::<u32>().ok());
            if let Some(pid) = pid {
                if !Path::new(&format!("/proc/{pid}")).exists() {
                    let _ = fs::remove_dir_all(e.path());
                }
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = target;
}

fn replaceable(dir: &Path, marker: &str) -> Result<bool, Error> {
    let mut entries = fs::read_dir(dir).map_err(io_err(dir))?;
    Ok(entries.next().is_none() || dir.join(marker).is_file())
}

impl RunDir {
    /// Stage a run for the directory `path` (created with its parents if missing). An existing
    /// `path` must be a directory that is empty or holds `marker` (the file every run of this
    /// kind writes), else the error names it and nothing is touched.
    pub fn create(path: impl AsRef<Path>, marker: &'static str) -> Result<Self, Error> {
        let path = path.as_ref();
        if path.as_os_str().is_empty() {
            return Err(out_err(path, "empty path"));
        }
        let target = follow_links(path)?;
        match fs::metadata(&target) {
            Ok(m) if m.is_dir() => {
                if !replaceable(&target, marker)? {
                    return Err(out_err(
                        path,
                        format!("exists and is not an earlier run (not empty, no {marker}); refusing to replace it"),
                    ));
                }
            }
            Ok(_) => return Err(out_err(path, "exists and is not a directory")),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(io_err(path)(e)),
        }
        if target.file_name().is_none() {
            return Err(out_err(path, "has no directory name (give e.g. runs/name)"));
        }
        let parent = parent_dir(&target);
        fs::create_dir_all(&parent).map_err(io_err(&parent))?;
        remove_stale_stages(&target);
        let prefix = format!("{}{}-", stage_prefix(&target), std::process::id());
        let stage = tempfile::Builder::new().prefix(&prefix).tempdir_in(&parent).map_err(io_err(path))?.keep();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            // `tempdir` makes 0700; a run directory is an ordinary directory (0755 less the umask
            // is what `mkdir` gives; the umask is not known here, so use the common 0755).
            let _ = fs::set_permissions(&stage, fs::Permissions::from_mode(0o755));
        }
        Ok(Self { target, stage, marker, committed: false })
    }

    /// The final directory.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The staging directory the files go into until [`RunDir::commit`].
    pub fn staging(&self) -> &Path {
        &self.stage
    }

    /// Write `bytes` as `name` inside the staging directory (synced).
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<(), Error> {
        let p = self.stage.join(name);
        let mut f = fs::File::create(&p).map_err(io_err(&p))?;
        f.write_all(bytes).and_then(|_| f.sync_all()).map_err(io_err(&p))
    }

    /// Put the staged directory in place of the target in one step; the old run (if any) is
    /// removed afterwards.
    pub fn commit(mut self) -> Result<(), Error> {
        if let Ok(d) = fs::File::open(&self.stage) {
            let _ = d.sync_all();
        }
        match fs::rename(&self.stage, &self.target) {
            Ok(()) => {}
            Err(e) if self.target.is_dir() => {
                // The target exists (an earlier run, or a run that committed meanwhile).
                if !replaceable(&self.target, self.marker)? {
                    return Err(out_err(&self.target, "was filled by something else meanwhile; not replaced"));
                }
                let _ = e;
                self.swap_in()?;
            }
            Err(e) => return Err(io_err(&self.target)(e)),
        }
        self.committed = true;
        Ok(())
    }

    /// Replace the existing target by the stage; afterwards `self.stage` holds the old run.
    fn swap_in(&mut self) -> Result<(), Error> {
        #[cfg(target_os = "linux")]
        {
            use rustix::fs::{CWD, RenameFlags, renameat_with};
            match renameat_with(CWD, &self.stage, CWD, &self.target, RenameFlags::EXCHANGE) {
                Ok(()) => {
                    let _ = fs::remove_dir_all(&self.stage);
                    return Ok(());
                }
                // Filesystems without RENAME_EXCHANGE: fall back to two renames.
                Err(rustix::io::Errno::INVAL | rustix::io::Errno::NOSYS) => {}
                Err(e) => return Err(io_err(&self.target)(e.into())),
            }
        }
        let old = self.stage.with_extension("old");
        fs::rename(&self.target, &old).map_err(io_err(&self.target))?;
        fs::rename(&self.stage, &self.target).map_err(io_err(&self.target))?;
        let _ = fs::remove_dir_all(&old);
        Ok(())
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.stage);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_regular_file_is_replaced_atomically_and_keeps_its_permissions() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.json");
        write(&p, b"one").unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            fs::set_permissions(&p, fs::Permissions::from_mode(0o600)).unwrap();
            write(&p, b"two").unwrap();
            assert_eq!(fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o600);
        }
        assert_eq!(fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "no temporary file left: {names:?}");
    }

    #[cfg(unix)]
    #[test]
    fn symlinks_are_written_through_and_devices_in_place() {
        let d = tempfile::tempdir().unwrap();
        let real = d.path().join("real.txt");
        let link = d.path().join("link.txt");
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        write(&link, b"via link").unwrap();
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays a link");
        assert_eq!(fs::read(&real).unwrap(), b"via link");
        assert_eq!(resolve(Path::new("/dev/null")).unwrap(), Target::Stream("/dev/null".into()));
        write("/dev/null", b"discarded").unwrap();
        assert!(matches!(resolve(d.path()), Err(Error::Output { .. })));
        assert!(matches!(resolve(&d.path().join("missing/x.json")), Err(Error::Output { .. })));
    }

    #[test]
    fn a_run_directory_appears_whole_and_never_replaces_foreign_files() {
        let d = tempfile::tempdir().unwrap();
        let run = d.path().join("runs/seed-0");
        let r = RunDir::create(&run, "summary.json").unwrap();
        r.write("policy.json", b"{}").unwrap();
        assert!(!run.exists(), "nothing visible before commit");
        r.write("summary.json", b"{}").unwrap();
        r.commit().unwrap();
        assert!(run.join("policy.json").is_file());
        // A second run replaces the first as a whole: the old file that the new run does not
        // write is gone.
        let r = RunDir::create(&run, "summary.json").unwrap();
        r.write("summary.json", b"{\"second\": true}").unwrap();
        r.commit().unwrap();
        assert!(!run.join("policy.json").exists());
        assert_eq!(fs::read(run.join("summary.json")).unwrap(), b"{\"second\": true}");
        // An abandoned run leaves the old one untouched and no staging directory behind.
        let r = RunDir::create(&run, "summary.json").unwrap();
        r.write("summary.json", b"third").unwrap();
        drop(r);
        assert_eq!(fs::read(run.join("summary.json")).unwrap(), b"{\"second\": true}");
        let left: Vec<_> = fs::read_dir(d.path().join("runs")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 1, "{left:?}");
        // A directory with someone else's files is refused.
        let home = d.path().join("home");
        fs::create_dir(&home).unwrap();
        fs::write(home.join("thesis.tex"), b"precious").unwrap();
        assert!(matches!(RunDir::create(&home, "summary.json"), Err(Error::Output { .. })));
        assert_eq!(fs::read(home.join("thesis.tex")).unwrap(), b"precious");
    }
}
