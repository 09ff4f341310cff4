//! Segment–mesh intersection guard.
