//! Label to surface extraction.
