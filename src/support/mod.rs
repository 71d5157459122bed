//! Plumbing every part uses: cancelling long work ([`cancel`]), writing files atomically
//! ([`output`]) and memory prefetch hints (`prefetch`).

pub mod cancel;
pub mod output;
pub(crate) mod prefetch;
