//! Exact Euclidean distance transforms (being written).
