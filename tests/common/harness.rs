//! The harness every binary in `tests/` runs under (`harness = false`, driven by
//! `libtest-mimic`), so that each GPU check runs once per backend as its own named trial and
//! what cannot run here shows as *ignored*, not passed.
//!
//! The suite is a few binaries by area (`tests/rendering/`, `tests/files/`, `tests/cli/`, as
//! wgpu's GPU tests are one binary with a module per area), plus `tests/distributed.rs` (MPI)
//! and `tests/viewer.rs` (the viewer feature). Each module of a binary lists its tests, and
//! the binary's `main` runs every module's:
//!
//! ```ignore
//! pub(crate) fn tests() -> Vec<Test> {
//!     vec![
//!         cpu!(parses_every_header),
//!         gpu!(matches_reference_at_defaults),           // fn(&Backend), once per backend
//!         gpu!(converges_on_the_mri_head).needs_data(HEAD),
//!         gpu!(measures_blending).needs("rgba32float blending", |c| c.has(..)),
//!     ]
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     harness::run_groups(vec![("view_aligned", view_aligned::tests()), ...])
//! }
//! ```
//!
//! Trials are named `<module>::<test>` and `<module>::<test>::<backend>`
//! (e.g. `view_aligned::stats_and_memory::gl`; a one-file binary's module is the binary). A
//! binary builds once and links once, its trials share one context per backend and run in one
//! pool of threads (`--test-threads`). A backend with no adapter here, or left out by
//! `WGPU_BACKEND`, makes its trials ignored, and the reason is printed once to stderr;
//! `VOLSLICE_REQUIRE_BACKENDS=vulkan,gl` (CI) turns a missing adapter into failed trials
//! instead. A missing `../shared/data` file or device feature ignores the trials that need it,
//! with the reason. Each backend's context is made once per binary (only if a trial of it is
//! left after filtering) and shared by its trials; error scopes are per thread in wgpu, so
//! trials on parallel threads do not see each other's errors.
//!
//! Output: libtest-mimic captures nothing, so tests print through [`note!`], which keeps a
//! trial's lines and shows them only when it fails, or as they come under `--nocapture`.
//! Every libtest argument works as usual (`--list`, `--ignored`, `--include-ignored`, filters,
//! `--exact`, `--skip`, `--test-threads`).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::process::ExitCode;
use std::sync::{Arc, OnceLock};

use libtest_mimic::{Arguments, Completion, Failed, Trial};
use volslice::gpu::{ContextOptions, GpuContext};

/// One backend's context, shared by every trial of that backend in a binary.
pub(crate) struct Backend {
    /// `vulkan` or `gl`: the trial name's suffix and the `WGPU_BACKEND` value.
    pub(crate) name: &'static str,
    /// A context on that backend with validation on.
    pub(crate) ctx: GpuContext,
}

/// The backends a GPU test runs on, in trial order.
const BACKENDS: [(&str, wgpu::Backends); 2] = [
    ("vulkan", wgpu::Backends::VULKAN),
    ("gl", wgpu::Backends::GL),
];

/// What a backend must offer for a test: a name for the reason, and the check.
type Feature = (&'static str, fn(&GpuContext) -> bool);

enum Body {
    Cpu(fn()),
    Gpu(fn(&Backend)),
}

/// One test as a file declares it: a body and what it needs to run.
pub(crate) struct Test {
    name: &'static str,
    body: Body,
    data: Vec<&'static str>,
    features: Vec<Feature>,
}

impl Test {
    /// A test that runs once (prefer the [`cpu!`] macro, which names it after the function).
    pub(crate) fn cpu(name: &'static str, f: fn()) -> Test {
        Test::new(name, Body::Cpu(f))
    }

    /// A test that runs once per backend (prefer the [`gpu!`] macro).
    pub(crate) fn gpu(name: &'static str, f: fn(&Backend)) -> Test {
        Test::new(name, Body::Gpu(f))
    }

    fn new(name: &'static str, body: Body) -> Test {
        Test {
            name,
            body,
            data: Vec::new(),
            features: Vec::new(),
        }
    }

    /// Ignored (with the reason) where `../shared/data/<file>` is missing.
    pub(crate) fn needs_data(mut self, file: &'static str) -> Test {
        self.data.push(file);
        self
    }

    /// Ignored on a backend whose context fails `has` (`what` names the capability).
    pub(crate) fn needs(mut self, what: &'static str, has: fn(&GpuContext) -> bool) -> Test {
        self.features.push((what, has));
        self
    }
}

/// `cpu!(f)`: the test `f: fn()`, named after it.
macro_rules! cpu {
    ($f:ident) => {
        $crate::common::harness::Test::cpu(stringify!($f), $f)
    };
}

/// `gpu!(f)`: the test `f: fn(&Backend)`, once per backend, named after it.
macro_rules! gpu {
    ($f:ident) => {
        $crate::common::harness::Test::gpu(stringify!($f), $f)
    };
}

/// `note!(...)`: `println!` for tests; the lines show when the trial fails, or at once under
/// `--nocapture`.
macro_rules! note {
    ($($arg:tt)*) => {
        $crate::common::harness::note_line(&format!($($arg)*))
    };
}

pub(crate) use {cpu, gpu, note};

static NOCAPTURE: OnceLock<bool> = OnceLock::new();

thread_local! {
    static CAPTURED: RefCell<String> = const { RefCell::new(String::new()) };
}

/// What [`note!`] calls: one line (a newline is added).
pub(crate) fn note_line(line: &str) {
    if *NOCAPTURE.get().unwrap_or(&true) {
        println!("{line}");
    } else {
        CAPTURED.with(|c| {
            let mut c = c.borrow_mut();
            c.push_str(line);
            c.push('\n');
        });
    }
}

/// The unwind payload of [`ignore`].
struct Ignore(String);

/// Ends the running trial as ignored with `reason`, for what only the test itself can find
/// out (a tool missing on this machine, a limit this device does not reach).
pub(crate) fn ignore(reason: impl Into<String>) -> ! {
    // resume_unwind skips the panic hook: nothing is printed as if the test had panicked.
    resume_unwind(Box::new(Ignore(reason.into())))
}

/// Runs `body` as one trial: its notes kept for a failure, [`ignore`] turned into an ignored
/// outcome, a panic into a failure with the panic's message.
fn outcome(name: &str, body: impl FnOnce()) -> Result<Completion, Failed> {
    CAPTURED.with(|c| c.borrow_mut().clear());
    let start = std::time::Instant::now();
    let result = catch_unwind(AssertUnwindSafe(body));
    record_time(name, start.elapsed());
    let notes = CAPTURED.with(|c| std::mem::take(&mut *c.borrow_mut()));
    match result {
        Ok(()) => Ok(Completion::Completed),
        Err(payload) => {
            if let Some(Ignore(reason)) = payload.downcast_ref::<Ignore>() {
                return Ok(Completion::ignored_with(reason));
            }
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panicked".into());
            Err(if notes.is_empty() {
                msg.into()
            } else {
                format!("{msg}\n---- notes ----\n{notes}").into()
            })
        }
    }
}

/// With `VOLSLICE_TRIAL_TIMES=FILE` set, each trial appends `seconds<TAB>name` to FILE, so
/// that the slow trials of a binary can be found (`sort -rn FILE | head`).
fn record_time(name: &str, took: std::time::Duration) {
    use std::io::Write;
    let Some(path) = std::env::var_os("VOLSLICE_TRIAL_TIMES") else {
        return;
    };
    let line = format!("{:.2}\t{name}\n", took.as_secs_f64());
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
    {
        let _ = f.write_all(line.as_bytes());
    }
}

/// `../shared/data/<name>` relative to the crate, if present.
pub(crate) fn shared_data(name: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(name);
    p.is_file().then_some(p)
}

/// What a backend is in this run.
enum Availability {
    Ready(Arc<Backend>),
    /// Its trials are ignored, for this reason.
    Ignored(String),
    /// Required (`VOLSLICE_REQUIRE_BACKENDS`) but unavailable: its trials fail with this.
    Failing(String),
}

/// Makes the context of `name` unless `WGPU_BACKEND` leaves it out.
fn open(name: &'static str, backends: wgpu::Backends) -> Availability {
    if let Ok(only) = std::env::var("WGPU_BACKEND") {
        if !only.to_lowercase().contains(name) {
            return Availability::Ignored(format!("{name}: left out by WGPU_BACKEND={only}"));
        }
    }
    let opts = ContextOptions {
        backends: Some(backends),
        adapter_name: None,
        validation: Some(true),
    };
    match GpuContext::new(&opts) {
        Ok(ctx) => Availability::Ready(Arc::new(Backend { name, ctx })),
        Err(e) => {
            let required = std::env::var("VOLSLICE_REQUIRE_BACKENDS").unwrap_or_default();
            if required.split(',').any(|r| r.trim() == name) {
                Availability::Failing(format!(
                    "backend {name} is required (VOLSLICE_REQUIRE_BACKENDS={required}) but \
                     has no adapter: {e}"
                ))
            } else {
                Availability::Ignored(format!("{name}: no adapter: {e}"))
            }
        }
    }
}

/// Builds the trials of `tests` and runs them as the command line says, named after the
/// binary; the exit code says whether any failed.
pub(crate) fn run(tests: Vec<Test>) -> ExitCode {
    run_groups(vec![(env!("CARGO_CRATE_NAME"), tests)])
}

/// The same for a binary of several modules: each group's trials are named after it.
pub(crate) fn run_groups(groups: Vec<(&'static str, Vec<Test>)>) -> ExitCode {
    let args = Arguments::from_args();
    let _ = NOCAPTURE.set(args.nocapture);
    let binary = env!("CARGO_CRATE_NAME");
    let tests: Vec<(&'static str, Test)> = groups
        .into_iter()
        .flat_map(|(group, tests)| tests.into_iter().map(move |t| (group, t)))
        .collect();
    let trial_name = |(group, test): &(&str, Test), backend: Option<&str>| match backend {
        Some(b) => format!("{group}::{}::{b}", test.name),
        None => format!("{group}::{}", test.name),
    };
    // A context only where a trial of its backend is left after filtering, and not for a
    // plain `--list` (which does not show what is ignored).
    let wanted = |backend: &str| {
        (!args.list || args.ignored)
            && tests.iter().any(|t| {
                matches!(t.1.body, Body::Gpu(_))
                    && !args.is_filtered_out(&probe(trial_name(t, Some(backend))))
            })
    };
    let wanted: Vec<bool> = BACKENDS.iter().map(|(n, _)| wanted(n)).collect();
    // Both contexts at once: each takes a noticeable part of a second on the CPU drivers.
    let available: Vec<Option<Availability>> = std::thread::scope(|s| {
        let handles: Vec<_> = BACKENDS
            .iter()
            .zip(&wanted)
            .map(|(&(name, b), &w)| w.then(|| s.spawn(move || open(name, b))))
            .collect();
        handles
            .into_iter()
            .map(|h| h.map(|h| h.join().expect("context creation panicked")))
            .collect()
    });

    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    let mut trials = Vec::new();
    for entry in &tests {
        let test = &entry.1;
        let missing_data: Vec<String> = test
            .data
            .iter()
            .filter(|f| shared_data(f).is_none())
            .map(|f| format!("../shared/data/{f} is missing"))
            .collect();
        match test.body {
            Body::Cpu(f) => {
                let name = trial_name(entry, None);
                trials.push(match missing_data.first() {
                    Some(why) => ignored(name, why.clone(), &mut reasons),
                    None => {
                        let n = name.clone();
                        Trial::ignorable_test(name, move || outcome(&n, f))
                    }
                });
            }
            Body::Gpu(f) => {
                for ((backend, _), avail) in BACKENDS.iter().zip(&available) {
                    let name = trial_name(entry, Some(backend));
                    let why = match avail {
                        // Filtered out: the flag does not matter, it will not be listed.
                        None => Some("filtered out".to_string()),
                        Some(Availability::Ignored(why)) => Some(why.clone()),
                        Some(Availability::Failing(why)) => {
                            let why = why.clone();
                            trials.push(Trial::test(name, move || Err(why.into())));
                            continue;
                        }
                        Some(Availability::Ready(b)) => {
                            missing_data.first().cloned().or_else(|| {
                                test.features
                                    .iter()
                                    .find(|(_, has)| !has(&b.ctx))
                                    .map(|(what, _)| format!("{backend}: no {what}"))
                            })
                        }
                    };
                    trials.push(match (why, avail) {
                        (None, Some(Availability::Ready(b))) => {
                            let b = Arc::clone(b);
                            let n = name.clone();
                            Trial::ignorable_test(name, move || outcome(&n, || f(&b)))
                        }
                        (why, _) => ignored(name, why.unwrap_or_default(), &mut reasons),
                    });
                }
            }
        }
    }
    if !args.list {
        for (why, n) in &reasons {
            eprintln!("{binary}: ignoring {n} trial(s): {why}");
        }
    }
    libtest_mimic::run(&args, trials).exit_code()
}

/// A stand-in trial for asking whether the name filters leave `name` in; flagged ignored so
/// that `--ignored` does not filter it out before its backend has been probed.
fn probe(name: String) -> Trial {
    Trial::test(name, || Ok(())).with_ignored_flag(true)
}

/// A trial flagged ignored; run anyway (`--ignored`), it reports why it cannot run.
fn ignored(name: String, why: String, reasons: &mut BTreeMap<String, usize>) -> Trial {
    if why != "filtered out" {
        *reasons.entry(why.clone()).or_default() += 1;
    }
    Trial::ignorable_test(name, move || Ok(Completion::ignored_with(why))).with_ignored_flag(true)
}
