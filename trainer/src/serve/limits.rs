//! What bounds the server's work, one owner for each number: connections,
//! how long a client may take, replays running and waiting, and event
//! streams, and how long a write to a client may stall. Past the replay
//! and stream limits a request is answered `503` with `Retry-After` at
//! once; past the connection limit, connections wait in the kernel's
//! listen backlog.

use std::time::Duration;

/// Connections served at once; further ones wait in the listen backlog.
pub const MAX_CONNECTIONS: usize = 256;
/// How long a client may take to send its request headers (also how long
/// an idle keep-alive connection stays open) and, separately, its body.
pub const CLIENT_TIMEOUT: Duration = Duration::from_secs(10);
/// Replays that may wait for a core beside the ones running (one per core).
pub const REPLAY_QUEUE: usize = 8;
/// Open metric event streams.
pub const MAX_STREAMS: usize = 32;
/// A stream ends after this long, and after this long without a new
/// record; the browser's `EventSource` reconnects and resumes from its
/// `Last-Event-ID`, so a live page loses nothing.
pub const STREAM_LIFETIME: Duration = Duration::from_secs(30 * 60);
pub const STREAM_IDLE: Duration = Duration::from_secs(5 * 60);
/// A write to a client that cannot go on for this long (the client stopped
/// reading) ends its connection, freeing its slot.
pub const WRITE_STALL: Duration = Duration::from_secs(30);
/// What a busy answer's `Retry-After` says, in seconds.
pub const RETRY_AFTER_SECS: u32 = 2;
