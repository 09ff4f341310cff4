//! The discrete Laplacian of Eq. (1).
