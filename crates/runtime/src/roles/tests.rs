//! Unit tests of the role state machines over the in-process transport.
