//! Logging with `tracing`; `RUST_LOG` selects what is shown (default `info`).

/// Installs the global subscriber once; later calls do nothing. Logs go to stderr so
/// that stdout stays for a command's output (echo, tables).
pub fn init() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    use tracing_subscriber::Layer;
    let shown = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        // Colours only on a terminal: the launcher and tests read these lines.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .with_filter(filter);
    // Debug at most, so Zenoh's trace events in its hot paths stay off.
    let watched = WatchLayer.with_filter(
        tracing_subscriber::filter::filter_fn(watched)
            .with_max_level_hint(tracing_subscriber::filter::LevelFilter::DEBUG),
    );
    let _ = tracing_subscriber::registry()
        .with(shown)
        .with(watched)
        .try_init();
    // iceoryx2 logs through its own logger; keep it to errors unless asked for.
    let wanted = std::env::var("RUST_LOG").unwrap_or_default();
    if !wanted.contains("iceoryx2") {
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    }
}

/// A function shown the log events of another library, by target prefix, at every level
/// down to `debug` whatever `RUST_LOG` says: a node turns what a library only says in
/// passing (Zenoh reports a refused certificate at debug level) into a diagnostic of its
/// own. It runs inside the logger, so it must only record, never log.
pub type Watcher = fn(target: &str, message: &str);

static WATCHER: std::sync::OnceLock<(&'static str, Watcher)> = std::sync::OnceLock::new();

/// Shows `watcher` every event whose target starts with `target_prefix` (once per
/// process; a second call returns false and changes nothing). Takes effect with
/// [`init`], whether called before or after it.
pub fn watch(target_prefix: &'static str, watcher: Watcher) -> bool {
    WATCHER.set((target_prefix, watcher)).is_ok()
}

fn watched(meta: &tracing::Metadata<'_>) -> bool {
    *meta.level() <= tracing::Level::DEBUG
        && WATCHER
            .get()
            .is_some_and(|(prefix, _)| meta.target().starts_with(prefix))
}

/// The layer that hands watched events to the watcher, their message as text.
struct WatchLayer;

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for WatchLayer {
    fn on_event(
        &self,
        event: &tracing::Event<'_>,
        _ctx: tracing_subscriber::layer::Context<'_, S>,
    ) {
        struct Message(String);
        impl tracing::field::Visit for Message {
            fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
                if field.name() == "message" {
                    self.0 = format!("{value:?}");
                }
            }
        }
        if let Some((_, watcher)) = WATCHER.get() {
            let mut message = Message(String::new());
            event.record(&mut message);
            watcher(event.metadata().target(), &message.0);
        }
    }
}
