//! The fit loop (Eq. 2–3).
