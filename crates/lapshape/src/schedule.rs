//! The progressive weighting schedule (Eq. 4–5).
