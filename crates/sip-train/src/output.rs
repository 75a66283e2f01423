//! One home for file output: every file the workspace writes goes through here.
//!
//! Libraries produce bytes (policies, exports, reports); this module decides how they reach a
//! path, by what the path is:
//!
//! | the path | how it is written |
//! |---|---|
//! | `-` | standard output, directly |
//! | a regular file, or a name that does not exist yet | atomically: a temporary file beside it, then a rename |
//! | a symbolic link, a device, a FIFO, a socket or a directory | refused with an error naming the path |
//!
//! An atomically replaced file keeps its permissions; a new one gets `0644` less the umask.
//!
//! A reader therefore sees the whole old file or the whole new one, never a part. Nothing is
//! written through a symbolic link (the link's target is not what the user named, and a link
//! planted in a shared directory would redirect a write), nor into a device or FIFO (it cannot
//! be written whole, and a FIFO without a reader would hold the run forever): give the real path,
//! or `-` for standard output.
//!
//! Inputs (weight files, configurations, plant files, voltage lists) are read only from regular
//! files (or `-`, standard input, where a command takes it): a FIFO without a writer would hold
//! the command forever.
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
//! it was.
//!
//! A directory is a sip run only when sip marked it so: every run directory holds the marker
//! `.sip-run.json` (`{"format": "sip-run", "version": 1, "tool": ..., "kind": "train" | "sweep",
//! "files": [...]}`), which names the files sip wrote there. An existing directory is replaced
//! only when it is empty or marked (or, from before the marker, holds nothing but the files an
//! earlier sip run of the same kind writes); and nothing sip did not write is ever deleted: a
//! user's `plots/` or notes inside an earlier run move into the new run as they are, and a
//! directory of someone else's files is refused before any work (`--out .` never deletes
//! anything).

use crate::Error;
use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Where a path's bytes go (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// `-`: standard output.
    Stdout,
    /// A regular file (existing or not); written atomically.
    File(PathBuf),
}

fn out_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::Output { path: path.to_path_buf(), problem: problem.into() }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_path_buf(), source }
}

/// `path` itself when it is not a symbolic link (it need not exist).
fn not_a_link(path: &Path) -> Result<PathBuf, Error> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => {
            Err(out_err(path, "is a symbolic link: sip never writes through one (give the path it points to)"))
        }
        _ => Ok(path.to_path_buf()),
    }
}

/// Check that the input `path` is a regular file (following links, as readers do), before it
/// is opened: a FIFO or a device would block or stream forever.
pub fn check_input(path: &Path) -> Result<(), Error> {
    match fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) if m.is_dir() => Err(out_err(path, "is a directory, not a file")),
        Ok(_) => Err(out_err(path, "is not a regular file (a FIFO, device or socket): sip reads inputs from files")),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// What `path` is and how it will be written (see the [module docs](self)).
pub fn resolve(path: &Path) -> Result<Target, Error> {
    if path.as_os_str() == "-" {
        return Ok(Target::Stdout);
    }
    if path.as_os_str().is_empty() {
        return Err(out_err(path, "empty path"));
    }
    let p = not_a_link(path)?;
    match fs::metadata(&p) {
        Ok(m) => {
            let ft = m.file_type();
            if ft.is_file() {
                return Ok(Target::File(p));
            }
            if ft.is_dir() {
                return Err(out_err(path, "is a directory (give a file name)"));
            }
            Err(out_err(
                path,
                "is a device, FIFO or socket: sip writes files whole and never into one (give a file, or - for standard output)",
            ))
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
    check_input(path)?;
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
        let mut log = Self::open(path)?;
        log.writer.write_record(header)?;
        Ok(log)
    }

    /// Resolve `path` and open it, before the header is known (a log whose columns depend on
    /// what a device announces): [`CsvLog::header`] writes it.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, Error> {
        let path = path.as_ref();
        let (sink, tmp) = match resolve(path)? {
            Target::Stdout => (Sink::Stdout(io::stdout()), None),
            Target::File(p) => {
                let (file, tmp_path) = temp_beside(&p).map_err(io_err(path))?.into_parts();
                (Sink::File(file), Some((tmp_path, p)))
            }
        };
        let writer = csv::Writer::from_writer(sink);
        Ok(Self { path: path.to_path_buf(), writer, tmp, error: None, rows: 0 })
    }

    /// Write the header of a log made by [`CsvLog::open`] (an error is kept for
    /// [`CsvLog::finish`], as a row's).
    pub fn header(&mut self, header: &[&str]) {
        if self.error.is_none()
            && let Err(e) = self.writer.write_record(header)
        {
            self.error = Some(e);
        }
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
        if let Sink::File(f) = &sink
            && tmp.is_some()
        {
            f.sync_all().map_err(io_err(&path))?;
        }
        drop(sink);
        if let Some((tmp_path, target)) = tmp {
            tmp_path.persist(&target).map_err(|e| io_err(&path)(e.error))?;
        }
        Ok(())
    }
}

/// The file that marks a directory as a sip run (see the [module docs](self)).
pub const RUN_MARKER: &str = ".sip-run.json";

/// The `format` of [`RUN_MARKER`].
const RUN_FORMAT: &str = "sip-run";

/// What a run directory holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunKind {
    /// A training run (`train`, `sip train`): the policy, its configuration, the logs, plots
    /// and summary.
    Train,
    /// A sweep (`sip sweep`): `sweep.csv` and `sweep.md`.
    Sweep,
}

impl RunKind {
    /// `train` or `sweep`, as the marker says.
    pub const fn name(self) -> &'static str {
        match self {
            RunKind::Train => "train",
            RunKind::Sweep => "sweep",
        }
    }

    /// The files a run of this kind wrote before the marker existed: a directory of only these
    /// (the key file among them) is an earlier run.
    fn legacy_files(self) -> (&'static str, &'static [&'static str]) {
        match self {
            RunKind::Train => (
                "summary.json",
                &[
                    "summary.json",
                    "policy.json",
                    "value.json",
                    "config.toml",
                    "training.csv",
                    "learning_curve.svg",
                    "rollout.svg",
                ],
            ),
            RunKind::Sweep => ("sweep.csv", &["sweep.csv", "sweep.md"]),
        }
    }
}

/// A run directory built in a hidden staging directory and put in place as a whole by
/// [`RunDir::commit`] (see the [module docs](self)). Dropped without `commit` (an error, a
/// panic), the staging directory is removed and the target is left as it was.
#[derive(Debug)]
pub struct RunDir {
    target: PathBuf,
    stage: PathBuf,
    kind: RunKind,
    written: std::cell::RefCell<Vec<String>>,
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
            if let Some(pid) = pid
                && !Path::new(&format!("/proc/{pid}")).exists()
            {
                let _ = fs::remove_dir_all(e.path());
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = target;
}

/// What an existing directory is, to a run of `kind`.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Existing {
    /// Empty: nothing to keep.
    Empty,
    /// A run of `kind`: the files sip wrote there (to be replaced), and the entries it did not
    /// write (to be kept).
    Run { ours: Vec<String>, foreign: Vec<String> },
    /// Not a run of `kind` (why).
    Foreign(String),
}

/// The manifest of an export directory: the files the last `sip export` wrote there.
pub const EXPORT_MANIFEST: &str = ".sip-export.json";

/// Write `files` (name, bytes) into the export directory `dir` (created if missing), each
/// atomically, under an exclusive lock of the directory's manifest (two exports into one
/// directory never mix), and remove the files the previous export wrote there that this one
/// does not (a deeper network's `W3.csv` beside a shallower one's): only the files the manifest
/// names, never anything else in the directory. Returns the paths written.
pub fn write_export(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<Vec<PathBuf>, Error> {
    if fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(out_err(dir, "is a symbolic link: sip never writes through one"));
    }
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let lock_path = dir.join(".sip-export.lock");
    let lock =
        fs::OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path).map_err(io_err(&lock_path))?;
    lock.lock().map_err(io_err(&lock_path))?;
    let manifest = dir.join(EXPORT_MANIFEST);
    let previous: Vec<String> = match fs::symlink_metadata(&manifest) {
        Ok(_) => read_text(&manifest, 1 << 20)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| {
                v["files"].as_array().map(|a| a.iter().filter_map(|f| f.as_str().map(String::from)).collect())
            })
            .unwrap_or_default(),
        Err(_) => Vec::new(),
    };
    let mut written = Vec::new();
    for (name, bytes) in files {
        let path = dir.join(name);
        write(&path, bytes)?;
        written.push(path);
    }
    for old in previous.iter().filter(|o| !files.iter().any(|(n, _)| n == *o)) {
        // Only plain names the manifest lists, and only regular files.
        let p = dir.join(old);
        if !old.contains('/') && fs::symlink_metadata(&p).is_ok_and(|m| m.is_file()) {
            let _ = fs::remove_file(&p);
        }
    }
    let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
    let doc = serde_json::json!({"format": "sip-export", "version": 1, "files": names});
    write(&manifest, (doc.to_string() + "\n").as_bytes())?;
    drop(lock);
    Ok(written)
}

/// Remove the training run directory `dir`, when (and only when) sip marked it as one: a
/// directory of anything else is left as it is (an error says so).
pub fn remove_run(dir: &Path) -> Result<(), Error> {
    match fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => return Err(out_err(dir, "is not a directory")),
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io_err(dir)(e)),
    }
    match marked_files(dir, RunKind::Train) {
        Ok(Some(_)) => fs::remove_dir_all(dir).map_err(io_err(dir)),
        Ok(None) => Err(out_err(dir, "is not a sip run: left as it is")),
        Err(why) => Err(out_err(dir, why)),
    }
}

/// The names listed in the marker of `dir`, when it is a sip run of `kind`.
fn marked_files(dir: &Path, kind: RunKind) -> Result<Option<Vec<String>>, String> {
    let marker = dir.join(RUN_MARKER);
    if fs::symlink_metadata(&marker).is_err() {
        return Ok(None);
    }
    let text = read_text(&marker, 1 << 20).map_err(|e| format!("its {RUN_MARKER} cannot be read ({e})"))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|_| format!("its {RUN_MARKER} is not a sip run marker"))?;
    if v["format"] != RUN_FORMAT {
        return Err(format!("its {RUN_MARKER} is not a sip run marker"));
    }
    if v["kind"] != kind.name() {
        return Err(format!("it is a sip {} run, not a {} run", v["kind"].as_str().unwrap_or("?"), kind.name()));
    }
    let files = v["files"].as_array().ok_or_else(|| format!("its {RUN_MARKER} lists no files"))?;
    Ok(Some(files.iter().filter_map(|f| f.as_str()).filter(|f| is_plain_name(f)).map(str::to_string).collect()))
}

/// A file name without a directory part (what a marker may list).
fn is_plain_name(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains('/') && !name.contains('\\')
}

fn examine(dir: &Path, kind: RunKind) -> Result<Existing, Error> {
    let names: Vec<String> = fs::read_dir(dir)
        .map_err(io_err(dir))?
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<Result<_, _>>()
        .map_err(io_err(dir))?;
    if names.is_empty() {
        return Ok(Existing::Empty);
    }
    let ours = match marked_files(dir, kind) {
        Err(why) => return Ok(Existing::Foreign(why)),
        Ok(Some(mut files)) => {
            files.push(RUN_MARKER.to_string());
            files
        }
        Ok(None) => {
            let (key, legacy) = kind.legacy_files();
            if !(names.iter().any(|n| n == key) && names.iter().all(|n| legacy.contains(&n.as_str()))) {
                return Ok(Existing::Foreign(format!("it was not made by sip (no {RUN_MARKER})")));
            }
            legacy.iter().map(|s| s.to_string()).collect()
        }
    };
    let (ours, foreign): (Vec<String>, Vec<String>) = names.into_iter().partition(|n| ours.contains(n));
    Ok(Existing::Run { ours, foreign })
}

impl RunDir {
    /// Stage a run of `kind` for the directory `path` (created with its parents if missing). An
    /// existing `path` must be a directory that is empty or an earlier run of this kind (see the
    /// [module docs](self)), else the error names it and nothing is touched.
    pub fn create(path: impl AsRef<Path>, kind: RunKind) -> Result<Self, Error> {
        let path = path.as_ref();
        if path.as_os_str().is_empty() {
            return Err(out_err(path, "empty path"));
        }
        let target = not_a_link(path)?;
        match fs::metadata(&target) {
            Ok(m) if m.is_dir() => match examine(&target, kind)? {
                Existing::Foreign(why) => {
                    return Err(out_err(
                        path,
                        format!("exists and is not an earlier run: {why}; refusing to replace it (give another --out)"),
                    ));
                }
                Existing::Run { foreign, .. } => {
                    let names = kind.legacy_files().1;
                    if let Some(n) = foreign.iter().find(|n| names.contains(&n.as_str())) {
                        return Err(out_err(
                            path,
                            format!("holds a {n} that sip did not write, and a run writes one; refusing to replace it"),
                        ));
                    }
                }
                Existing::Empty => {}
            },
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
        Ok(Self { target, stage, kind, written: Default::default(), committed: false })
    }

    /// The final directory.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The staging directory the files go into until [`RunDir::commit`].
    pub fn staging(&self) -> &Path {
        &self.stage
    }

    /// Write `bytes` as `name` (a plain file name) inside the staging directory (synced).
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<(), Error> {
        if !is_plain_name(name) || name == RUN_MARKER {
            return Err(out_err(&self.stage.join(name), "internal: not a plain file name of a run"));
        }
        let p = self.stage.join(name);
        let mut f = fs::File::create(&p).map_err(io_err(&p))?;
        f.write_all(bytes).and_then(|_| f.sync_all()).map_err(io_err(&p))?;
        let mut w = self.written.borrow_mut();
        if !w.iter().any(|n| n == name) {
            w.push(name.to_string());
        }
        Ok(())
    }

    /// Put the staged directory in place of the target in one step: the marker is written, the
    /// entries of an earlier run that sip did not write move into the new run, and the earlier
    /// run's own files are removed afterwards.
    pub fn commit(mut self) -> Result<(), Error> {
        let marker = serde_json::json!({
            "format": RUN_FORMAT,
            "version": 1,
            "tool": concat!("sip ", env!("CARGO_PKG_VERSION")),
            "kind": self.kind.name(),
            "files": *self.written.borrow(),
        });
        let p = self.stage.join(RUN_MARKER);
        let text = serde_json::to_string_pretty(&marker).unwrap_or_default() + "\n";
        fs::write(&p, text).map_err(io_err(&p))?;
        if let Ok(d) = fs::File::open(&self.stage) {
            let _ = d.sync_all();
        }
        match fs::rename(&self.stage, &self.target) {
            Ok(()) => {}
            Err(_) if self.target.is_dir() => {
                // The target exists (an earlier run, or a run that committed meanwhile).
                let foreign = match examine(&self.target, self.kind)? {
                    Existing::Empty => Vec::new(),
                    Existing::Run { foreign, .. } => foreign,
                    Existing::Foreign(why) => {
                        return Err(out_err(&self.target, format!("was filled meanwhile ({why}); not replaced")));
                    }
                };
                self.keep_foreign(&self.target, &self.stage, &foreign)?;
                if let Err(e) = self.swap_in() {
                    // Nothing was swapped: the user's entries go back where they were.
                    for n in &foreign {
                        let _ = fs::rename(self.stage.join(n), self.target.join(n));
                    }
                    return Err(e);
                }
            }
            Err(e) => return Err(io_err(&self.target)(e)),
        }
        self.committed = true;
        Ok(())
    }

    /// Move the entries `names` (what sip did not write) from `from` into `to`, keeping their
    /// names; one that clashes with a file of the new run is refused (nothing moved).
    fn keep_foreign(&self, from: &Path, to: &Path, names: &[String]) -> Result<(), Error> {
        if let Some(clash) = names.iter().find(|n| to.join(n.as_str()).exists()) {
            return Err(out_err(
                &from.join(clash),
                "was not written by sip and the new run writes a file of that name; not replaced",
            ));
        }
        for n in names {
            fs::rename(from.join(n), to.join(n)).map_err(io_err(&from.join(n)))?;
        }
        Ok(())
    }

    /// Replace the existing target by the stage. Afterwards the old run (at `self.stage`) is
    /// removed: its files that sip wrote go, anything else that appeared there meanwhile moves
    /// into the new run.
    fn swap_in(&mut self) -> Result<(), Error> {
        #[cfg(target_os = "linux")]
        {
            use rustix::fs::{CWD, RenameFlags, renameat_with};
            match renameat_with(CWD, &self.stage, CWD, &self.target, RenameFlags::EXCHANGE) {
                Ok(()) => {
                    let old = self.stage.clone();
                    self.retire(&old);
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
        self.retire(&old);
        Ok(())
    }

    /// Remove the earlier run swapped out to `old`: the files sip wrote; whatever else is there
    /// moves into the new run (or, on a clash, stays in `old`, which is then kept).
    fn retire(&self, old: &Path) {
        let foreign = match examine(old, self.kind) {
            Ok(Existing::Run { ours, foreign }) => {
                for n in &ours {
                    let p = old.join(n);
                    let _ = if p.is_dir() { fs::remove_dir_all(&p) } else { fs::remove_file(&p) };
                }
                foreign
            }
            _ => return,
        };
        if foreign.is_empty() || self.keep_foreign(old, &self.target, &foreign).is_ok() {
            let _ = fs::remove_dir(old);
        }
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
    fn symlinks_devices_and_fifos_are_refused_and_left_as_they_are() {
        let d = tempfile::tempdir().unwrap();
        let real = d.path().join("real.txt");
        fs::write(&real, b"mine").unwrap();
        let link = d.path().join("link.txt");
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        let e = write(&link, b"via link").unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays a link");
        assert_eq!(fs::read(&real).unwrap(), b"mine", "nothing written through it");
        let e = write("/dev/null", b"discarded").unwrap_err().to_string();
        assert!(e.contains("device, FIFO"), "{e}");
        let fifo = d.path().join("fifo");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        assert!(write(&fifo, b"x").is_err() && CsvLog::create(&fifo, &["a"]).is_err(), "never blocks on a FIFO");
        let e = read_text(&fifo, 10).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        assert!(matches!(resolve(d.path()), Err(Error::Output { .. })));
        assert!(matches!(resolve(&d.path().join("missing/x.json")), Err(Error::Output { .. })));
    }

    #[test]
    fn a_run_directory_appears_whole_and_never_replaces_foreign_files() {
        let d = tempfile::tempdir().unwrap();
        let run = d.path().join("runs/seed-0");
        let r = RunDir::create(&run, RunKind::Train).unwrap();
        r.write("policy.json", b"{}").unwrap();
        assert!(!run.exists(), "nothing visible before commit");
        r.write("summary.json", b"{}").unwrap();
        r.commit().unwrap();
        assert!(run.join("policy.json").is_file());
        // A second run replaces the first as a whole: the old file that the new run does not
        // write is gone.
        let r = RunDir::create(&run, RunKind::Train).unwrap();
        r.write("summary.json", b"{\"second\": true}").unwrap();
        r.commit().unwrap();
        assert!(!run.join("policy.json").exists());
        assert_eq!(fs::read(run.join("summary.json")).unwrap(), b"{\"second\": true}");
        // An abandoned run leaves the old one untouched and no staging directory behind.
        let r = RunDir::create(&run, RunKind::Train).unwrap();
        r.write("summary.json", b"third").unwrap();
        drop(r);
        assert_eq!(fs::read(run.join("summary.json")).unwrap(), b"{\"second\": true}");
        let left: Vec<_> = fs::read_dir(d.path().join("runs")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 1, "{left:?}");
        // A directory with someone else's files is refused.
        let home = d.path().join("home");
        fs::create_dir(&home).unwrap();
        fs::write(home.join("thesis.tex"), b"precious").unwrap();
        assert!(matches!(RunDir::create(&home, RunKind::Train), Err(Error::Output { .. })));
        assert_eq!(fs::read(home.join("thesis.tex")).unwrap(), b"precious");
    }

    /// Issue 26, item 2: a directory is a run only when sip marked it so, and nothing sip did
    /// not write is deleted.
    #[test]
    fn a_users_summary_json_is_not_a_run_and_a_users_files_in_a_run_survive_a_rerun() {
        let d = tempfile::tempdir().unwrap();
        // A folder with the user's own summary.json, data.csv and src/: refused, untouched.
        let mine = d.path().join("mine");
        fs::create_dir_all(mine.join("src")).unwrap();
        fs::write(mine.join("summary.json"), b"{\"mine\": 1}").unwrap();
        fs::write(mine.join("data.csv"), b"1,2").unwrap();
        let e = RunDir::create(&mine, RunKind::Train).unwrap_err().to_string();
        assert!(e.contains("not made by sip"), "{e}");
        assert_eq!(fs::read(mine.join("summary.json")).unwrap(), b"{\"mine\": 1}");
        assert!(mine.join("src").is_dir() && mine.join("data.csv").is_file());
        // A run, then the user's plots/ and export/ inside it, then a rerun: kept as they are.
        let run = d.path().join("run");
        let r = RunDir::create(&run, RunKind::Train).unwrap();
        r.write("summary.json", b"one").unwrap();
        r.write("rollout.svg", b"<svg/>").unwrap();
        r.commit().unwrap();
        let marker: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(run.join(RUN_MARKER)).unwrap()).unwrap();
        assert_eq!((marker["format"].as_str(), marker["kind"].as_str()), (Some("sip-run"), Some("train")));
        fs::create_dir_all(run.join("plots")).unwrap();
        fs::write(run.join("plots/mine.png"), b"png").unwrap();
        fs::create_dir_all(run.join("export")).unwrap();
        fs::write(run.join("notes.txt"), b"notes").unwrap();
        let r = RunDir::create(&run, RunKind::Train).unwrap();
        r.write("summary.json", b"two").unwrap();
        r.commit().unwrap();
        assert_eq!(fs::read(run.join("summary.json")).unwrap(), b"two");
        assert!(!run.join("rollout.svg").exists(), "the earlier run's own file goes");
        assert_eq!(fs::read(run.join("plots/mine.png")).unwrap(), b"png");
        assert!(run.join("export").is_dir());
        assert_eq!(fs::read(run.join("notes.txt")).unwrap(), b"notes");
        let left: Vec<_> = fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 2, "no staging directory left: {left:?}");
        // A user's file whose name the new run writes is not overwritten.
        fs::remove_file(run.join("notes.txt")).unwrap();
        fs::write(run.join("policy.json"), b"the user's").unwrap();
        let e = RunDir::create(&run, RunKind::Train).unwrap_err().to_string();
        assert!(e.contains("policy.json that sip did not write"), "{e}");
        assert_eq!(fs::read(run.join("policy.json")).unwrap(), b"the user's");
        assert_eq!(fs::read(run.join("plots/mine.png")).unwrap(), b"png");
        // A sweep is not a training run.
        let sw = d.path().join("sweep");
        let r = RunDir::create(&sw, RunKind::Sweep).unwrap();
        r.write("sweep.csv", b"a").unwrap();
        r.commit().unwrap();
        assert!(RunDir::create(&sw, RunKind::Train).unwrap_err().to_string().contains("not a train run"));
    }

    #[test]
    fn a_run_from_before_the_marker_is_recognised_by_its_files_alone() {
        let d = tempfile::tempdir().unwrap();
        let run = d.path().join("old");
        fs::create_dir(&run).unwrap();
        for f in ["summary.json", "policy.json", "config.toml", "training.csv"] {
            fs::write(run.join(f), b"old").unwrap();
        }
        let r = RunDir::create(&run, RunKind::Train).unwrap();
        r.write("summary.json", b"new").unwrap();
        r.commit().unwrap();
        assert_eq!(fs::read(run.join("summary.json")).unwrap(), b"new");
        assert!(!run.join("policy.json").exists());
        // With anything else in it, it is not recognised.
        fs::create_dir(d.path().join("other")).unwrap();
        fs::write(d.path().join("other/summary.json"), b"x").unwrap();
        fs::write(d.path().join("other/data.csv"), b"x").unwrap();
        assert!(RunDir::create(d.path().join("other"), RunKind::Train).is_err());
    }
}
