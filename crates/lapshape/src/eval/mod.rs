//! Evaluation measures (Eq. 6–7).
